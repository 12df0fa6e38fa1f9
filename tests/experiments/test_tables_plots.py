import gzip
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))
import plots  # noqa: E402
import tables  # noqa: E402


def _summary(rate, n=10):
    return {"episodes": n, "successes": round(rate * n), "success_rate": rate, "wilson95": [0, 1],
            "terminations": {}, "mean_final_goal_dist_unsuccessful_m": None, "mean_episode_time_s": 1.0}


def make_run(sweep: Path, reward: str, seed: int, rates: dict, env="gap", frames=2048, metrics=True, floor=False):
    d = sweep / f"{reward}-s{seed}"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(
        {"reward": {"name": reward, "self_collision_floor": floor}, "seed": seed,
         "budget": {"name": "smoke", "frames": frames}}))
    for e, per_tol in rates.items():
        res = {m: {t: _summary(r) for t, r in per_tol.items()} for m in ("sampled", "greedy")}
        (d / f"eval-{e}.json").write_text(json.dumps({"env": e, "frames": frames, "episodes": 10,
                                                      "tolerances": [float(t) for t in per_tol], "results": res}))
    if metrics:
        (d / "metrics.csv").write_text("iteration,frames,adr/tolerance,train/episode_return\n"
                                       "1,1024,0.5,-10\n2,2048,0.482,-5\n")
        (d / "episodes.csv").write_text("frame,return\n100,-20\n900,-10\n2000,3\n")
    return d


def test_table2_rows_means_and_missing(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep, "clamp", 0, {"gap": {"0.05": 0.8}, "gap_test": {"0.05": 0.6}})
    make_run(sweep, "clamp", 1, {"gap": {"0.05": 0.6}, "gap_test": {"0.05": 0.4}})
    make_run(sweep, "baseline", 0, {"gap": {"0.05": 0.0}, "gap_test": {"0.05": 0.0}})
    (sweep / "baseline-s1" / ".hydra").mkdir(parents=True)  # a run that never finished
    (sweep / "baseline-s1" / ".hydra" / "config.yaml").write_text(yaml.safe_dump(
        {"reward": {"name": "baseline"}, "seed": 1, "budget": {"name": "smoke", "frames": 2048}}))
    md, rows, info = tables.build("table2", sweep)
    assert "| clamp | 70% ± 14 | 50% ± 14 | 2 |" in md
    assert "| baseline | 0% | 0% | 1 |" in md
    assert "| paper (clamp) | 81% | 76% | – |" in md and "| paper (baseline) | fail | fail | – |" in md
    assert "seeds: 2" in md and "Budget: smoke" in md and "2,048" in md
    assert any("baseline-s1" in m for m in info["missing"]) and any("scripted" in m for m in info["missing"])
    clamp_gap = next(r for r in rows if r["method"] == "clamp" and r["env"] == "gap")
    assert clamp_gap["mean"] == pytest.approx(0.7) and clamp_gap["min"] == 0.6 and clamp_gap["n_seeds"] == 2
    # the seeds' aggregate (rliable): two seeds resampled with replacement -> the interval is their range
    assert "| clamp | 70% [60, 80] · IQM 70% [60, 80] | 50% [40, 60] · IQM 50% [40, 60] | 2 |" in md
    assert clamp_gap["mean_ci95_lo"] == pytest.approx(0.6) and clamp_gap["iqm_ci95_hi"] == pytest.approx(0.8)
    assert next(r for r in rows if r["method"] == "baseline")["iqm"] == ""  # one seed: no aggregate


def test_table1_pools_sweeps_and_gives_the_floor_its_own_rows(tmp_path):
    floor, learn = tmp_path / "table1_floor", tmp_path / "table1_learn"
    for seed, rate in ((0, 0.7), (1, 0.5)):
        make_run(floor, "clamp", seed, {"corridor": {"0.5": rate, "0.07": rate / 2}}, floor=True)
    make_run(learn, "clamp", 0, {"corridor": {"0.5": 0.4, "0.07": 0.1}})  # the clamp without the floor
    make_run(learn, "baseline", 0, {"corridor": {"0.5": 0.3, "0.07": 0.0}})
    md, rows, info = tables.build("table1", [floor, learn])
    assert "| clamp + floor | 60% ± 14 | 30% ± 7 | 2 |" in md
    assert "| clamp | 40% | 10% | 1 |" in md and "| baseline | 30% | 0% | 1 |" in md
    assert "| table1_floor/clamp-s1 | 1 |" in md and "| table1_learn/baseline-s0 | 0 |" in md  # runs named by sweep
    assert info["seeds"] == 2 and "paper (clamp)" in md
    assert "2,048 |" in md and "(stopped)" not in md  # every run trained its budget
    # a run resumed with a larger budget and stopped before it is marked as stopped
    resume = floor / "clamp-s0" / ".hydra" / "resume-20260101-000000"
    resume.mkdir()
    (resume / "overrides.yaml").write_text(yaml.safe_dump(["resume=x", "budget.frames=4096"]))
    md, _, _ = tables.build("table1", [floor, learn])
    assert "| table1_floor/clamp-s0 | 0 | 2,048 of 4,096 (stopped) |" in md
    assert {r["method"] for r in rows} >= {"clamp + floor", "clamp + floor (greedy)", "clamp", "baseline"}


def test_table2_takes_single_run_directories_and_a_scripted_directory(tmp_path):
    # the runs of one protocol spread over two result directories, with a variant beside them that is not a row
    headline, learn = tmp_path / "gap_headline", tmp_path / "table2_learn"
    picked = make_run(headline, "clamp", 0, {"gap": {"0.05": 0.9}, "gap_test": {"0.05": 0.3}})
    make_run(headline, "baseline", 7, {"gap": {"0.05": 0.5}, "gap_test": {"0.05": 0.5}})  # not passed: not pooled
    make_run(learn, "clamp", 1, {"gap": {"0.05": 0.7}, "gap_test": {"0.05": 0.5}})
    make_run(learn, "baseline", 0, {"gap": {"0.05": 0.0}, "gap_test": {"0.05": 0.1}})
    scripted = tmp_path / "elsewhere" / "scripted"
    scripted.mkdir(parents=True)
    for env, rate in (("gap", 1.0), ("gap_test", 0.9)):
        (scripted / f"eval-{env}.json").write_text(json.dumps(
            {"env": env, "episodes": 10, "tolerances": [0.05],
             "results": {"scripted": {"0.05": _summary(rate)}}}))
    md, rows, info = tables.build("table2", [picked, learn, scripted])
    assert "| clamp | 80% ± 14 | 40% ± 14 | 2 |" in md
    assert "| baseline | 0% | 10% | 1 |" in md  # gap_headline's baseline-s7 was not among the arguments
    assert "| gap_headline/clamp-s0 | 0 |" in md and "| table2_learn/clamp-s1 | 1 |" in md
    assert "| scripted | 100% | 90% | – |" in md
    assert not any("scripted" in m for m in info["missing"])


def test_table2_with_sweep_in_the_label_gives_each_sweep_its_rows_and_its_own_baseline(tmp_path):
    """`--label '{reward} ({sweep})'`: the same reward of two protocols makes two rows, each set against the
    baseline of its own sweep; without {sweep} the sweeps pool, as before."""
    mlp, scan = tmp_path / "table2_learn", tmp_path / "table2_scan_ent"
    make_run(mlp, "clamp", 0, {"gap": {"0.05": 0.9}, "gap_test": {"0.05": 0.4}})
    make_run(mlp, "clamp", 1, {"gap": {"0.05": 0.7}, "gap_test": {"0.05": 0.6}})
    make_run(mlp, "baseline", 0, {"gap": {"0.05": 0.4}, "gap_test": {"0.05": 0.2}})
    make_run(scan, "clamp", 0, {"gap": {"0.05": 0.5}, "gap_test": {"0.05": 0.5}})
    md, rows, info = tables.build("table2", [scan, mlp], "{reward} ({sweep})")
    assert "| clamp (table2_scan_ent) | 50% | 50% | 1 |" in md
    assert "| clamp (table2_learn) | 80% ± 14 | 50% ± 14 | 2 |" in md
    assert "| baseline (table2_learn) | 40% | 20% | 1 |" in md
    # sweeps in the order given
    assert md.index("clamp (table2_scan_ent) |") < md.index("baseline (table2_learn) |")
    # the only comparison: table2_learn's clamp against table2_learn's baseline (table2_scan_ent has none)
    comparisons = [r["method"] for r in rows if " - " in r["method"]]
    assert set(comparisons) == {"clamp (table2_learn) - baseline (table2_learn)"}
    assert "seeds: 2" in md and info["seeds"] == 2  # the most seeds of any row
    pooled, _, _ = tables.build("table2", [scan, mlp], "{reward}")
    assert "| clamp | 70% ± 20 | 50% ± 10 | 3 |" in pooled


def test_table2_reads_the_selected_checkpoints_evaluations_only_when_asked(tmp_path):
    sweep = tmp_path / "sweep"
    for seed, final, chosen in ((0, 0.2, 0.8), (1, 0.4, 0.6)):
        d = make_run(sweep, "clamp", seed, {"gap": {"0.05": final}, "gap_test": {"0.05": final}})
        for env in ("gap", "gap_test"):  # wbc.select's report, and a binned evaluation that is no row's
            for name, rate in ((f"eval-{env}-selected.json", chosen), (f"eval-{env}-bins.json", 0.0)):
                (d / name).write_text(json.dumps({"env": env, "frames": 2048, "episodes": 10, "tolerances": [0.05],
                                                  "results": {"sampled": {"0.05": _summary(rate)}}}))
    md, _, _ = tables.build("table2", sweep)
    assert "| clamp | 30% ± 14 | 30% ± 14 | 2 |" in md  # the final checkpoints; the binned files ignored
    md, _, info = tables.build("table2", sweep, variant="selected")
    assert "| clamp | 70% ± 14 | 70% ± 14 | 2 |" in md
    make_run(sweep, "baseline", 0, {"gap": {"0.05": 0.5}})  # never selected: no row, and said so
    _, _, info = tables.build("table2", sweep, variant="selected")
    assert any("baseline-s0" in m and "selected" in m for m in info["missing"])


def test_seed_aggregate_iqm_trims_the_outer_quarters():
    a = tables.seed_aggregate([0.0, 0.5, 0.6, 1.0], reps=2000)
    assert a["mean"] == pytest.approx(0.525) and a["iqm"] == pytest.approx(0.55)  # the middle two runs
    assert a["mean_ci95"][0] < a["mean"] < a["mean_ci95"][1] and 0.0 <= a["iqm_ci95"][0] < a["iqm_ci95"][1] <= 1.0
    np.random.seed(1)
    before = np.random.random()
    np.random.seed(1)
    assert tables.seed_aggregate([0.0, 0.5, 0.6, 1.0], reps=2000) == a  # a fixed generator: the same table twice
    assert np.random.random() == before  # numpy's global generator is left as it was


@pytest.mark.parametrize("vals", [[0.2, 0.9], [0.1, 0.5, 0.55], [0.0, 0.5, 0.6, 1.0, 0.3]])
def test_seed_aggregate_equals_rliables_statistics_per_resample(vals):
    """All resamples drawn at once give the draws and the numbers of one rliable call per resample."""
    from rliable import metrics

    a = tables.seed_aggregate(vals, reps=300, seed=3)
    scores = np.asarray(vals).reshape(-1, 1)
    rng = np.random.default_rng(3)
    boot = []
    for _ in range(300):
        s = scores[rng.integers(0, len(scores), len(scores))]
        boot.append([metrics.aggregate_mean(s), metrics.aggregate_iqm(s)])
    lo, hi = np.percentile(np.array(boot), [2.5, 97.5], axis=0)
    assert a == {"mean": metrics.aggregate_mean(scores), "mean_ci95": [lo[0], hi[0]],
                 "iqm": metrics.aggregate_iqm(scores), "iqm_ci95": [lo[1], hi[1]]}


def test_reward_difference_holds_seeds_and_layouts_in_its_interval():
    same = tables.reward_difference([(50, 100)] * 3, [(50, 100)] * 3, reps=4000)
    assert same["diff"] == 0 and same["ci95"][0] < 0 < same["ci95"][1] and same["verdict"] == "not distinguishable"
    apart = tables.reward_difference([(90, 100)] * 3, [(10, 100)] * 3, reps=4000)
    assert apart["verdict"] == "higher" and 0.7 < apart["ci95"][0] < 0.8 < apart["ci95"][1] < 0.9
    assert apart["share_higher"] == 1.0 and apart["seeds"] == [3, 3]
    # the same mean from seeds that disagree: the interval widens by the seeds' spread
    spread = tables.reward_difference([(90, 100), (10, 100), (50, 100)], [(50, 100)] * 3, reps=4000)
    assert spread["diff"] == pytest.approx(0.0)
    assert spread["ci95"][1] - spread["ci95"][0] > 2 * (same["ci95"][1] - same["ci95"][0])
    # rates of 0 and 1 have no episode noise: the difference is exact
    assert tables.reward_difference([(100, 100)], [(0, 100)], reps=500)["ci95"] == [1.0, 1.0]
    lower = tables.reward_difference([(20, 100)], [(60, 100)], reps=4000)
    assert lower["verdict"] == "lower" and lower["ci95"][1] < 0
    assert tables.reward_difference([(20, 100)], [(60, 100)], reps=4000) == lower  # its own generator


def test_table1_compares_each_reward_with_the_baseline_and_says_how_failures_ended(tmp_path):
    sweep = tmp_path / "sweep"
    for seed in (0, 1):
        make_run(sweep, "clamp", seed, {"corridor": {"0.5": 0.8, "0.07": 0.3}})
    make_run(sweep, "baseline", 0, {"corridor": {"0.5": 0.8, "0.07": 0.0}})
    for run, ends, dist in (("clamp-s0", {"success": 3, "collision": 5, "timeout": 2}, 0.2),
                            ("clamp-s1", {"success": 3, "collision": 1, "timeout": 6}, 0.4),
                            ("baseline-s0", {"success": 0, "collision": 2, "joint_limit": 8}, 1.0)):
        f = sweep / run / "eval-corridor.json"
        e = json.loads(f.read_text())
        e["results"]["sampled"]["0.07"].update(terminations=ends, mean_final_goal_dist_unsuccessful_m=dist)
        f.write_text(json.dumps(e))
    md, rows, _ = tables.build("table1", sweep)
    line = next(ln for ln in md.splitlines() if ln.startswith("| clamp - baseline |"))
    cells = [c.strip() for c in line.split("|")[2:-1]]
    assert cells[0].startswith("+0 [") and cells[0].endswith("not distinguishable")  # 80 % against 80 %
    assert cells[1].startswith("+30 [") and cells[1].endswith("higher") and cells[2] == "2 / 1"
    diff = next(r for r in rows if r["method"] == "clamp - baseline" and r["tolerance_m"] == "0.07")
    assert diff["mean"] == pytest.approx(0.3) and 0 < diff["mean_ci95_lo"] < 0.3 < diff["mean_ci95_hi"]
    # the paper's failure analysis at the tightest tolerance: endings summed over seeds, distance weighted by them
    assert "| clamp | 2 | 14 of 20 | collision 43 %, timeout 57 % | 0.30 m |" in md
    assert "| baseline | 1 | 10 of 10 | collision 20 %, joint limit 80 % | 1.00 m |" in md


def test_table1_columns_follow_the_tolerances(tmp_path):
    sweep = tmp_path / "sweep"
    rates = {"corridor": {"0.5": 0.9, "0.2": 0.5, "0.1": 0.2, "0.07": 0.0}}
    make_run(sweep, "clamp", 0, rates, env="corridor")
    (sweep / "scripted").mkdir()
    (sweep / "scripted" / "eval-corridor.json").write_text(json.dumps(
        {"env": "corridor", "episodes": 10, "tolerances": [0.5], "results": {
            "scripted": {t: _summary(0.7) for t in rates["corridor"]}}}))
    md, _, _ = tables.build("table1", sweep)
    assert "| method | 0.5 m | 0.2 m | 0.1 m | 0.07 m | seeds |" in md
    assert "| clamp | 90% | 50% | 20% | 0% | 1 |" in md
    assert "| scripted | 70% | 70% | 70% | 70% | – |" in md
    assert "| paper (baseline) | 72% | 65% | 40% | 0% | – |" in md


def test_plots_written(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep, "clamp", 0, {"corridor": {"0.5": 0.9, "0.1": 0.2}}, env="corridor")
    make_run(sweep, "baseline", 0, {"corridor": {"0.5": 0.5, "0.1": 0.0}}, env="corridor")
    (sweep / "scripted").mkdir()
    (sweep / "scripted" / "eval-corridor.json").write_text(json.dumps(
        {"env": "corridor", "results": {"scripted": {"0.5": _summary(0.7), "0.1": _summary(0.7)}}}))
    runs = plots.find_runs([sweep])
    assert len(runs) == 2
    out = tmp_path / "figs"
    out.mkdir()
    files = plots.fig6(runs, out, "t") + [plots.success_vs_tolerance(runs, out, "t")]
    for f in files:
        assert f.is_file() and f.stat().st_size > 5000
    assert plots.running_mean([0.0, 1.0, 1.0]) == pytest.approx([0.0, 0.05, 0.0975])


def test_table2_label_and_a_run_stopped_short_of_its_budget(tmp_path):
    sweep = tmp_path / "sweep"
    d = make_run(sweep, "clamp", 0, {"gap": {"0.05": 0.0}, "gap_test": {"0.05": 0.0}}, frames=15_052_800)
    # as Hydra stores it: the budget's frames unresolved, pointing at the env's paper budget
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(
        {"reward": {"name": "clamp"}, "seed": 0, "env": {"paper": {"frames": 30_000_000}},
         "budget": {"name": "paper_cpu", "frames": "${env.paper.frames}"}}))
    md, rows, _ = tables.build("table2", sweep, method_label="{reward} (paper protocol, {frames_m})")
    assert "| clamp (paper protocol, 15.1M) | 0% | 0% | 1 |" in md
    assert "| clamp (paper protocol, 15.1M) (greedy) | 0% | 0% | 1 |" in md
    assert "| clamp-s0 | 0 | 15,052,800 of 30,000,000 (stopped) |" in md
    assert {r["method"] for r in rows} >= {"clamp (paper protocol, 15.1M)", "paper (clamp)"}


def test_fig6_paper_marks(tmp_path):
    sweep = tmp_path / "sweep"
    make_run(sweep, "clamp", 0, {"gap": {"0.05": 0.5}})
    out = tmp_path / "figs"
    out.mkdir()
    plain = plots.fig6(plots.find_runs([sweep]), out, "plain")[0]
    marked = plots.fig6(plots.find_runs([sweep]), out, "marked", paper_marks=True)[0]
    assert marked.is_file() and marked.read_bytes() != plain.read_bytes()


def test_diagnostics_figure(tmp_path):
    sweep = tmp_path / "sweep"
    d = make_run(sweep, "clamp", 0, {"gap": {"0.05": 0.5}})
    (d / "metrics.csv").write_text("iteration,frames,adr/tolerance,train/entropy\n1,1024,0.5,8.0\n2,2048,0.5,7.5\n")
    (d / "episodes.csv").write_text("frame,return,termination\n100,-20,collision\n900,-10,timeout\n2000,3,success\n")
    out = tmp_path / "figs"
    out.mkdir()
    path = plots.diagnostics(plots.find_runs([sweep]), out, "t", window=1000)
    assert path.name == "diagnostics_t.png" and path.stat().st_size > 5000


def test_segments_table_splits_a_run_by_the_machines_it_ran_on(tmp_path):
    """A run continued on a 12x slower machine: each stretch of segments.csv gets its own frames, hours and fps,
    and a pause is found against its own stretch's median (the whole run's would call every slow iteration one)."""
    sweep = tmp_path / "sweep"
    d = sweep / "baseline-s0"
    d.mkdir(parents=True)
    it = ["iteration,frames,time/fps,time/collect_s,time/learn_s,time/other_s"]
    it += [f"{k},{1000 * k},2000,0.3,0.2,0.0" for k in range(1, 9)]  # 0.5 s per 1,000 frames
    it += [f"{k},{1000 * k},170,2.5,{97.5 if k == 11 else 3.5},0.0" for k in range(9, 15)]  # 6 s; 100 s: paused
    (d / "metrics.csv").write_text("\n".join(it) + "\n")
    (d / "segments.csv").write_text(
        "iteration,frames,started_at,kind,cpu,cores,isa,torch,python,code,device,precision,collect_threads,"
        "learner_threads\n"
        "0,0,2026-12-15T16:27:22+00:00,start,Xeon X,2,amx_bf16,2.13.0,3.11.7,abc,cpu,bf16,1,2\n"
        "8,8000,2026-12-16T21:40:00+00:00,resume,AMD EPYC,2,avx2,2.13.0,3.11.7,def,cpu,fp32,1,2\n")
    (sweep / "no-segments").mkdir()  # a run from before segments.csv: skipped
    md, rows = tables.segments_table(sweep)
    assert [(r["frames_from"], r["frames_to"], r["iterations"]) for r in rows] == [(0, 8000, 8), (8000, 14000, 6)]
    assert rows[0]["hours"] == pytest.approx(8 * 0.5 / 3600) and rows[1]["hours"] == pytest.approx(130 / 3600)
    assert rows[0]["paused_hours"] == 0 and rows[1]["paused_hours"] == pytest.approx(40 / 3600)  # 100 - 10 x 6 s
    assert rows[0]["median_fps"] == 2000 and rows[1]["median_fps"] == 170
    assert "| baseline-s0 | 2026-12-16 21:40 | resume | 8,000-14,000 | 6 | 0.04 | 0.01 | 170 |" in md
    assert "AMD EPYC | 2 | avx2 | fp32, 2 threads | def |" in md
    hours, paused = tables._wall_hours(d)  # Table II's wall time: training less the pause
    assert hours == pytest.approx((4 + 130 - 40) / 3600) and paused == pytest.approx(40 / 3600)
    (d / "segments.csv").unlink()  # without segments.csv one stretch: the median is 0.5 s, all 6 s ones count
    assert tables._wall_hours(d)[1] == pytest.approx((5 * 1 + 95) / 3600)


def test_windows_table_counts_episodes_per_window(tmp_path):
    """Episodes per window of frames, with their endings, entropy, ADR rate; a short tail joins the last window."""
    d = tmp_path / "sweep" / "baseline-s0"
    d.mkdir(parents=True)
    (d / "episodes.csv").write_text(
        "frame,sim,return,length,success,termination,tolerance\n"
        "100,0,-20,30,0,joint_limit,0.5\n900,1,-10,50,0,collision,0.5\n999,2,4,70,1,success,0.5\n"  # window 0-1000
        "1000,0,-30,3000,0,timeout,0.5\n"  # the 1,000th frame: the window (0, 1000] (experiments/runio.py)
        "2040,1,6,90,1,success,0.45\n")  # past 2,000 but within the 10 % tail: the second window too
    (d / "metrics.csv").write_text(
        "iteration,frames,adr/tolerance,adr/success_rate,train/entropy\n"
        "1,512,0.5,,3.0\n2,1024,0.5,0.25,2.0\n3,1536,0.5,0.5,1.0\n4,2048,0.45,0.75,0.5\n")
    (tmp_path / "sweep" / "no-episodes").mkdir()  # skipped
    md, rows = tables.windows_table(tmp_path / "sweep", 1000)
    assert [(r["frames_from"], r["frames_to"], r["episodes"], r["successes"]) for r in rows] == [
        (0, 1000, 4, 1), (1000, 2048, 1, 1)]
    first, second = rows
    assert first["mean_length"] == pytest.approx(787.5) and first["mean_return"] == pytest.approx(-14)
    assert first["mean_entropy"] == pytest.approx(3.0)  # iteration 1 only: frames 512 (1,024 is the next window's)
    assert first["max_adr_success_rate"] is None  # no ADR decision logged in that window
    assert second["mean_entropy"] == pytest.approx(7 / 6) and second["max_adr_success_rate"] == 0.75
    assert second["tolerance_end"] == 0.45
    assert (first["ended_joint_limit"], first["ended_timeout"], second["ended_timeout"]) == (1, 1, 0)
    assert "per 1,000 frames" in md and "--step 1000`" in md
    assert ("| baseline-s0 | 0-1,000 | 4 | 1 | 788 | -14.0 | 3.00 | - | 0.500 | 1 collision, 1 joint limit, 1 success, "
            "1 timeout |" in md)
    assert "| baseline-s0 | 1,000-2,048 | 1 | 1 | 90 | 6.0 | 1.17 | 0.75 | 0.450 | 1 success |" in md
    md_m, _ = tables.windows_table(tmp_path / "sweep", 3e6)
    assert "per 3M frames" in md_m and "--step 3e6`" in md_m and "| baseline-s0 | 0-0M |" in md_m
    # a run committed with its episodes compressed (episodes.csv.gz) reads the same
    packed = tmp_path / "sweep" / "baseline-s0" / "episodes.csv"
    with gzip.open(packed.with_name("episodes.csv.gz"), "wb") as f:
        f.write(packed.read_bytes())
    packed.unlink()
    assert tables.windows_table(tmp_path / "sweep", 1000) == (md, rows)


def test_evals_table_lists_every_cell_with_its_interval_and_endings(tmp_path):
    """Every eval file in full: a tolerance a run was not evaluated at reads '-', endings once where all agree."""
    sweep = tmp_path / "sweep"
    run = sweep / "baseline-s0"
    run.mkdir(parents=True)

    def cell(succ, ends, dist):
        return {"episodes": 100, "successes": succ, "success_rate": succ / 100, "wilson95": [succ / 200, 0.037],
                "terminations": ends, "mean_final_goal_dist_unsuccessful_m": dist, "mean_episode_time_s": 60.0}

    (run / "eval-gap.json").write_text(json.dumps({"env": "gap", "frames": 30000768, "seed": 100000, "results": {
        "sampled": {"0.5": {**cell(40, {"success": 40, "collision": 60}, 1.25),
                            "collisions_by_part": {"base": 50, "panda_hand": 20},
                            "collisions_by_obstacle": {"wall": 60}},
                    "0.05": cell(0, {"collision": 100}, 1.5)},
        "greedy": {"0.5": cell(0, {"timeout": 100}, 2.0), "0.05": cell(0, {"timeout": 100}, 2.0)}}}))
    (sweep / "scripted").mkdir()
    (sweep / "scripted" / "eval-gap.json").write_text(json.dumps({"env": "gap", "results": {
        "scripted": {"0.05": cell(100, {"success": 100}, None)}}}))
    (sweep / "no-evals").mkdir()  # skipped
    md, rows = tables.evals_table(sweep)
    assert [(r["run"], r["mode"], r["tolerance"], r["successes"]) for r in rows] == [
        ("baseline-s0", "sampled", 0.5, 40), ("baseline-s0", "sampled", 0.05, 0),
        ("baseline-s0", "greedy", 0.5, 0), ("baseline-s0", "greedy", 0.05, 0), ("scripted", "scripted", 0.05, 100)]
    assert all(set(r) == set(rows[0]) for r in rows)  # one column set for the CSV
    assert rows[0]["ended_collision"] == 60 and rows[0]["ended_timeout"] == 0 and rows[0]["wilson_lo"] == 0.2
    assert "| run | frames | env | mode | episodes | 0.5 m | 0.05 m | endings |" in md
    assert ("| baseline-s0 | 30,000,768 | gap | sampled | 100 | 40% [20, 3.7] | 0% [0, 3.7] | "
            "0.5 m: 60 collision, 40 success; 0.05 m: 100 collision | 0.5 m: 1.25 m; 0.05 m: 1.50 m |") in md
    assert "| baseline-s0 | 30,000,768 | gap | greedy | 100 | 0% [0, 3.7] | 0% [0, 3.7] | 100 timeout | 2.00 m |" in md
    assert "| scripted | - | gap | scripted | 100 | - | 100% [50, 3.7] | 100 success | - |" in md
    # collisions by part and by what they touched, per tolerance; an evaluation from before they were recorded: -
    assert "0.5 m: 50 base, 20 panda_hand; 0.05 m: - | 0.5 m: 60 wall; 0.05 m: - |" in md
    assert rows[0]["collisions_by_part"] == "50 base, 20 panda_hand" and rows[1]["collisions_by_part"] == ""


def test_resumes_table_compares_the_endings_around_a_resume_with_the_other_boundaries(tmp_path):
    """A run whose episodes all time out until a resume at 4,000 frames and all collide after it: distance 1 at the
    resume, 0 at every other boundary of 1,000 frames (those within 2,000 of the resume left out); a resume closer
    to the run's start than one window is skipped."""
    d = tmp_path / "sweep" / "baseline-s0"
    d.mkdir(parents=True)
    eps = ["frame,sim,return,length,success,termination,tolerance"]
    eps += [f"{f},0,-1,10,0,{'timeout' if f <= 4000 else 'collision'},0.5" for f in range(250, 10001, 250)]
    (d / "episodes.csv").write_text("\n".join(eps) + "\n")
    (d / "metrics.csv").write_text("iteration,frames\n1,10000\n")
    (d / "segments.csv").write_text("iteration,frames,started_at,kind\n0,0,2026-12-15T16:00:00+00:00,start\n"
                                    "1,500,2026-12-15T17:00:00+00:00,resume\n"
                                    "4,4000,2026-12-16T17:00:00+00:00,resume\n")
    md, rows = tables.resumes_table(tmp_path / "sweep", 1000)
    assert len(rows) == 1  # the resume at 500 frames has no full window before it
    (r,) = rows
    assert (r["resume_frames"], r["episodes_before"], r["episodes_after"]) == (4000, 4, 4)
    assert (r["before_timeout"], r["after_collision"], r["tv"]) == (1.0, 1.0, 1.0)
    # boundaries 1,000 ... 9,000 less those within 2,000 frames of either resume (1,000, 2,000; 3,000-5,000)
    assert r["other_boundaries"] == 4 and r["others_median_tv"] == 0.0 and r["share_of_others_at_least"] == 0.0
    assert "| baseline-s0 | 4,000 | 4: 4 timeout | 4: 4 collision | 1.00 | 0.00 (of 4) | 0% |" in md


def test_frame_windows_one_binning_for_every_table():
    import runio

    rows = [{"frame": f} for f in ("1", "1000", "1001", "2500", "")]
    assert [(lo, hi, [r["frame"] for r in p]) for lo, hi, p in runio.frame_windows(rows, 1000)] == [
        (0, 1000, ["1", "1000"]), (1000, 2000, ["1001"]), (2000, 2500, ["2500"])]
    # a tail under join_tail of a window joins the window before; `end` extends past the rows
    assert [(lo, hi) for lo, hi, _ in runio.frame_windows(rows, 1000, end=2050, join_tail=0.1)] == [(0, 1000),
                                                                                                   (1000, 2050)]
    assert runio.read_rows(Path("/nonexistent/metrics.csv")) == []


def _ablation_run(sweep: Path, row: str, seed: int, successes: list[int], frames: int, target: int, gamma=0.99):
    d = sweep / f"{row}-s{seed}"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(
        {"seed": seed, "budget": {"name": "compare", "frames": target}, "agent": {"name": "ppo_fast", "gamma": gamma}}))
    (d / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"runtime": {"choices": {"ablate": row}}}}))
    (d / "episodes.csv").write_text("frame,success\n" + "".join(f"{100_000 * (i + 1)},{s}\n"
                                                                for i, s in enumerate(successes)))
    (d / "metrics.csv").write_text(f"iteration,frames,time/fps\n1,{frames // 2},100\n2,{frames},120\n")


def test_ablation_table_frames_to_each_level_and_what_a_row_changed(tmp_path):
    sweep = tmp_path / "ablation"
    # window 4: 50 % first at the 4th episode (frame 400) for [0,1,0,1,...], 90 % never in a finished run
    m = 1_000_000
    _ablation_run(sweep, "none", 0, [0, 1, 0, 1] * 3, 2 * m, 2 * m)
    _ablation_run(sweep, "none", 1, [0, 0, 1, 1, 1, 1, 1, 1], 2 * m, 2 * m)
    _ablation_run(sweep, "gamma", 0, [0] * 8, 2 * m, 2 * m, gamma=0.999)
    _ablation_run(sweep, "gamma", 1, [0] * 4, m, 2 * m, gamma=0.999)  # stopped short of its budget
    md, rows = tables.ablation_table(sweep, levels=(0.5, 0.9), window=4)
    lines = {ln.split(" | ")[0].lstrip("| "): ln for ln in md.splitlines() if ln.startswith("| ")}
    run = {r["run"]: r for r in rows}
    # seed 0: 2 of the first 4 episodes (frame 0.4M); seed 1: the 4th episode is its 2nd success (0.4M), and 4 of
    # 4 at the 6th (0.6M)
    assert run["none-s0"]["to_0.5"] == 400_000 and run["none-s1"]["to_0.5"] == 400_000
    assert run["none-s0"]["to_0.9"] is None and run["none-s1"]["to_0.9"] == 600_000
    none_row = lines["none"].split(" | ")
    assert none_row[1] == "–" and none_row[3] == "0.40M" and none_row[5] == "0.40M / 0.40M"
    assert none_row[4] == "never" and none_row[6] == "never / 0.60M"  # median of (never, 0.6M): infinite
    assert none_row[7] == "100% / 100% |"  # the last tenth of 12 and of 8 episodes: the last one, a success
    gamma_row = lines["gamma"].split(" | ")
    assert gamma_row[1] == "gamma: 0.99 -> 0.999"
    assert gamma_row[3] == "–" and gamma_row[5] == "never / not yet (1.00M)"  # an unfinished seed: no median yet


def test_frames_to_counts_only_the_episodes_at_the_tolerance_and_when_the_adr_reached_each_value(tmp_path):
    """frames_to: the success rate is over the episodes that ended at --tolerance (once the ADR moves on, later
    episodes belong to another tolerance), and the ADR columns give the first iteration at or below each value."""
    a, b = tmp_path / "setting_a", tmp_path / "setting_b"
    for d, rows, tols in ((a / "clamp-s0", [(1, 0.5), (1, 0.5), (0, 0.5), (1, 0.5), (0, 0.482), (0, 0.482)],
                           [(1000, 0.5), (5000, 0.482), (9000, 0.464)]),
                          (b / "clamp-s0", [(0, 0.5), (0, 0.5), (1, 0.5), (0, 0.5)], [(1000, 0.5), (5000, 0.5)])):
        d.mkdir(parents=True)
        (d / "episodes.csv").write_text("frame,success,tolerance\n" + "".join(
            f"{1000 * (i + 1)},{s},{t}\n" for i, (s, t) in enumerate(rows)))
        (d / "metrics.csv").write_text("iteration,frames,adr/tolerance\n" + "".join(
            f"{i + 1},{f},{t}\n" for i, (f, t) in enumerate(tols)))
    md, rows = tables.frames_to_table([a, b], levels=(0.5, 1.0), tolerance=0.5, window=2, reach=(0.47,))
    r = {x["run"]: x for x in rows}
    assert r["setting_a/clamp-s0"]["to_0.5"] == 2000 and r["setting_a/clamp-s0"]["to_1"] == 2000  # 2 episodes in
    assert r["setting_a/clamp-s0"]["episodes_at_tolerance"] == 4  # the 0.482 m episodes are not counted
    assert r["setting_a/clamp-s0"]["tolerance_0.47_at"] == 9000
    assert r["setting_a/clamp-s0"]["smallest_tolerance_m"] == 0.464
    assert r["setting_b/clamp-s0"]["to_0.5"] == 3000 and r["setting_b/clamp-s0"]["to_1"] is None
    assert r["setting_b/clamp-s0"]["tolerance_0.47_at"] is None
    assert "| setting_b/clamp-s0 | 0.01M | 0.00M | 0.00M | not reached | not reached | 0.500 m |" in md


def test_frames_to_gives_the_training_hours_to_each_frame_without_pauses(tmp_path):
    """Each frame figure carries the run's training hours to the first iteration that reached it: iteration times
    summed (collect + learn + other), an iteration stopped for hours counted at 10x the median (`_wall_hours`)."""
    d = tmp_path / "sweep" / "clamp-s0"
    d.mkdir(parents=True)
    # 10 iterations of 1,000 frames, 360 s each (0.1 h), the 4th stopped for 10 h: counted as 3,600 s
    secs = [(200, 150, 10)] * 10
    secs[3] = (200 + 36_000, 150, 10)
    header = "iteration,frames,adr/tolerance,time/collect_s,time/learn_s,time/other_s\n"
    (d / "metrics.csv").write_text(header + "".join(
        f"{i + 1},{1000 * (i + 1)},{0.5 if i < 6 else 0.05},{c},{l},{o}\n" for i, (c, l, o) in enumerate(secs)))
    # successes from the 5th episode on (one episode per 500 frames): 2 of the last 2 at frame 3,000
    (d / "episodes.csv").write_text("frame,success,tolerance\n" + "".join(
        f"{500 * (i + 1)},{int(i >= 4)},0.5\n" for i in range(12)))
    md, rows = tables.frames_to_table([d.parent], levels=(1.0,), tolerance=0.5, window=2, reach=(0.05,))
    r = rows[0]
    assert r["to_1"] == 3000 and r["hours_to_1"] == pytest.approx(0.3)  # iterations 1-3
    assert r["tolerance_0.05_at"] == 7000 and r["hours_tolerance_0.05_at"] == pytest.approx(0.6 + 1.0)  # the pause: 10x
    assert r["hours_frames"] == pytest.approx(0.9 + 1.0)
    assert "| sweep/clamp-s0 | 0.01M (1.90 h) | 0.01M | 0.00M (0.30 h) | 0.01M (1.60 h) | 0.050 m |" in md


def test_adr_moves_table_names_each_move_and_the_episodes_before_it(tmp_path):
    run = tmp_path / "sweep" / "clamp-s0"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"adr": {"update_every": 2, "shrink_at": 0.63}}))
    # iterations of 100 frames; a shrink decided at iteration 4 (window 70 %), a grow at iteration 8 (window 5 %)
    tol = [0.5] * 4 + [0.482] * 4 + [0.5] * 2
    nxt = tol[1:] + [0.5]
    rate = ["0.7" if t != n and n < t else "0.05" if t != n else "0.5" for t, n in zip(tol, nxt)]
    (run / "metrics.csv").write_text("iteration,frames,adr/tolerance,adr/next_tolerance,adr/success_rate\n" + "".join(
        f"{i + 1},{100 * (i + 1)},{t},{n},{r}\n" for i, (t, n, r) in enumerate(zip(tol, nxt, rate))))
    # the two iterations before the shrink (frames 201-400): 2 of 4 episodes at 0.5 m succeed -> 50 % < 63 %
    (run / "episodes.csv").write_text("frame,sim,return,length,success,termination,tolerance\n"
                                      "150,0,1,1,1,success,0.5\n250,0,1,1,1,success,0.5\n300,1,1,1,0,collision,0.5\n"
                                      "350,2,1,1,1,success,0.5\n400,3,1,1,0,timeout,0.5\n"
                                      "750,0,1,1,0,collision,0.482\n")
    md, rows = tables.adr_moves_table([tmp_path / "sweep"])
    assert [(r["frame"], r["move"], r["from_m"], r["to_m"]) for r in rows] == [(400, "shrink", 0.5, 0.482),
                                                                              (800, "grow", 0.482, 0.5)]
    assert rows[0]["episodes"] == 4 and rows[0]["episode_success"] == pytest.approx(0.5)
    assert rows[1]["episodes"] == 1 and rows[1]["episode_success"] == 0.0 and rows[1]["window_success"] == 0.05
    assert "| sweep/clamp-s0 | 1 | 1 | 1 of 1 | 70 % | 50 % |" in md
