"""Does the learner's precision change a PPO update? At a run's checkpoint: one batch collected with its policy
(16 sims x 128 steps, fp32 collector), GAE, then the gradient of each of 4 minibatches of 512 in fp32 and under bf16
autocast. Prints and writes (JSON) the cosine between the two precisions' gradients of the same minibatch and,
for scale, between two minibatches' fp32 gradients; for the whole loss and for the policy part (objective +
entropy). Written for the paper-protocol baseline, whose learner went from bf16 to fp32 when it was resumed on a
CPU without native bf16 (experiments/results/paper_protocol/README.md).

    python experiments/precision_check.py experiments/results/paper_protocol/baseline-s0/checkpoints/latest.pt \
        [--out precision_check.json] [--seed 123]

bf16 autocast on a CPU without native bf16 is emulated: slow, but the numbers are the same.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import torch

from wbc.agent.models import actor_critic_for
from wbc.agent.ppo import make_loss
from wbc.envs.batched import make_batched_env
from wbc.runlog import load_checkpoint, machine_record
from wbc.train import env_cfg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="JSON (default: next to the checkpoint's run)")
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--minibatches", type=int, default=4)
    args = ap.parse_args()
    state = load_checkpoint(args.checkpoint)
    cfg = state["config"]
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    at_tolerance = {**cfg, "adr": {**cfg["adr"], "tolerance_start_m": float(state["adr"]["tolerance"])}}
    env = make_batched_env(cfg["env"]["id"], cfg["budget"]["sims_per_worker"] * cfg["budget"]["num_workers"],
                           env_cfg(at_tolerance), seed=args.seed)
    ac = actor_critic_for(env.sims[0], cfg["agent"])
    ac.module.load_state_dict(state["model"])
    loss_fn, gae = make_loss(ac, cfg["agent"])
    with torch.no_grad():
        batch = env.rollout(cfg["budget"]["steps_per_sim"], ac.actor, break_when_any_done=False)
        gae(batch)
    env.close()
    flat = batch.reshape(-1)
    params = [p for p in loss_fn.parameters() if p.requires_grad]
    size = flat.numel() // args.minibatches
    perm = torch.randperm(flat.numel())
    minibatches = [perm[k * size:(k + 1) * size] for k in range(args.minibatches)]

    def grad(idx: torch.Tensor, bf16: bool, part: str) -> tuple[torch.Tensor, float]:
        loss_fn.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = loss_fn(flat[idx])
        loss = out["loss_objective"] + out["loss_entropy"] + (out["loss_critic"] if part == "all" else 0.0)
        loss.backward()
        g = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in params])
        return g, float(out["entropy"].detach().mean())

    def cos(a: torch.Tensor, b: torch.Tensor, dim: int) -> torch.Tensor:  # in float64: near-equal fp32 vectors
        return torch.nn.functional.cosine_similarity(a.double(), b.double(), dim=dim)
    res: dict = {"checkpoint": str(args.checkpoint), "frames": int(state["frames"]), "seed": args.seed,
                 "minibatch": size, "host": machine_record()}
    for part in ("all", "policy"):
        same, norm, ent, fp32 = [], [], [], []
        for idx in minibatches:
            g32, e32 = grad(idx, False, part)
            g16, e16 = grad(idx, True, part)
            fp32.append(g32)
            same.append(float(cos(g32, g16, dim=0)))
            norm.append(float(g16.norm() / g32.norm()))
            ent.append((e32, e16))
        res[part] = {"cos_fp32_bf16_same_minibatch": same, "norm_bf16_over_fp32": norm,
                     "cos_fp32_two_minibatches": [float(cos(a, b, dim=0)) for a, b in itertools.combinations(fp32, 2)],
                     "entropy_fp32_bf16": ent}
        r = res[part]
        print(f"{part:6s}: cos(fp32, bf16) same minibatch {min(same):.5f}-{max(same):.5f}, |bf16|/|fp32| "
              f"{min(norm):.3f}-{max(norm):.3f}; cos between two minibatches (fp32) "
              f"{min(r['cos_fp32_two_minibatches']):.4f}-{max(r['cos_fp32_two_minibatches']):.4f}")
    out = args.out or args.checkpoint.parent.parent / "precision_check.json"
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
