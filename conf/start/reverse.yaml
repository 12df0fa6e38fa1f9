# Reverse start-state curriculum (wbc/curriculum/starts.py; issue 12): episodes start in the last `fraction` of the
# scripted controller's solved episodes, the fraction grows by `step` at >= `advance_at` success (falls back one
# step at <= `retreat_at` after an advance); at 1 the sims spawn as the paper's env does and the tolerance ADR
# starts. The library is recorded once per run (run_dir/start_library.pkl).
enabled: true
episodes: 64              # scripted episodes recorded (the solved ones are kept)
seed: 500000              # their reset seeds: seed .. seed + episodes - 1 (away from the evaluation's 100000+)
tolerance_m: 0.05         # tolerance the scripted episodes must hold (the paper's final one)
step: 0.05
advance_at: 0.63
retreat_at: 0.10
window: 5
