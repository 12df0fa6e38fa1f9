"""Finished sweep directories -> the paper's Table I / Table II as Markdown and CSV.

    python experiments/tables.py table1 multirun/table1_corridor/<budget> [<sweep> ...] [--out experiments/results]
    python experiments/tables.py table2 multirun/table2_gap/<budget>      [--out experiments/results]
                                 [--label '{reward} (paper protocol, {frames_m})']
    python experiments/tables.py segments experiments/results/paper_protocol   [--out experiments/results]
    python experiments/tables.py windows experiments/results/paper_protocol    [--step 3e6] [--out ...]
    python experiments/tables.py evals experiments/results/paper_protocol      [--out experiments/results]
    python experiments/tables.py resumes experiments/results/paper_protocol    [--step 3e5] [--out ...]
    python experiments/tables.py ablation experiments/results/ablation         [--out experiments/results]
    python experiments/tables.py frames_to <dir> [<dir> ...] [--levels 0.3 0.6] [--tolerance 0.5] [--name ...]
    python experiments/tables.py adr <dir> [<dir> ...]                         [--out ...]

Each run directory of a sweep holds .hydra/config.yaml (reward, seed, budget) and eval-<env>.json (from training's
after-training evaluation or `python -m wbc.evaluate`); `<sweep>/scripted/eval-<env>.json` holds the scripted
controller. Rows: one per method (learned policies with sampled actions, the primary figure as in the reference
code, and greedy actions), the scripted controller and the paper's published numbers. A cell is the mean success
rate over seeds with its spread (sample std; min-max in the CSV). Rows with two or more seeds also get the seeds'
aggregate as rliable defines it: the mean and the interquartile mean, each with a 95 % stratified-bootstrap
interval over runs (`seed_aggregate`; CSV columns mean_ci95_lo/hi, iqm, iqm_ci95_lo/hi). Each reward is set
against the baseline of the same agent: the difference of the seeds' mean success per cell with a two-level
bootstrap interval over seeds and evaluation episodes, and whether it excludes 0 (`reward_difference`; CSV rows
`<method> - <baseline>`), the paper's clamp-versus-baseline claim as a test. Table I also says how the
unsuccessful episodes ended at its tightest tolerance and how far from the goal (the paper's analysis at 0.07 m).
Runs without an eval file are listed as missing.

`segments`: for every run of the directory (finished or not) the stretches of training in its segments.csv, each
with its frames, iterations, summed iteration time, median frames/s and the machine and learner precision it ran
on: where a run continued over several sessions and machines, this says which figures came from where.

`windows`: for every run of the directory (finished or not) its training episodes per window of `--step` frames
(episodes.csv: an episode counts in the window where it ended): episodes, successes, mean length and return, how
they ended; and from metrics.csv the mean policy entropy, the highest ADR-window success rate and the tolerance at
the window's end. The per-window tables of experiments/results/paper_protocol/README.md come from it.

`evals`: every evaluation file of the directory's runs (and of `scripted/`), in full: per env and action mode the
success rate at each evaluated tolerance with its 95 % Wilson interval, how the episodes ended and the mean final
end-effector-to-goal distance of the unsuccessful ones, with the checkpoint's frames.

`ablation`: the sweep of conf/experiment/ablation.yaml, one row per setting moved back to the paper's value: frames
to 50 % and 90 % training success over 200 episodes per seed and their median, and what the row changed (read off
the runs' configs).

`frames_to`: every run of one or more directories (labelled `<directory>/<run>`), finished or not: the frame at
which the success over its last `--window` training episodes at tolerance `--tolerance` first reaches each of
`--levels` ("not reached" with the run's frames otherwise), the frames it trained at that tolerance, the frame at
which its ADR first reached each of `--reach`, and the smallest tolerance it reached, each frame with the run's
training hours to it (iterations only, pauses taken out): issue 22's comparison of Corridor-env settings, and issue
24's frames and wall time to 90 % at 0.5 m and to 0.05 m.

`adr`: every move of the tolerance ADR of every run of one or more directories: when, from and to which tolerance,
the ADR window's success that decided it, and the success of the training episodes that ended at the old tolerance
during the iterations before the decision, with a per-run count of the shrinks taken while those episodes succeeded
less often than the threshold (the window's noise rather than the policy's rate).

`resumes`: for every resume of a run (segments.csv), how the episodes of the `--step` frames before and after it
ended, their total-variation distance, and the same distance at the run's other boundaries for comparison. A resume
restarts every sim from a reset (the sims' state is not checkpointed), which can shift a near-deterministic policy.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import yaml
from omegaconf import OmegaConf
from runio import frame_windows, frames_to, read_rows, reward_label, stored_csv

from wbc.paper import PAPER, PAPER_BUDGET
from wbc.runlog import iteration_seconds, paused_seconds, training_seconds


def is_run(d: Path) -> bool:
    """A run directory (its `.hydra/config.yaml`), as opposed to a sweep directory of runs."""
    return (d / ".hydra" / "config.yaml").is_file()


def load_run(d: Path, variant: str = "") -> tuple[dict | None, str | None]:
    """One run directory -> (its row's data, None), or (None, why it gives no row). Its evaluations are the files
    `eval-<env>.json` (`variant` "") or `eval-<env>-<variant>.json` (`selected`: `wbc.select`'s report of the
    checkpoint it chose); other evaluations beside them (a binned or one-factor file) are not the row's."""
    cfg_path = d / ".hydra" / "config.yaml"
    if not cfg_path.is_file():
        return None, f"{d.name}: no .hydra/config.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    try:  # Hydra stores the config unresolved (`frames: ${env.paper.frames}` in the paper budgets)
        cfg = OmegaConf.to_container(OmegaConf.create(cfg), resolve=True)
    except Exception:  # noqa: BLE001 - an interpolation this script cannot resolve: keep the raw values
        pass
    evals = {}
    suffix = f"-{variant}" if variant else ""
    for f in sorted(d.glob("eval*.json")):
        e = json.loads(f.read_text())
        if f.name == f"eval-{e['env']}{suffix}.json" or (not variant and f.name == "eval.json"):
            evals[e["env"]] = e
    if not evals:
        return None, f"{d.name}: no eval-<env>{suffix}.json (unfinished, failed or not selected)"
    return {"dir": d.name, "reward": reward_label(cfg["reward"]), "agent": cfg.get("agent", {}).get("name", "ppo"),
            "seed": cfg["seed"], "wall_h": _wall_hours(d), "budget": cfg["budget"]["name"],
            "frames": max(e.get("frames", 0) for e in evals.values()), "target_frames": _target_frames(d, cfg),
            "evals": evals}, None


def load_runs(sweep: Path, variant: str = "") -> tuple[list[dict], list[str]]:
    """Every run directory directly under `sweep` (its `scripted/` aside); `sweep` may also be one run directory;
    `variant`: as in `load_run`."""
    dirs = [sweep] if is_run(sweep) else sorted(
        p for p in sweep.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name != "scripted")
    runs, missing = [], []
    for d in dirs:
        run, why = load_run(d, variant)
        if run is None:
            missing.append(why)
        else:
            runs.append(run)
    return runs, missing


def _target_frames(run: Path, cfg: dict):
    """The run's frame budget: its config's, or the last `budget.frames=` a resume was given (`wbc.run` keeps each
    resuming invocation's overrides in `.hydra/resume-<time>/overrides.yaml`)."""
    frames = cfg["budget"]["frames"]
    for f in sorted(run.glob(".hydra/resume-*/overrides.yaml")):
        for o in yaml.safe_load(f.read_text()) or []:
            if str(o).startswith("budget.frames="):
                frames = int(float(str(o).split("=", 1)[1]))
    return frames


def _stretches(its: list[dict], segs: list[dict]) -> list[tuple[dict | None, list[dict]]]:
    """A run's iterations (metrics.csv rows with times) split by the stretches of its segments.csv; one stretch
    (None) when the run has no segments.csv."""
    if not segs:
        return [(None, its)] if its else []
    out = []
    for k, seg in enumerate(segs):
        lo = int(seg["iteration"])
        hi = int(segs[k + 1]["iteration"]) if k + 1 < len(segs) else None
        part = [r for r in its if int(r["iteration"]) > lo and (hi is None or int(r["iteration"]) <= hi)]
        if part:
            out.append((seg, part))
    return out


def _hours_at(run: Path) -> Callable[[int | None], float | None]:
    """frame -> the run's training hours up to the first iteration that reached that frame (as `_wall_hours` counts
    them: iterations only, each stretch's pauses taken out); None for a frame never reached or a run without
    iteration times. The hours are the machines' the run trained on (segments.csv), beside whatever ran there."""
    try:
        its = [r for r in read_rows(run / "metrics.csv") if r.get("time/collect_s")]
        parts = _stretches(its, read_rows(run / "segments.csv"))
        clock, total = [], 0.0
        for _, part in parts:
            for r, sec in zip(part, training_seconds([iteration_seconds(r) for r in part])):
                total += sec
                clock.append((int(r["frames"]), total / 3600))
    except (KeyError, ValueError):
        clock = []

    def at(frame: int | None) -> float | None:
        return None if frame is None else next((h for f, h in clock if f >= frame), None)
    return at


def _wall_hours(run: Path) -> tuple[float, float] | None:
    """(training hours, paused hours) of a run: the sum of its iterations' collect + learn + logging seconds
    (evaluation excluded) less the time it was stopped inside iterations, found per stretch of segments.csv."""
    try:
        its = [r for r in read_rows(run / "metrics.csv") if r.get("time/collect_s")]
        secs = [[iteration_seconds(r) for r in part] for _, part in _stretches(its, read_rows(run / "segments.csv"))]
    except (KeyError, ValueError):
        return None
    if not secs:
        return None
    return sum(sum(training_seconds(s)) for s in secs) / 3600, sum(paused_seconds(s) for s in secs) / 3600


def _per_run(runs: list[dict], columns: list[tuple[str, str]], headers: list[str]) -> list[str]:
    """One line per run: frames, wall time and each cell's success with its 95 % Wilson interval (sampled)."""
    md = ["", "Per run (sampled actions; 95 % Wilson interval of the success rate in brackets; wall time "
              "= training iterations only, less the time the run was stopped inside them, given as paused):", "", "| run | seed | frames | wall h | " + " | ".join(headers) + " |",
          "|---|---|---|---|" + "---|" * len(headers)]
    for r in sorted(runs, key=lambda r: (r["reward"], r["agent"], r["seed"])):
        cells = []
        for env, tol in columns:
            c = r["evals"].get(env, {}).get("results", {}).get("sampled", {}).get(tol)
            cells.append("–" if c is None else f"{100 * c['success_rate']:.0f}% [{100 * c['wilson95'][0]:.0f}, "
                                               f"{100 * c['wilson95'][1]:.0f}]")
        if r["wall_h"] is None:
            wall = "–"
        else:
            hours, paused = r["wall_h"]
            wall = f"{hours:.1f}" + (f" (+{paused:.1f} paused)" if paused >= 0.05 else "")
        frames = f"{r['frames']:,}" if not isinstance(r["target_frames"], int) or r["frames"] >= r["target_frames"] else \
            f"{r['frames']:,} of {r['target_frames']:,} (stopped)"
        md.append(f"| {r['dir']} | {r['seed']} | {frames} | {wall} | " + " | ".join(cells) + " |")
    return md


def _cells(kind: str, evals_by_seed: list[dict], mode: str, columns: list[tuple[str, str]]) -> list[list[float]]:
    """Success rates per column (env, tolerance) over seeds."""
    out = []
    for env, tol in columns:
        vals = []
        for evals in evals_by_seed:
            r = evals.get(env, {}).get("results", {}).get(mode, {}).get(tol)
            if r is not None:
                vals.append(r["success_rate"])
        out.append(vals)
    return out


def _fmt(vals: list[float]) -> str:
    if not vals:
        return "–"
    m = statistics.mean(vals)
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{100 * m:.0f}% ± {100 * sd:.0f}" if len(vals) > 1 else f"{100 * m:.0f}%"


BOOTSTRAP_REPS = 5000  # stratified-bootstrap resamples per cell (the intervals' ends move by < 1 point beyond this)


def seed_aggregate(vals: list[float], reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, float]:
    """The seeds' mean and interquartile mean (rliable's `aggregate_mean` / `aggregate_iqm`: the IQM is the mean of
    the middle 50 % of runs, robust to one outlying seed) of per-seed success rates, each with its 95 % stratified-
    bootstrap percentile interval over runs; deterministic (its own generator). With 3 seeds the IQM trims nothing
    (25 % of 3 runs rounds to 0) and equals the mean; the intervals then span the seeds' spread, no narrower.

    The bootstrap is rliable's for one task: runs resampled with replacement, the statistic recomputed, the 2.5th
    and 97.5th percentiles. It is written out here rather than taken from `rliable.library.StratifiedBootstrap`,
    which draws from numpy's global generator whatever `random_state` it is handed, and after which, in-process,
    pytest's captured streams of later tests failed ("I/O operation on closed file"; cause not found)."""
    import numpy as np
    from rliable import metrics
    from scipy.stats import trim_mean

    scores = np.asarray(vals, dtype=np.float64).reshape(-1, 1)  # runs x tasks (one cell = one task)
    n = len(scores)
    # every resample at once: the same draws as one `integers(0, n, n)` per resample, and per resample the same
    # numbers as rliable's aggregate_mean / aggregate_iqm (a trimmed mean cutting 25 % at each end); a test holds
    # both to the per-resample loop. One call per resample cost 2.5 ms in scipy's wrapper, 12 s per cell.
    drawn = scores[np.random.default_rng(seed).integers(0, n, (reps, n)), 0]
    boot = np.stack([drawn.mean(axis=1), trim_mean(drawn, 0.25, axis=1)], axis=1)
    mean, iqm = metrics.aggregate_mean(scores), metrics.aggregate_iqm(scores)
    lo, hi = np.percentile(boot, [2.5, 97.5], axis=0)  # columns: mean, IQM
    return {"mean": float(mean), "mean_ci95": [float(lo[0]), float(hi[0])], "iqm": float(iqm),
            "iqm_ci95": [float(lo[1]), float(hi[1])]}


def reward_difference(ours: list[tuple[int, int]], ref: list[tuple[int, int]], reps: int = BOOTSTRAP_REPS,
                      seed: int = 0) -> dict:
    """The seeds' mean success of `ours` minus that of `ref`, each a list of per-seed (successes, episodes), with a
    95 % two-level bootstrap percentile interval: in every resample the seeds are drawn with replacement within each
    method, then each drawn seed's episodes (a binomial draw at its own rate), so the interval holds both which seeds
    were trained and which layouts were evaluated. With one seed a side only the layouts vary. `verdict`: "higher"
    or "lower" when the interval excludes 0, else "not distinguishable"; `share_higher`: the resamples in which
    `ours` came out higher. Deterministic (its own generator)."""
    import numpy as np

    rng = np.random.default_rng(seed)

    def resampled_means(group: list[tuple[int, int]]) -> np.ndarray:
        k, n = (np.array(v, dtype=np.int64) for v in zip(*group))
        idx = rng.integers(0, len(group), (reps, len(group)))
        return (rng.binomial(n[idx], k[idx] / n[idx]) / n[idx]).mean(axis=1)

    point = statistics.mean(k / n for k, n in ours) - statistics.mean(k / n for k, n in ref)
    diffs = resampled_means(ours) - resampled_means(ref)
    lo, hi = (float(v) for v in np.percentile(diffs, [2.5, 97.5]))
    verdict = "higher" if lo > 0 else "lower" if hi < 0 else "not distinguishable"
    return {"diff": point, "ci95": [lo, hi], "share_higher": float((diffs > 0).mean()), "verdict": verdict,
            "seeds": [len(ours), len(ref)]}


def _counts_by_seed(evals_by_seed: list[dict], env: str, tol: str) -> list[tuple[int, int]]:
    cells = [e.get(env, {}).get("results", {}).get("sampled", {}).get(tol) for e in evals_by_seed]
    return [(c["successes"], c["episodes"]) for c in cells if c is not None and c.get("episodes")]


def _comparison(groups: dict[tuple[str, str, str], list[dict]], labels: dict[tuple[str, str, str], str],
                columns: list[tuple[str, str]], headers: list[str]) -> tuple[list[str], list[dict]]:
    """Each learned method against the baseline of the same agent (and sweep, where rows are per sweep): per column
    the difference of the seeds' mean success (sampled), its interval and what it says (`reward_difference`)."""
    md, rows = [], []
    for (reward, agent, source), mine in groups.items():
        ref = groups.get(("baseline", agent, source))
        if reward == "baseline" or not ref:
            continue
        name = f"{labels[(reward, agent, source)]} - {labels[('baseline', agent, source)]}"
        cells = []
        for env, tol in columns:
            a, b = _counts_by_seed([r["evals"] for r in mine], env, tol), \
                _counts_by_seed([r["evals"] for r in ref], env, tol)
            if not a or not b:
                cells.append("–")
                continue
            d = reward_difference(a, b)
            cells.append(f"{100 * d['diff']:+.0f} [{100 * d['ci95'][0]:+.0f}, {100 * d['ci95'][1]:+.0f}] "
                         f"{d['verdict']}")
            rows.append({"method": name, "env": env, "tolerance_m": tol,
                         "n_seeds": f"{d['seeds'][0]}/{d['seeds'][1]}", "mean": d["diff"], "std": "", "min": "",
                         "max": "", **dict.fromkeys(("iqm", "iqm_ci95_lo", "iqm_ci95_hi"), ""),
                         "mean_ci95_lo": d["ci95"][0], "mean_ci95_hi": d["ci95"][1], "seeds": ""})
        md.append(f"| {name} | " + " | ".join(cells) + f" | {len(mine)} / {len(ref)} |")
    if not md:
        return [], []
    head = ["", "Each reward against the baseline of the same agent (sampled actions): the difference of the seeds' "
                "mean success in points, with its 95 % two-level bootstrap interval (seeds resampled within each "
                f"reward, then each seed's evaluation episodes; {BOOTSTRAP_REPS:,} resamples), and whether the "
                "interval excludes 0:", "", "| comparison | " + " | ".join(headers) + " | seeds |",
            "|---|" + "---|" * (len(headers) + 1)]
    return head + md, rows


def _endings(groups: dict[tuple[str, str, str], list[dict]], labels: dict[tuple[str, str, str], str], env: str,
             tol: str) -> list[str]:
    """How the unsuccessful evaluation episodes of each method ended at one tolerance, summed over seeds, and their
    final end-effector-to-goal distance (the paper's failure analysis at 0.07 m: SPEC §8.1)."""
    md = []
    for group, mine in groups.items():
        cells = [c for r in mine if (c := r["evals"].get(env, {}).get("results", {}).get("sampled", {}).get(tol))]
        ends = Counter()
        for c in cells:
            ends.update({k: v for k, v in c.get("terminations", {}).items() if k != "success"})
        failed = sum(ends.values())
        dists = [(c["mean_final_goal_dist_unsuccessful_m"], c["episodes"] - c["successes"]) for c in cells
                 if c.get("mean_final_goal_dist_unsuccessful_m") is not None]
        dist = sum(d * n for d, n in dists) / sum(n for _, n in dists) if sum(n for _, n in dists) else None
        share = ", ".join(f"{k.replace('_', ' ')} {100 * v / failed:.0f} %" for k, v in sorted(ends.items()) if v) \
            if failed else "–"
        md.append(f"| {labels[group]} | {len(cells)} | {failed} of {sum(c['episodes'] for c in cells)} | "
                  f"{share} | {'–' if dist is None else f'{dist:.2f} m'} |")
    if not md:
        return []
    return ["", f"How the unsuccessful episodes ended at {tol} m (sampled actions, summed over seeds; the final "
                "distance is the end effector's to the goal, averaged over those episodes). The paper's clamp at "
                "0.07 m: collision 52 %, timeout 48 %, 0.11 m.", "",
            "| method | seeds | unsuccessful | endings | final distance |", "|---|---|---|---|---|", *md]


def _fmt_aggregate(a: dict[str, float]) -> str:
    return (f"{100 * a['mean']:.0f}% [{100 * a['mean_ci95'][0]:.0f}, {100 * a['mean_ci95'][1]:.0f}] · "
            f"IQM {100 * a['iqm']:.0f}% [{100 * a['iqm_ci95'][0]:.0f}, {100 * a['iqm_ci95'][1]:.0f}]")


def build(kind: str, sweeps: Path | list[Path], method_label: str | None = None,
          variant: str = "") -> tuple[str, list[dict], dict]:
    """`sweeps`: one sweep directory, or several whose runs are pooled (each run then named `<sweep>/<run>`; the
    scripted controller's row from the first that has one, or from a directory named `scripted` among them); a run
    directory among them adds that run alone (named `<its parent>/<run>`). `method_label`: the method column's
    format for learned rows, with {reward}, {agent}, {budget}, {frames_m} and {sweep} (default: `{reward}` for the
    paper's agent, `{reward} ({agent})` for others); with {sweep} in it each sweep's runs make rows of their own (and
    meet the baseline of their own sweep), so one table can set protocols or networks side by side. `variant`: which
    of a run's evaluations make its row (`load_run`)."""
    sweeps = [sweeps] if isinstance(sweeps, Path) else list(sweeps)
    runs, missing = [], []
    for sweep in sweeps:
        if sweep.name == "scripted":  # the scripted controller's evaluations, given directly
            continue
        found, lacking = load_runs(sweep, variant)
        prefix = f"{sweep.parent.name}/" if is_run(sweep) else f"{sweep.name}/" if len(sweeps) > 1 else ""
        source = sweep.parent.name if is_run(sweep) else sweep.name
        runs += [{**r, "dir": prefix + r["dir"], "sweep": source} for r in found]
        missing += [prefix + m for m in lacking]
    scripted_dir = next((d for d in sweeps if d.name == "scripted"),
                        next((d / "scripted" for d in sweeps if (d / "scripted").is_dir()), None))
    if kind == "table1":
        tols = sorted({t for r in runs for e in r["evals"].values() for t in e["tolerances"]}, reverse=True) \
            or [0.5, 0.2, 0.1, 0.07]
        columns = [("corridor", f"{t:g}") for t in tols]
        headers = [f"{t:g} m" for t in tols]
    else:
        tol = min((t for r in runs for e in r["evals"].values() for t in e["tolerances"]), default=0.05)
        columns = [("gap", f"{tol:g}"), ("gap_test", f"{tol:g}")]
        headers = [f"Gap-env-train ({tol:g} m)", f"Gap-env-test ({tol:g} m)"]
    rows_md, rows_csv, rows_agg = [], [], []
    labels: dict[tuple[str, str, str], str] = {}  # (reward, agent, sweep or "") -> the method column's name
    by_sweep = method_label is not None and "{sweep}" in method_label
    order = {s: i for i, s in enumerate(dict.fromkeys(r["sweep"] for r in runs))}  # sweeps in the order given

    def group_of(r: dict) -> tuple[str, str, str]:
        return r["reward"], r["agent"], r["sweep"] if by_sweep else ""

    # one row pair per (reward, agent[, sweep]): the paper's agent is plain `clamp`, others `clamp (<agent>)`
    groups = sorted({group_of(r) for r in runs}, key=lambda g: (order.get(g[2], 0), g[0], g[1] != "ppo", g[1])) \
        or [("baseline", "ppo", ""), ("clamp", "ppo", "")]
    by_group: dict[tuple[str, str, str], list[dict]] = {}  # group -> its runs, for the comparisons below
    for group in groups:
        reward, agent, source = group
        mine = [r for r in runs if group_of(r) == group]
        if mine:
            by_group[group] = mine
        if method_label is not None:
            frames_m = "/".join(sorted({f"{r['frames'] / 1e6:.1f}M" for r in mine}))
            name = method_label.format(reward=reward, agent=agent, budget="/".join(sorted({r["budget"] for r in mine})),
                                       frames_m=frames_m, sweep=source)
        else:
            name = reward if agent == "ppo" else f"{reward} ({agent})"
        labels[group] = name
        for mode, label in (("sampled", name), ("greedy", f"{name} (greedy)")):
            cells = _cells(kind, [r["evals"] for r in mine], mode, columns)
            seeds = sorted(r["seed"] for r in mine)
            rows_md.append([label] + [_fmt(v) for v in cells] + [str(len(seeds))])
            aggs = [seed_aggregate(v) if len(v) > 1 else None for v in cells]
            if mode == "sampled" and any(aggs):
                rows_agg.append([label] + [_fmt_aggregate(a) if a else "–" for a in aggs] + [str(len(seeds))])
            for (env, tol), v, a in zip(columns, cells, aggs):
                rows_csv.append({"method": label, "env": env, "tolerance_m": tol, "n_seeds": len(v),
                                 "mean": statistics.mean(v) if v else "", "std": statistics.stdev(v) if len(v) > 1
                                 else "", "min": min(v) if v else "", "max": max(v) if v else "",
                                 **_aggregate_columns(a), "seeds": " ".join(map(str, seeds))})
    scripted = {}
    for f in sorted(scripted_dir.glob("eval-*.json")) if scripted_dir is not None else []:
        e = json.loads(f.read_text())
        scripted[e["env"]] = e
    if scripted:
        cells = _cells(kind, [scripted], "scripted", columns)
        rows_md.append(["scripted"] + [_fmt(v) for v in cells] + ["–"])
        for (env, tol), v in zip(columns, cells):
            rows_csv.append({"method": "scripted", "env": env, "tolerance_m": tol, "n_seeds": "", "mean": v[0] if v
                             else "", "std": "", "min": "", "max": "", **_aggregate_columns(None), "seeds": ""})
    else:
        missing.append("scripted: no scripted/eval-*.json")
    for reward in ("baseline", "clamp"):
        ref = PAPER[kind][reward]
        keys = [t for _, t in columns] if kind == "table1" else ["gap", "gap_test"]
        vals = [ref.get(k, "") for k in keys]
        rows_md.append([f"paper ({reward})"] + ["fail" if v is None else (f"{100 * v:.0f}%" if v != "" else "–")
                                                  for v in vals] + ["–"])
        for (env, tol), v in zip(columns, vals):
            rows_csv.append({"method": f"paper ({reward})", "env": env, "tolerance_m": tol, "n_seeds": "",
                             "mean": "fail" if v is None else v, "std": "", "min": "", "max": "",
                             **_aggregate_columns(None), "seeds": ""})
    budgets = sorted({r["budget"] for r in runs}) or ["?"]
    frames = sorted({r["frames"] for r in runs})
    n_seeds = max((len(v) for v in by_group.values()), default=0)  # the most seeds of any row
    eps = sorted({e["episodes"] for r in runs for e in r["evals"].values()})
    title = "Table I: success rate in Corridor-env against goal tolerance" if kind == "table1" else \
        "Table II: success rate in Gap-env"
    caption = (f"{title}. Budget: {', '.join(budgets)}; frames per run: {', '.join(f'{f:,}' for f in frames) or '–'}; "
               f"seeds: {n_seeds}; evaluation episodes per cell and seed: {', '.join(map(str, eps)) or '–'}; "
               f"mean ± sample std over seeds, sampled actions (greedy rows: argmax). Paper rows: "
               f"{PAPER_BUDGET[kind]}, 100 episodes, as published.")
    md = [f"**{caption}**", "", "| method | " + " | ".join(headers) + " | seeds |",
          "|---|" + "---|" * (len(headers) + 1)]
    md += ["| " + " | ".join(r) + " |" for r in rows_md]
    if rows_agg:
        md += ["", "Aggregate over seeds (sampled actions): the mean and the interquartile mean (rliable) of the "
                   "seeds' success rates, each with its 95 % stratified-bootstrap interval over runs "
                   f"({BOOTSTRAP_REPS:,} resamples):", "",
               "| method | " + " | ".join(headers) + " | seeds |", "|---|" + "---|" * (len(headers) + 1)]
        md += ["| " + " | ".join(r) + " |" for r in rows_agg]
    cmp_md, cmp_rows = _comparison(by_group, labels, columns, headers)
    md += cmp_md
    rows_csv += cmp_rows
    if kind == "table1" and runs:
        md += _endings(by_group, labels, *columns[-1])
    if runs:
        md += _per_run(runs, columns, headers)
    if missing:
        md += ["", "Missing or failed runs:"] + [f"- {m}" for m in missing]
    info = {"budgets": budgets, "frames": frames, "seeds": n_seeds, "missing": missing}
    return "\n".join(md) + "\n", rows_csv, info


def _aggregate_columns(a: dict[str, float] | None) -> dict:
    keys = ("mean_ci95_lo", "mean_ci95_hi", "iqm", "iqm_ci95_lo", "iqm_ci95_hi")
    if a is None:
        return dict.fromkeys(keys, "")
    return dict(zip(keys, (*a["mean_ci95"], a["iqm"], *a["iqm_ci95"])))


def _runs_with(sweep: Path, name: str) -> Iterator[tuple[Path, list[dict], list[dict]]]:
    """Each run directory under `sweep` (sorted) that has `name` and metrics.csv: (dir, name's rows, metrics rows)."""
    for d in sorted(p for p in sweep.iterdir() if stored_csv(p / name) and stored_csv(p / "metrics.csv")):
        yield d, read_rows(d / name), read_rows(d / "metrics.csv")


def segments_table(sweep: Path) -> tuple[str, list[dict]]:
    """Markdown and rows: one row per stretch of training of each run under `sweep` that has a segments.csv."""
    rows = []
    for d, segs, its in _runs_with(sweep, "segments.csv"):
        its = [r for r in its if r.get("time/collect_s")]
        for seg, part in _stretches(its, segs):
            secs = [iteration_seconds(r) for r in part]
            rows.append({"run": d.name, "started_at": seg["started_at"], "kind": seg["kind"],
                         "frames_from": int(seg["frames"]), "frames_to": int(part[-1]["frames"]),
                         "iterations": len(part), "hours": sum(secs) / 3600,
                         "paused_hours": paused_seconds(secs) / 3600,
                         "median_fps": statistics.median(float(r["time/fps"]) for r in part),
                         "cpu": seg.get("cpu", ""), "cores": seg.get("cores", ""), "isa": seg.get("isa", ""),
                         "precision": seg.get("precision", ""), "learner_threads": seg.get("learner_threads", ""),
                         "code": seg.get("code", "")})
    lines = [f"# Stretches of training: `python experiments/tables.py segments {sweep}`", "",
             "Hours: the sum of the stretch's iteration times (collect + learn + logging). Paused: the part of them "
             "the run was stopped (SIGSTOP) inside an iteration, each iteration's excess over 10x the stretch's "
             "median. Frames/s: the median over the stretch's iterations.", "",
             "| run | started (UTC) | kind | frames | iterations | hours | paused h | median frames/s | CPU | cores | "
             "ISA | learner | code |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        threads = f", {r['learner_threads']} threads" if r["learner_threads"] else ""
        lines.append(f"| {r['run']} | {r['started_at'][:16].replace('T', ' ')} | {r['kind']} | "
                     f"{r['frames_from']:,}-{r['frames_to']:,} | {r['iterations']} | {r['hours']:.2f} | "
                     f"{r['paused_hours']:.2f} | "
                     f"{r['median_fps']:.0f} | {r['cpu']} | {r['cores'] or '-'} | {r['isa'] or '-'} | "
                     f"{r['precision'] or '-'}{threads} | {r['code'] or '-'} |")
    return "\n".join(lines) + "\n", rows


def _frames_label(frames: float, step: float) -> str:
    """3000000 -> '3', 24750080 -> '24.75', 19722240 -> '19.72' (millions) for windows of 0.1M frames and more;
    else '1,024'."""
    return f"{frames / 1e6:.2f}".rstrip("0").rstrip(".") if step >= 1e5 else f"{frames:,.0f}"


def _mean(vals: list[float]) -> float | None:
    return statistics.fmean(vals) if vals else None


def windows_table(sweep: Path, step: float) -> tuple[str, list[dict]]:
    """Markdown and rows: one row per `step` frames of each run under `sweep` with episodes.csv and metrics.csv."""
    rows = []
    for d, eps, its in _runs_with(sweep, "episodes.csv"):
        its = [r for r in its if r.get("frames")]
        if not its:
            continue
        top = max(int(r["frames"]) for r in its)
        # a short tail (a run stopped just past a boundary) joins the last window
        for (lo, hi, e), (_, _, m) in zip(frame_windows(eps, step, end=top, join_tail=0.1),
                                          frame_windows(its, step, key="frames", end=top, join_tail=0.1)):
            ends = Counter(r["termination"] for r in e)
            adr = [float(r["adr/success_rate"]) for r in m if r.get("adr/success_rate") not in (None, "", "nan")]
            rows.append({"run": d.name, "frames_from": lo, "frames_to": hi, "episodes": len(e),
                         "successes": sum(int(r["success"]) for r in e),
                         "mean_length": _mean([int(r["length"]) for r in e]),
                         "mean_return": _mean([float(r["return"]) for r in e]),
                         "mean_entropy": _mean([float(r["train/entropy"]) for r in m if r.get("train/entropy")]),
                         "max_adr_success_rate": max(adr) if adr else None,
                         "tolerance_end": float(m[-1]["adr/tolerance"]) if m and m[-1].get("adr/tolerance") else None,
                         **{f"ended_{k}": n for k, n in sorted(ends.items())}})
    keys = sorted({k for r in rows for k in r if k.startswith("ended_")})
    for r in rows:  # same columns in every row, for the CSV
        for k in keys:
            r.setdefault(k, 0)

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    big = step >= 1e5
    unit = "M" if big else ""
    lines = [f"# Training episodes per {_frames_label(step, step)}{unit} frames: `python experiments/tables.py "
             f"windows {sweep} --step {f'{step / 1e6:g}e6' if big else f'{step:g}'}`", "",
             "An episode counts in the window where it ended. Entropy: the mean over the window's updates (nats). "
             "ADR rate: the highest success rate of the tolerance ADR's window (it shrinks the tolerance at `adr.shrink_at`, 0.63 by default).", "",
             "| run | frames | episodes | successes | mean length (steps) | mean return | mean entropy | "
             "max ADR rate | tolerance at end | endings |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ends = sorted(((r[k], k.removeprefix("ended_").replace("_", " ")) for k in keys if r[k]), key=lambda x: -x[0])
        span = f"{_frames_label(r['frames_from'], step)}-{_frames_label(r['frames_to'], step)}{unit}"
        lines.append(f"| {r['run']} | {span} | "
                     f"{r['episodes']:,} | {r['successes']:,} | {fmt(r['mean_length'], ',.0f')} | "
                     f"{fmt(r['mean_return'], '.1f')} | {fmt(r['mean_entropy'], '.2f')} | "
                     f"{fmt(r['max_adr_success_rate'], '.2f')} | {fmt(r['tolerance_end'], '.3f')} | "
                     + (", ".join(f"{n:,} {k}" for n, k in ends) or "-") + " |")
    return "\n".join(lines) + "\n", rows


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _ablation_row(d: Path) -> str:
    """The run's `ablate` choice (Hydra's record of the composition), else its directory's name before `-s<seed>`."""
    hydra_yaml = d / ".hydra" / "hydra.yaml"
    if hydra_yaml.is_file():
        choice = (yaml.safe_load(hydra_yaml.read_text()) or {}).get("hydra", {}).get("runtime", {}) \
            .get("choices", {}).get("ablate")
        if choice:
            return str(choice)
    return d.name.rsplit("-s", 1)[0]


def ablation_table(sweep: Path, levels: tuple[float, ...] = (0.5, 0.9), window: int = 200) -> tuple[str, list[dict]]:
    """Markdown and per-run rows of the ablation sweep (conf/experiment/ablation.yaml): for each row (the preset,
    `none`, and each setting moved back to the paper's value) and seed, the frames at which the success over the last
    `window` training episodes first reaches each level; a run that never reached a level within its full budget
    counts as "never", one stopped short of it as "not yet". What a row changes is read off the runs' configs: the
    agent keys whose values differ from the `none` row's."""
    runs = []
    for d in sorted(p for p in sweep.iterdir() if (p / ".hydra" / "config.yaml").is_file()):
        eps, its = read_rows(d / "episodes.csv"), [r for r in read_rows(d / "metrics.csv") if r.get("frames")]
        if not its:
            continue
        cfg = OmegaConf.to_container(OmegaConf.load(d / ".hydra" / "config.yaml"), resolve=True)
        frames, target = int(its[-1]["frames"]), int(cfg["budget"]["frames"])
        k = max(1, len(eps) // 10)
        runs.append({"row": _ablation_row(d), "run": d.name, "seed": cfg["seed"], "frames": frames,
                     "target_frames": target, "finished": frames >= target, "agent": _flat(cfg["agent"]),
                     **{f"to_{lv:g}": frames_to(eps, lv, window) for lv in levels},
                     "last_10pct_success": sum(int(e["success"]) for e in eps[-k:]) / k if eps else None,
                     "median_fps": statistics.median(float(r["time/fps"]) for r in its[1:]) if len(its) > 1 else None})
    ref = next((r["agent"] for r in runs if r["row"] == "none"), None)
    order = {name: i for i, name in enumerate(ABLATIONS)}
    names = sorted({r["row"] for r in runs}, key=lambda n: (order.get(n, len(order)), n))

    def cell(r: dict, lv: float) -> str:
        v = r[f"to_{lv:g}"]
        if v is not None:
            return f"{v / 1e6:.2f}M"
        return "never" if r["finished"] else f"not yet ({r['frames'] / 1e6:.2f}M)"

    def median(mine: list[dict], lv: float) -> str:
        vals = [r[f"to_{lv:g}"] for r in mine]
        if any(v is None and not r["finished"] for v, r in zip(vals, mine)):
            return "–"
        m = statistics.median([float("inf") if v is None else v for v in vals])
        return "never" if m == float("inf") else f"{m / 1e6:.2f}M"

    lines = [f"# Which settings matter: `python experiments/tables.py ablation {sweep}`", "",
             f"Frames to {' and '.join(f'{100 * lv:g} %' for lv in levels)} success over the last {window} training "
             "episodes (Gap-env, clamp, fixed 0.5 m), per seed, and the median over seeds (never = not within the "
             "run's frames, counted as infinite; a run stopped short of its budget: not yet). Last 10 %: the success "
             "of the last tenth of a run's training episodes.", "",
             "| row | changes | seeds | " + " | ".join(f"to {100 * lv:g} % (median)" for lv in levels) + " | " +
             " | ".join(f"to {100 * lv:g} % per seed" for lv in levels) + " | last 10 % per seed |",
             "|---|---|---|" + "---|" * (2 * len(levels) + 1)]
    for name in names:
        mine = sorted((r for r in runs if r["row"] == name), key=lambda r: r["seed"])
        changed = "–" if ref is None or name == "none" else ", ".join(
            f"{k}: {ref.get(k)} -> {v}" for k, v in sorted(mine[0]["agent"].items()) if ref.get(k) != v) or "nothing"
        last = " / ".join("-" if r["last_10pct_success"] is None else f"{100 * r['last_10pct_success']:.0f}%"
                          for r in mine)
        lines.append(f"| {name} | {changed} | {', '.join(str(r['seed']) for r in mine)} | " +
                     " | ".join(median(mine, lv) for lv in levels) + " | " +
                     " | ".join(" / ".join(cell(r, lv) for r in mine) for lv in levels) + f" | {last} |")
    rows = [{k: v for k, v in r.items() if k != "agent"} for r in runs]
    return "\n".join(lines) + "\n", rows


def frames_to_table(dirs: list[Path], levels: tuple[float, ...], tolerance: float, window: int,
                    reach: tuple[float, ...] = ()) -> tuple[str, list[dict]]:
    """Markdown and rows of `frames_to` (module docstring): one row per run under `dirs`, in the given order."""
    rows = []
    for sweep in dirs:
        for d in sorted(p for p in sweep.iterdir() if stored_csv(p / "episodes.csv")):
            eps, its = read_rows(d / "episodes.csv"), [r for r in read_rows(d / "metrics.csv") if r.get("frames")]
            if not its:
                continue
            at = [e for e in eps if abs(float(e["tolerance"]) - tolerance) < 1e-6]
            row = {"run": f"{sweep.name}/{d.name}", "frames": int(its[-1]["frames"]),
                   "frames_at_tolerance": int(float(at[-1]["frame"])) if at else 0,
                   "episodes_at_tolerance": len(at),
                   "smallest_tolerance_m": min(float(r["adr/tolerance"]) for r in its),
                   **{f"to_{lv:g}": frames_to(at, lv, window) for lv in levels},
                   **{f"tolerance_{t:g}_at": next((int(r["frames"]) for r in its
                                                   if float(r["adr/tolerance"]) <= t + 1e-9), None)
                      for t in reach}}
            hours = _hours_at(d)
            row["hours_frames"] = hours(row["frames"])
            for key in [k for k in row if k.startswith(("to_", "tolerance_"))]:
                row[f"hours_{key}"] = hours(row[key])
            rows.append(row)
    lines = [f"# Frames to {' / '.join(f'{100 * lv:g} %' for lv in levels)} training success at {tolerance:g} m: "
             f"`python experiments/tables.py frames_to {' '.join(str(d) for d in dirs)}`", "",
             f"Success over the last {window} training episodes that ended at tolerance {tolerance:g} m (episodes.csv); "
             "not reached: within the frames the run trained there (the ADR moves on once the ADR window's success "
             "passes its threshold, so a run that shrank its tolerance has no later episodes at this one). Hours in "
             "brackets: the run's training hours to that frame (iterations only, pauses taken out), on the machines "
             "and beside the neighbours it had (`tables.py segments` names them), so compare them within a run.", "",
             "| run | frames | frames at this tolerance | " + " | ".join(f"to {100 * lv:g} %" for lv in levels)
             + "".join(f" | ADR at {t:g} m" for t in reach) + " | smallest tolerance |",
             "|---|---|---|" + "---|" * (len(levels) + len(reach) + 1)]
    def cell(r: dict, key: str) -> str:
        if r[key] is None:
            return "not reached"
        hours = r.get(f"hours_{key}")
        return f"{r[key] / 1e6:.2f}M" + ("" if hours is None else f" ({hours:.2f} h)")

    for r in rows:
        cells = [cell(r, f"to_{lv:g}") for lv in levels] + [cell(r, f"tolerance_{t:g}_at") for t in reach]
        lines.append(f"| {r['run']} | {cell(r, 'frames')} | {r['frames_at_tolerance'] / 1e6:.2f}M | "
                     + " | ".join(cells) + f" | {r['smallest_tolerance_m']:.3f} m |")
    return "\n".join(lines) + "\n", rows


def adr_moves_table(dirs: list[Path]) -> tuple[str, list[dict]]:
    """Markdown and rows of `adr` (module docstring): one row per move of the tolerance ADR of every run under
    `dirs`, and a summary per run."""
    rows, summary = [], []
    for sweep in dirs:
        for d in sorted(p for p in sweep.iterdir() if (p / "metrics.csv").is_file() and (p / ".hydra").is_dir()):
            cfg = yaml.safe_load((d / ".hydra" / "config.yaml").read_text())
            adr = cfg.get("adr", {})
            every, shrink_at = int(adr.get("update_every", 1)), float(adr.get("shrink_at", 0.63))
            its = [r for r in read_rows(d / "metrics.csv") if r.get("frames") and r.get("adr/next_tolerance")]
            eps = read_rows(d / "episodes.csv")
            mine = []
            for i, r in enumerate(its):
                before, after = float(r["adr/tolerance"]), float(r["adr/next_tolerance"])
                if abs(after - before) < 1e-9:
                    continue
                lo, hi = int(its[i - every]["frames"]) if i >= every else 0, int(r["frames"])
                ended = [e for e in eps if lo < float(e["frame"]) <= hi and abs(float(e["tolerance"]) - before) < 1e-6]
                rate = sum(int(e["success"]) for e in ended) / len(ended) if ended else None
                mine.append({"run": f"{sweep.name}/{d.name}", "frame": hi, "from_m": before, "to_m": after,
                             "move": "shrink" if after < before else "grow",
                             "window_success": float(r["adr/success_rate"]), "episodes": len(ended),
                             "episode_success": rate, "shrink_at": shrink_at})
            if not mine:
                continue
            rows += mine
            shrinks = [m for m in mine if m["move"] == "shrink"]
            rated = [m for m in shrinks if m["episode_success"] is not None]
            summary.append((mine[0]["run"], len(shrinks), len(mine) - len(shrinks),
                            sum(m["episode_success"] < shrink_at for m in rated), len(rated),
                            statistics.median(m["window_success"] for m in shrinks) if shrinks else None,
                            statistics.median(m["episode_success"] for m in rated) if rated else None))
    lines = [f"# Moves of the tolerance ADR: `python experiments/tables.py adr {' '.join(str(d) for d in dirs)}`", "",
             "A move is decided on the ADR's window (each sim's last `adr.window` episodes, pooled over the sims); "
             "beside it, the success of every training episode that ended at the old tolerance during the "
             "`adr.update_every` iterations before the decision (episodes.csv). A shrink on a window at the "
             "threshold while those episodes succeed less often is a shrink on the window's noise.", "",
             "| run | shrinks | grows | shrinks whose episodes succeeded below the threshold | median window success "
             "at a shrink | median episode success at a shrink |", "|---|---|---|---|---|---|"]
    for run, n_s, n_g, below, rated, win, ep in summary:
        lines.append(f"| {run} | {n_s} | {n_g} | {below} of {rated} | {'-' if win is None else f'{100 * win:.0f} %'} | "
                     f"{'-' if ep is None else f'{100 * ep:.0f} %'} |")
    lines += ["", "| run | frame | move | tolerance | window success | episodes | their success |",
              "|---|---|---|---|---|---|---|"]
    for m in rows:
        rate = "-" if m["episode_success"] is None else f"{100 * m['episode_success']:.0f} %"
        lines.append(f"| {m['run']} | {m['frame'] / 1e6:.2f}M | {m['move']} | {m['from_m']:.3f} -> {m['to_m']:.3f} m | "
                     f"{100 * m['window_success']:.0f} % | {m['episodes']} | {rate} |")
    return "\n".join(lines) + "\n", rows


# the ablation sweep's rows in the order of conf/experiment/ablation.yaml (others follow, by name)
ABLATIONS = ("none", "obs_norm", "reward_norm", "gamma", "gae_lambda", "epochs", "net", "init", "lr_schedule")

ENDINGS = ("success", "collision", "joint_limit", "timeout")


def _ending_mix(eps: list[tuple[int, str]], lo: float, hi: float) -> tuple[int, dict[str, float]]:
    """(episodes, fraction per ending) of the episodes that ended in frames (lo, hi]."""
    ends = Counter(t for f, t in eps if lo < f <= hi)
    n = sum(ends.values())
    return n, {k: ends[k] / n if n else 0.0 for k in ENDINGS}


def _tv(p: dict[str, float], q: dict[str, float]) -> float:
    """Total-variation distance of two ending mixes: 0 = the same, 1 = no ending in common."""
    return 0.5 * sum(abs(p[k] - q[k]) for k in ENDINGS)


def resumes_table(sweep: Path, span: float) -> tuple[str, list[dict]]:
    """Markdown and rows: for every resume of each run under `sweep` (segments.csv), how the episodes of the `span`
    frames before it ended against those of the `span` frames after it (total-variation distance), and where that
    distance lies among the same distance at every other multiple of `span` of the run (boundaries closer than
    2 x span to a resume excluded): does continuing a run shift what its policy does more than training on does?"""
    rows = []
    for d in sorted(p for p in sweep.iterdir() if (p / "segments.csv").is_file()):
        segs = read_rows(d / "segments.csv")
        eps = [(int(r["frame"]), r["termination"]) for r in read_rows(d / "episodes.csv")]
        if not eps:
            continue
        top = max(f for f, _ in eps)
        every = [int(s["frames"]) for s in segs if s["kind"] == "resume"]
        resumes = [r for r in every if span <= r <= top - span]  # those with a full window each side
        if not resumes:
            continue
        others = []
        b = span
        while b <= top - span:
            if all(abs(b - r) >= 2 * span for r in every):
                n0, p0 = _ending_mix(eps, b - span, b)
                n1, p1 = _ending_mix(eps, b, b + span)
                if n0 and n1:
                    others.append(_tv(p0, p1))
            b += span
        for r in resumes:
            n0, before = _ending_mix(eps, r - span, r)
            n1, after = _ending_mix(eps, r, r + span)
            tv = _tv(before, after) if n0 and n1 else None
            rows.append({"run": d.name, "resume_frames": r, "episodes_before": n0, "episodes_after": n1,
                         **{f"before_{k}": before[k] for k in ENDINGS}, **{f"after_{k}": after[k] for k in ENDINGS},
                         "tv": tv, "other_boundaries": len(others),
                         "others_median_tv": statistics.median(others) if others else None,
                         "share_of_others_at_least": (sum(o >= tv for o in others) / len(others)
                                                      if others and tv is not None else None)})

    def mix(r, side):  # counts, largest first
        n = r[f"episodes_{side}"]
        counts = sorted(((round(r[f"{side}_{k}"] * n), k.replace("_", " ")) for k in ENDINGS), key=lambda x: -x[0])
        return ", ".join(f"{c:,} {k}" for c, k in counts if c)

    lines = [f"# Episode endings around each resume: `python experiments/tables.py resumes {sweep} --step {span:g}`",
             "", f"Before / after: the episodes that ended in the {span:,.0f} frames before and after the resume, by "
             "how they ended. TV: their total-variation distance (0 = the same mix, 1 = nothing in common). Others: "
             f"the same distance at every other multiple of {span:,.0f} frames of the run (those within {2 * span:,.0f} "
             "frames of a resume left out), their median and the share of them at least as large as the resume's.",
             "", "| run | resume at | before | after | TV | others: median TV | others: share >= TV |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        tv = "-" if r["tv"] is None else f"{r['tv']:.2f}"
        med = "-" if r["others_median_tv"] is None else f"{r['others_median_tv']:.2f} (of {r['other_boundaries']})"
        share = "-" if r["share_of_others_at_least"] is None else f"{r['share_of_others_at_least']:.0%}"
        lines.append(f"| {r['run']} | {r['resume_frames']:,} | {r['episodes_before']:,}: {mix(r, 'before') or '-'} | "
                     f"{r['episodes_after']:,}: {mix(r, 'after') or '-'} | {tv} | {med} | {share} |")
    return "\n".join(lines) + "\n", rows


def _pct(v: float) -> str:
    """0.037 -> '3.7', 0.0 -> '0', 0.94 -> '94' (percent, one decimal at most)."""
    return f"{v * 100:.1f}".removesuffix(".0")


def _same_or_each(cells: dict[str, str]) -> str:
    """One value if every tolerance gave the same, else 'tol: value' for each."""
    vals = list(cells.values())
    if len(set(vals)) == 1:
        return vals[0]
    return "; ".join(f"{t} m: {v}" for t, v in cells.items())


def _counts(c: dict | None) -> str:
    """{'base': 3, 'panda_hand': 1} -> '3 base, 1 panda_hand' ('' when absent: evaluations before it was recorded)."""
    return ", ".join(f"{n:,} {k}" for k, n in (c or {}).items())


def evals_table(sweep: Path) -> tuple[str, list[dict]]:
    """Markdown and rows: one row per run, env, action mode and tolerance of every eval-*.json under `sweep`."""
    rows, lines = [], []
    dirs = sorted(p for p in sweep.iterdir() if p.is_dir() and any(p.glob("eval-*.json")))
    for d in dirs:
        for f in sorted(d.glob("eval-*.json")):
            e = json.loads(f.read_text())
            for mode, per_tol in e["results"].items():
                for tol, r in sorted(per_tol.items(), key=lambda kv: -float(kv[0])):
                    lo, hi = r.get("wilson95") or (None, None)
                    rows.append({"run": d.name, "env": e["env"], "mode": mode, "tolerance": float(tol),
                                 "frames": e.get("frames"), "episodes": r["episodes"], "successes": r["successes"],
                                 "success_rate": r["success_rate"], "wilson_lo": lo, "wilson_hi": hi,
                                 **{f"ended_{k}": n for k, n in sorted(r.get("terminations", {}).items())},
                                 "mean_final_goal_dist_unsuccessful_m": r.get("mean_final_goal_dist_unsuccessful_m"),
                                 "mean_episode_time_s": r.get("mean_episode_time_s"),
                                 "mean_return": r.get("mean_return"), "seed": e.get("seed"), "file": str(f),
                                 "collisions_by_part": _counts(r.get("collisions_by_part")),
                                 "collisions_by_obstacle": _counts(r.get("collisions_by_obstacle"))})
    keys = sorted({k for r in rows for k in r if k.startswith("ended_")})
    for r in rows:
        for k in keys:
            r.setdefault(k, 0)
    tols = sorted({r["tolerance"] for r in rows}, reverse=True)
    lines += [f"# Evaluations: `python experiments/tables.py evals {sweep}`", "",
              "Success rate per tolerance with its 95 % Wilson interval in brackets; endings and the mean final "
              "end-effector-goal distance of the unsuccessful episodes, once where every tolerance gave the same; "
              "collision episodes by the robot part and the obstacle kind their contacts named (evaluations from "
              "2026-12-20 on).", "",
              "| run | frames | env | mode | episodes | " + " | ".join(f"{t:g} m" for t in tols)
              + " | endings | final EE-goal distance, unsuccessful | collisions: part | collisions: touched |",
              "|---" * (9 + len(tols)) + "|"]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["run"], r["env"], r["mode"]), []).append(r)
    for (run, env, mode), g in groups.items():
        by_tol = {r["tolerance"]: r for r in g}
        cells = []
        for t in tols:
            r = by_tol.get(t)
            if r is None:
                cells.append("-")
            elif r["wilson_lo"] is None:
                cells.append(f"{r['success_rate'] * 100:.0f}%")
            else:
                cells.append(f"{r['success_rate'] * 100:.0f}% [{_pct(r['wilson_lo'])}, {_pct(r['wilson_hi'])}]")
        ends = {f"{r['tolerance']:g}": ", ".join(f"{n:,} {k.removeprefix('ended_').replace('_', ' ')}" for n, k in
                                                 sorted(((r[k], k) for k in keys if r[k]), key=lambda x: -x[0]))
                or "-" for r in g}
        dist = {f"{r['tolerance']:g}": "-" if r["mean_final_goal_dist_unsuccessful_m"] is None
                else f"{r['mean_final_goal_dist_unsuccessful_m']:.2f} m" for r in g}
        parts = {f"{r['tolerance']:g}": r["collisions_by_part"] or "-" for r in g}
        touched = {f"{r['tolerance']:g}": r["collisions_by_obstacle"] or "-" for r in g}
        frames = g[0]["frames"]
        episodes = sorted({r["episodes"] for r in g})
        lines.append(f"| {run} | {'-' if frames is None else f'{frames:,}'} | {env} | {mode} | "
                     f"{'/'.join(str(n) for n in episodes)} | " + " | ".join(cells)
                     + f" | {_same_or_each(ends)} | {_same_or_each(dist)} | {_same_or_each(parts)} | "
                       f"{_same_or_each(touched)} |")
    return "\n".join(lines) + "\n", rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["table1", "table2", "segments", "windows", "evals", "resumes", "ablation",
                                     "frames_to", "adr"])
    ap.add_argument("sweep", type=Path, nargs="+", help="the sweep directory (frames_to, table1, table2: one or more, "
                    "their runs pooled; table1, table2 also take single run directories)")
    ap.add_argument("--out", type=Path, default=Path("experiments/results"))
    ap.add_argument("--label", default=None,
                    help="method name of learned rows, e.g. '{reward} (paper protocol, {frames_m})'; fields: reward, "
                         "agent, budget, frames_m, sweep (with {sweep}: rows per sweep directory)")
    ap.add_argument("--evals", choices=["final", "selected"], default="final",
                    help="table1, table2: each run's eval-<env>.json (the checkpoint training ended with) or "
                         "eval-<env>-selected.json (the one `python -m wbc.select` chose on validation episodes)")
    ap.add_argument("--name", default=None, help="output file stem (default: <kind>_<budget or directory name>)")
    ap.add_argument("--step", type=float, default=None,
                    help="windows: frames per window (default 3e6); resumes: frames each side (default 3e5)")
    ap.add_argument("--levels", type=float, nargs="+", default=[0.3, 0.6], help="frames_to: success levels")
    ap.add_argument("--tolerance", type=float, default=0.5, help="frames_to: the episodes' tolerance (m)")
    ap.add_argument("--window", type=int, default=200, help="frames_to: training episodes per success rate")
    ap.add_argument("--reach", type=float, nargs="*", default=[], help="frames_to: tolerances (m) whose first "
                    "reaching by the ADR gets a column")
    args = ap.parse_args()
    for d in args.sweep:
        if not d.is_dir():
            ap.error(f"sweep directory {d} does not exist")
    if args.kind not in ("frames_to", "adr", "table1", "table2"):
        if len(args.sweep) > 1:
            ap.error(f"{args.kind} reads one sweep directory, got {len(args.sweep)}")
        args.sweep = args.sweep[0]
    elif not all(0 < lv <= 1 for lv in args.levels) or args.tolerance <= 0 or args.window < 1:
        ap.error(f"frames_to: --levels {args.levels} must lie in (0, 1], --tolerance {args.tolerance:g} be "
                 f"positive and --window {args.window} at least 1")
    if args.label is not None:
        try:
            args.label.format(reward="", agent="", budget="", frames_m="", sweep="")
        except (KeyError, IndexError, ValueError) as e:
            ap.error(f"--label {args.label!r}: unknown or malformed field ({e})")
    if args.step is None:
        args.step = 3e5 if args.kind == "resumes" else 3e6
    if args.step <= 0:
        ap.error(f"--step {args.step:g}: must be a positive number of frames")
    sweeps = args.sweep if isinstance(args.sweep, list) else [args.sweep]
    where = ", ".join(map(str, sweeps))
    stem = "-".join(d.name for d in sweeps)
    # kind -> (the table, what a directory lacks when it gives no row)
    kinds = {
        "frames_to": (lambda: frames_to_table(args.sweep, tuple(args.levels), args.tolerance, args.window,
                                              tuple(args.reach)), "episodes.csv and iterations in metrics.csv"),
        "adr": (lambda: adr_moves_table(args.sweep), "a move of its tolerance ADR in metrics.csv"),
        "ablation": (lambda: ablation_table(args.sweep), "a .hydra/config.yaml and iterations in its metrics.csv"),
        "evals": (lambda: evals_table(args.sweep), "an eval-*.json"),
        "resumes": (lambda: resumes_table(args.sweep, args.step),
                    f"a resume with --step {args.step:g} frames of episodes each side"),
        "windows": (lambda: windows_table(args.sweep, args.step), "both episodes.csv and metrics.csv with iterations"),
        "segments": (lambda: segments_table(args.sweep), "a segments.csv with iterations in its metrics.csv"),
    }
    if args.kind in kinds:
        table, lacking = kinds[args.kind]
        md, rows = table()
        if not rows:
            ap.error(f"no run under {where} has {lacking}")
        name = f"{args.kind}_{stem}"
    else:
        md, rows, info = build(args.kind, args.sweep, args.label, "" if args.evals == "final" else args.evals)
        name = f"{args.kind}_{'-'.join(info['budgets'])}"
    if args.name is not None:
        name = args.name
    args.out.mkdir(parents=True, exist_ok=True)
    md_path = args.out / f"{name}.md"
    md_path.write_text(md)
    with open(md_path.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(md)
    print(f"wrote {md_path} and {md_path.with_suffix('.csv')}")


if __name__ == "__main__":
    main()
