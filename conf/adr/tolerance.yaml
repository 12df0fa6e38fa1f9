# Goal-tolerance ADR (SPEC §6): 0.5 -> 0.05 m in 25 steps; shrink at >= 0.63 success, grow back at <= 0.10 only
# after a shrink; success rate = mean over sims of their last 5 episodes; applied once per PPO iteration.
enabled: true
tolerance_start_m: 0.5
tolerance_end_m: 0.05
steps: 25
shrink_at: 0.63
grow_at: 0.10
window: 5
update_every: 1            # PPO iterations between decisions (16 at 2,048-frame batches = the reference's cadence)
retreat: once              # once: grow back only right after a shrink (the paper) | always: at every low window
after: null                # a curriculum term (conf/curriculum) the ADR waits for: it acts once that term is done
