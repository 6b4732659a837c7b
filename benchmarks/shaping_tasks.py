"""MRF's default on generated shaping tasks whose terms' kinds are known (``ShapingTask-v0``): the shaping report's
verdicts against the kinds, and whether ``pi_o`` reaches the goal where an auxiliary policy does.

Each run trains MRF's default on one task (``--task-seeds`` x ``--actions``) and evaluates every component's policy
on ``r_o`` every ``--eval-freq`` steps (one deterministic episode: the task and the policies are deterministic). The
evaluations only log, outside ``num_timesteps``. It writes, per run, ``runs/<actions>_<task seed>.json`` (the kinds,
the final report's rows, and every evaluation), and for the whole folder ``summary.md``:

- the confusion matrix of kinds against verdicts;
- per run, the step at which the first auxiliary policy reached the goal in an evaluation, the step at which
  ``pi_o`` did, and ``pi_o``'s final return against its best auxiliary's (issue 48's targets).

    OMP_NUM_THREADS=1 python benchmarks/shaping_tasks.py --task-seeds 0-9 --actions box discrete --steps 20000 \\
        --jobs 2 --out results/shaping_tasks_dev
"""

import argparse
import json
import os
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from typing import Any

# A return above this on r_o reached the goal: the goal pays +100, and no episode costs more than 10 in steps.
REACHED = 50.0


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"3"``: the task seeds."""
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def train_one(task_seed: int, actions: str, steps: int, eval_freq: int, seed: int) -> dict[str, Any]:
    """One run of MRF's default on one generated task: its kinds, its evaluations and its final report."""
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_mrf import MRF
    from sb3_mrf.envs.shaping_tasks import make_shaping_task
    from sb3_mrf.evaluation import evaluate_components

    th.set_num_threads(1)
    env, eval_env = make_shaping_task(task_seed, actions), make_shaping_task(task_seed, actions)
    evaluations: list[dict[str, Any]] = []

    class Evaluations(BaseCallback):
        """Every policy on r_o every eval_freq steps: it only logs, so it is outside num_timesteps."""

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_freq == 0:
                returns = evaluate_components(self.model, eval_env, n_eval_episodes=1)
                evaluations.append({"step": self.num_timesteps, **returns})
            return True

    model = MRF("MlpPolicy", env, policy_kwargs=dict(net_arch=[64, 64]), learning_starts=1000, seed=seed)
    start = time.perf_counter()
    model.learn(steps, callback=Evaluations())
    model.component_returns = {name: evaluations[-1][name] for name in model.component_names}
    report = model.shaping_report()
    return {
        "task_seed": task_seed,
        "actions": actions,
        "seed": seed,
        "steps": model.num_timesteps,
        "seconds": time.perf_counter() - start,
        "names": list(model.auxiliary_names),
        "kinds": list(env.unwrapped.term_kinds),
        "target_first_goal": report.target_first_goal,
        "report": [{key: getattr(row, key) for key in row.__dataclass_fields__} for row in report.rows],
        "printed": str(report),
        "evaluations": evaluations,
    }


def first_reach(evaluations: list[dict[str, Any]], names: list[str]) -> float:
    """The first evaluation step at which any of ``names`` returned at least ``REACHED`` (NaN: never)."""
    for evaluation in evaluations:
        if any(evaluation[name] >= REACHED for name in names):
            return float(evaluation["step"])
    return float("nan")


def summarise(runs: list[dict[str, Any]]) -> str:
    """The confusion matrix of kinds against verdicts, and the transfer table, as markdown."""
    from sb3_mrf.envs.shaping_tasks import KINDS
    from sb3_mrf.mrf.report import VERDICTS

    confusion = Counter(
        (kind, row["verdict"]) for run in runs for kind, row in zip(run["kinds"], run["report"], strict=True)
    )
    lines = ["| kind | " + " | ".join(VERDICTS) + " |", "| --- |" + " --- |" * len(VERDICTS)]
    for kind in KINDS:
        lines.append(f"| {kind} | " + " | ".join(str(confusion[(kind, verdict)]) for verdict in VERDICTS) + " |")
    lines += [
        "",
        "| task | kinds | verdicts | first auxiliary goal | pi_o's first goal | pi_o final | best aux final |",
    ]
    lines.append("| --- | --- | --- | --- | --- | --- | --- |")
    for run in sorted(runs, key=lambda run: (run["actions"], run["task_seed"])):
        final = run["evaluations"][-1]
        best_aux = max(final[name] for name in run["names"])
        cells = [
            f"{run['actions']} {run['task_seed']}",
            ", ".join(run["kinds"]),
            ", ".join(row["verdict"] for row in run["report"]),
            f"{first_reach(run['evaluations'], run['names']):.0f}",
            f"{first_reach(run['evaluations'], ['target']):.0f}",
            f"{final['target']:.1f}",
            f"{best_aux:.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task-seeds", default="0-9", help="task seeds, e.g. 0-9 (development) or 50-99 (held out)")
    parser.add_argument("--actions", nargs="+", default=["box", "discrete"], choices=["box", "discrete"])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--eval-freq", type=int, default=1_000)
    parser.add_argument("--seed", type=int, default=0, help="MRF's seed (the task seed draws the task)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    os.makedirs(os.path.join(args.out, "runs"), exist_ok=True)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    with open(os.path.join(args.out, "versions.txt"), "w") as f:
        f.write(f"command: python benchmarks/shaping_tasks.py {' '.join(argv or sys.argv[1:])}\ncommit: {commit}\n")
    jobs = [(seed, actions) for actions in args.actions for seed in parse_seeds(args.task_seeds)]
    runs = []
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {
            pool.submit(train_one, seed, actions, args.steps, args.eval_freq, args.seed): (seed, actions)
            for seed, actions in jobs
            if not os.path.exists(os.path.join(args.out, "runs", f"{actions}_{seed}.json"))
        }
        for future, (seed, actions) in futures.items():
            run = future.result()
            with open(os.path.join(args.out, "runs", f"{actions}_{seed}.json"), "w") as f:
                json.dump(run, f, indent=1, default=float)
    for seed, actions in jobs:
        with open(os.path.join(args.out, "runs", f"{actions}_{seed}.json")) as f:
            runs.append(json.load(f))
    summary = summarise(runs)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(summary)
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
