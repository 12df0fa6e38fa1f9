"""A collector that gathers the next batch in its own process while the learner updates on this one.

With `budget.prefetch=true` the trainer's one batched env (`num_workers: 1`) runs in a worker process that owns
a TorchRL `Collector` over it and a copy of the collector policy. Each batch is a job: the policy weights and the
env calls (the curricula's values) to apply first, then one `frames_per_batch` rollout. When batch k arrives, job
k+1 is sent at once with the weights and calls as they are then, so the sims step on one core while the PPO update
runs on the other, and batch k+1 is collected by the policy before update k: the policy lags the learner by one
update (PPO's clipped ratio is taken against the log-probs the batch was collected with, so the loss stays
correct; the cost in frames is measured in docs/training.md).

Every job carries explicit weights and env calls, so a seeded run gives the same batches on any machine and load
(tests/envs/test_prefetch.py), and a checkpoint can record the job in flight (`in_flight`) and the sims' state at
its start (`sims_state`): a resumed run sends that job again and goes on exactly as if never stopped.
"""

from __future__ import annotations

import pickle
import signal
import time
import traceback
from typing import Any, Callable

import torch
import torch.multiprocessing as mp
from torchrl.collectors import Collector

Weights = dict[str, torch.Tensor]
Calls = list[tuple[str, tuple]]


def _snapshot(policy: torch.nn.Module) -> Weights:
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}


def _worker(conn, make_env: Callable, policy_bytes: bytes, frames_per_batch: int, seed: int,
            threads: int) -> None:
    """The worker's loop: one command at a time from the trainer ("collect", "load_state", "close")."""
    # a Ctrl-C or a cluster's SIGTERM reaches the whole process group: the trainer stops the worker itself, after
    # its checkpoint (so `make_env` can be the trainer's own factory, `make_batched_env`)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    policy = pickle.loads(policy_bytes)
    torch.set_num_threads(threads)
    torch.manual_seed(seed)  # the generator the policy samples its actions from
    collector = None
    try:
        env = make_env()
        collector = Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=-1, split_trajs=False,
                              auto_register_policy_transforms=False, device="cpu")
        collector.set_seed(seed)
        collector.reset()
        batches = iter(collector)
        conn.send(("ready", None))
        while True:
            cmd, payload = conn.recv()
            if cmd == "collect":
                weights, calls = payload
                for method, args in calls:
                    getattr(env, method)(*args)
                policy.load_state_dict(weights)
                collector.update_policy_weights_()
                t = time.perf_counter()
                # a copy: the collector writes its next rollout into the same buffers, and a tensor sent through
                # the pipe goes by shared memory, so the trainer would read them while this process overwrites them
                batch = next(batches).clone()
                rollout_s = time.perf_counter() - t
                conn.send(("batch", (batch, {"one": env.sim_state(), "rng": torch.get_rng_state()}, rollout_s)))
            elif cmd == "load_state":
                obs = env.load_sim_state(payload["one"])
                collector._carrier.set("observation", torch.from_numpy(obs))
                torch.set_rng_state(payload["rng"])
                conn.send(("ok", None))
            elif cmd == "close":
                break
            else:
                raise ValueError(f"prefetch worker: unknown command {cmd!r}")
    except BaseException:  # noqa: BLE001 - reported to the trainer, which raises it
        try:
            conn.send(("error", traceback.format_exc()))
        except (BrokenPipeError, OSError):
            pass
    finally:
        if collector is not None:
            collector.shutdown()


class PrefetchCollector:
    """Iterate to get batches; `env_call` and `update_policy_weights_` apply from the next job sent.

    `make_env`: a picklable factory of the one batched env; `policy`: the trainer's collector policy (copied into the
    worker; its weights are read again at every `update_policy_weights_`); `tag`: called as each job is sent, its
    value is `batch_tag` when that job's batch is yielded (the trainer's curriculum values the batch was collected
    under).
    """

    def __init__(self, make_env: Callable, policy: torch.nn.Module, frames_per_batch: int, seed: int,
                 threads: int = 1, tag: Callable[[], Any] | None = None) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        # the policy by value: a module handed to a spawned process as it is would share its parameters' memory
        # with the learner's (torch.multiprocessing), and the worker would sample with weights the update is changing
        self._proc = ctx.Process(target=_worker, args=(child, make_env, pickle.dumps(policy), frames_per_batch, seed,
                                                       threads), daemon=True, name="wbc-prefetch")
        self._proc.start()
        child.close()
        self.policy = policy
        self._weights: Weights = _snapshot(policy)
        self._calls: Calls = []
        self._resend: dict | None = None
        self.in_flight: dict | None = None  # {"weights", "calls", "tag"} of the job being collected now
        self.sims_state: dict | None = None  # the sims' state at that job's start (the end of the last batch)
        self.batch_tag: Any = None  # the tag of the job whose batch was yielded last
        # the worker's seconds for the rollout of the batch yielded last (the trainer's own wait for it is what it
        # logs as time/collect_s: near zero when the update is the slower side)
        self.rollout_s: float | None = None
        self._tag = tag
        self._receive("ready")

    # ------------------------------------------------------------------ what the trainer calls between batches
    def env_call(self, method: str, *args: Any) -> None:
        """`env.<method>(*args)` in the worker before the next job's rollout (a curriculum's value)."""
        self._calls.append((method, args))

    def update_policy_weights_(self) -> None:
        """The policy's weights as they are now go with the next job."""
        self._weights = _snapshot(self.policy)

    def resend(self, job: dict) -> None:
        """Send `job` (an `in_flight` from a checkpoint) first, instead of a new one."""
        if self.in_flight is not None:
            raise RuntimeError("resend: a job is already in flight")
        self._resend = job

    def load_sims_state(self, state: dict) -> None:
        """An exact resume: the sims continue the episodes of `state` (a `sims_state` from a checkpoint)."""
        self._conn.send(("load_state", state))
        self._receive("ok")

    # ------------------------------------------------------------------ batches
    def _send_job(self) -> None:
        job = self._resend or {"weights": self._weights, "calls": self._calls,
                               "tag": self._tag() if self._tag is not None else None}
        self._resend, self._calls = None, []
        self._conn.send(("collect", (job["weights"], job["calls"])))
        self.in_flight = job

    def _receive(self, expect: str):
        try:
            kind, payload = self._conn.recv()
        except EOFError:
            raise RuntimeError(f"prefetch worker died (exit code {self._proc.exitcode})") from None
        if kind == "error":
            raise RuntimeError(f"prefetch worker failed:\n{payload}")
        if kind != expect:
            raise RuntimeError(f"prefetch worker: expected {expect!r}, got {kind!r}")
        return payload

    def __iter__(self):
        if self.in_flight is None:
            self._send_job()
        while True:
            batch, self.sims_state, self.rollout_s = self._receive("batch")
            self.batch_tag = self.in_flight["tag"]
            self._send_job()  # the next batch is collected while the caller learns from this one
            yield batch

    def shutdown(self) -> None:
        if self._proc.is_alive():
            try:
                self._conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=30)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(timeout=5)
        self._conn.close()
