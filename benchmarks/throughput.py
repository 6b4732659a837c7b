"""Gradient-step throughput of MRF against SB3's SAC, on the same replay data, in one process.

For SAC and for MRF with n = 0, 1, 3, 7 shaping rewards in the paper's form (``transfer="paper"``), and with
``--transfer`` for the guided options (``"MRF n=3 default"`` is MRF's default's gradient step; its schedule costs
no gradient step), it prints the time per gradient step and its ratio to SAC's,
the FLOPs per step (torch's FlopCounterMode) and the achieved FLOP rate as a fraction of this machine's matmul
throughput, which is measured in the same run with one large sgemm.

    # Hopper-v5 sizes, [256, 256] networks, batch 256:
    OMP_NUM_THREADS=1 python benchmarks/throughput.py --advantage --shared-trunk
    python benchmarks/throughput.py --threads 2 --steps 50 --device cuda
"""

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from torch.utils.flop_counter import FlopCounterMode

from sb3_mrf import MRF
from sb3_mrf.wrappers import SHAPING_INFO_KEY

# Hopper-v5's sizes; the dynamics do not matter for timing, only the shapes do.
OBS_DIM, ACTION_DIM = 11, 3
# The table's first column: the longest model name fits.
NAME_WIDTH = 30


class RandomTransitionsEnv(gym.Env):
    """An env with Hopper-v5's spaces and ``n_shaping`` named shaping rewards, stepping at random."""

    def __init__(self, n_shaping: int):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.shaping_names = tuple(f"f{i}" for i in range(n_shaping))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        info = {SHAPING_INFO_KEY: self.np_random.normal(size=len(self.shaping_names)).astype(np.float32)}
        return self.observation_space.sample(), float(self.np_random.normal()), False, False, info


def fill_replay_buffer(model: BaseAlgorithm, n_transitions: int, seed: int) -> None:
    """The same random transitions for every model (the shaping rewards are ignored by SAC's buffer)."""
    rng = np.random.default_rng(seed)
    n_shaping = len(getattr(model, "shaping_names", ()) or ())
    for _ in range(n_transitions):
        obs, next_obs = rng.normal(size=(2, 1, OBS_DIM)).astype(np.float32)
        action = rng.uniform(-1, 1, size=(1, ACTION_DIM)).astype(np.float32)
        info = {SHAPING_INFO_KEY: rng.normal(size=n_shaping).astype(np.float32)}
        model.replay_buffer.add(obs, next_obs, action, rng.normal(size=1), np.zeros(1), [info])


def seconds_per_step(models: dict[str, BaseAlgorithm], batch_size: int, steps: int, repeats: int) -> dict[str, float]:
    """
    Median over ``repeats`` rounds of the wall time of ``steps`` gradient steps, per step, for every model.

    The models take turns within each round, so that a slow spell of a shared machine hits them all alike.
    """
    times: dict[str, list[float]] = {name: [] for name in models}
    for model in models.values():
        model.train(gradient_steps=3, batch_size=batch_size)  # warm-up
    for _ in range(repeats):
        for name, model in models.items():
            if model.device.type == "cuda":
                th.cuda.synchronize()
            start = time.perf_counter()
            model.train(gradient_steps=steps, batch_size=batch_size)
            if model.device.type == "cuda":
                th.cuda.synchronize()
            times[name].append((time.perf_counter() - start) / steps)
    return {name: statistics.median(values) for name, values in times.items()}


class _GlobalOnlyModuleTracker:
    """Stands in for FlopCounterMode's ModuleTracker, whose hooks break ``autograd.grad`` on a leaf
    ("A leaf node was passed to _will_engine_execute_node"), which MRF's Eq. 5 uses. Totals are unchanged."""

    parents = frozenset({"Global"})

    def __enter__(self):
        return self

    def __exit__(self, *args):
        return None


def flops_per_step(model: BaseAlgorithm, batch_size: int) -> int:
    counter = FlopCounterMode(display=False)
    counter.mod_tracker = _GlobalOnlyModuleTracker()
    with counter:
        model.train(gradient_steps=1, batch_size=batch_size)
    return counter.get_total_flops()


def matmul_peak_flops(device: str, size: int = 2048, repeats: int = 5) -> float:
    """FLOP/s of one large float32 matmul: this machine's practical ceiling."""
    a, b = th.randn(size, size, device=device), th.randn(size, size, device=device)
    a @ b  # warm-up
    best = float("inf")
    for _ in range(repeats):
        if device == "cuda":
            th.cuda.synchronize()
        start = time.perf_counter()
        a @ b
        if device == "cuda":
            th.cuda.synchronize()
        best = min(best, time.perf_counter() - start)
    return 2 * size**3 / best


def build_models(args: argparse.Namespace) -> dict[str, BaseAlgorithm]:
    def common(**policy_kwargs) -> dict:
        # A fresh policy_kwargs each time: SB3 writes into it.
        policy_kwargs = dict(net_arch=[256, 256], **policy_kwargs)
        return dict(batch_size=args.batch_size, policy_kwargs=policy_kwargs, device=args.device, seed=0)

    def mrf(n_shaping: int, policy_kwargs: dict | None = None, **options) -> MRF:
        """The paper's form unless ``options`` say otherwise."""
        options = {"transfer": "paper", **options}
        return MRF("MlpPolicy", RandomTransitionsEnv(n_shaping), **options, **common(**(policy_kwargs or {})))

    models: dict[str, BaseAlgorithm] = {"SAC": SAC("MlpPolicy", RandomTransitionsEnv(0), **common())}
    for n_shaping in args.n_shaping:
        models[f"MRF n={n_shaping}"] = mrf(n_shaping)
    if args.advantage:
        models["MRF n=3 advantage"] = mrf(3, fusion="advantage")
    if args.transfer:
        models["MRF n=3 guided, Eq. 8"] = mrf(3, transfer=dict(objective="bound"))
        models["MRF n=3 default"] = mrf(3, transfer="guided")
    if args.shared_trunk:
        models["MRF n=3 shared Q"] = mrf(3, dict(share_critic_trunk=True))
        models["MRF n=3 shared Q+pi"] = mrf(3, dict(share_critic_trunk=True, share_actor_trunk=True))
    for model in models.values():
        model.set_logger(_silent_logger())
        fill_replay_buffer(model, args.transitions, seed=0)
    return models


def _silent_logger():
    from stable_baselines3.common.logger import configure

    return configure(None, [])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 matches the reference figures)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20, help="gradient steps per timing")
    parser.add_argument("--repeats", type=int, default=5, help="timings per model; the median is reported")
    parser.add_argument("--transitions", type=int, default=5_000, help="replay transitions to sample from")
    parser.add_argument("--n-shaping", type=int, nargs="+", default=[0, 1, 3, 7])
    parser.add_argument("--advantage", action="store_true", help="also time the advantage fusion with n = 3")
    parser.add_argument(
        "--transfer",
        action="store_true",
        help=(
            "also time n = 3 with the guide under Eq. 8, and MRF's default (the guide and SAC's objective for pi_o; "
            "the schedule costs no gradient step)"
        ),
    )
    parser.add_argument(
        "--shared-trunk",
        action="store_true",
        help="also time n = 3 with the shared critic trunk, and with both shared trunks",
    )
    args = parser.parse_args()
    th.set_num_threads(args.threads)

    peak = matmul_peak_flops(args.device)
    print(f"torch {th.__version__}, {args.threads} thread(s), device {args.device}")
    print(f"matmul peak (2048^3 sgemm): {peak / 1e9:.1f} GFLOP/s\n")
    models = build_models(args)
    seconds = seconds_per_step(models, args.batch_size, args.steps, args.repeats)
    flops = {name: flops_per_step(model, args.batch_size) for name, model in models.items()}
    rates = {name: flops[name] / seconds[name] for name in models}
    header = f"{'method':<{NAME_WIDTH}}  ms/step  x SAC  MFLOP/step  GFLOP/s  of peak  rate x SAC"
    print(header)
    print("-" * len(header))
    for name in models:
        print(
            f"{name:<{NAME_WIDTH}} {seconds[name] * 1e3:>8.2f} {seconds[name] / seconds['SAC']:>6.2f} "
            f"{flops[name] / 1e6:>11.0f} "
            f"{rates[name] / 1e9:>8.1f} {rates[name] / peak:>8.1%} {rates[name] / rates['SAC']:>11.2f}"
        )


if __name__ == "__main__":
    main()
