"""MRF's default on generated shaping tasks whose terms' kinds are known (``ShapingTask-v0``), beside the baselines a
user with those terms would run: the shaping report's verdicts against the kinds, and when each method's policy
reaches the goal.

Methods (``--methods``), each SAC inside MRF's own networks and update where it is not MRF, on both action spaces:

- ``mrf``: MRF's default with every term;
- ``sac``: SAC on ``r_o`` alone (MRF with ``n = 0``);
- ``oracle``: SAC on ``r_o + f_i``, one run per term ``i``; the best ``i`` is picked afterwards by its final return on
  ``r_o`` (earlier goal first on a tie): what a user who already knew which term helps would run.

Each run evaluates its policies on ``r_o`` every ``--eval-freq`` steps (one deterministic episode: the task and the
policies are deterministic). The evaluations only log, outside ``num_timesteps``. It writes
``runs/<method>_<actions>_<task seed>[_term<i>].json`` and, for the whole folder, ``summary.md``:

- the confusion matrix of kinds against the report's verdicts (``mrf``);
- per task, the kinds and verdicts, the step at which the first auxiliary policy reached the goal in an evaluation,
  and, per method, the step of its first goal and its final return;
- per method, on how many tasks its policy ends at the goal.

    OMP_NUM_THREADS=1 python benchmarks/shaping_tasks.py --task-seeds 0-9 --actions box discrete --steps 20000 \\
        --methods mrf sac oracle --jobs 2 --out results/shaping_tasks_dev
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

# A return above this on r_o reached the goal: the goal pays +100, and no episode costs more than 10 in steps.
REACHED = 50.0
METHODS = ("mrf", "sac", "oracle")


def parse_seeds(text: str) -> list[int]:
    """``"0-9"`` or ``"3"``: the task seeds."""
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def run_name(method: str, task_seed: int, actions: str, term: int | None) -> str:
    """A run's file name; its arguments are a job's, in ``train_one``'s order."""
    return f"{method}_{actions}_{task_seed}" + ("" if term is None else f"_term{term}")


def train_one(
    method: str,
    task_seed: int,
    actions: str,
    term: int | None,
    steps: int,
    eval_freq: int,
    seed: int,
    transfer: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One run on one generated task: its kinds, its evaluations and, for MRF, its final report."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_mrf import MRF
    from sb3_mrf.envs.shaping_tasks import make_shaping_task
    from sb3_mrf.evaluation import evaluate_components
    from sb3_mrf.wrappers import SHAPING_INFO_KEY, EmptyShapingWrapper

    class OneTermInTheReward(gym.Wrapper):
        """``r_o + f_term`` as the reward: the oracle single term's SAC."""

        def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward + float(info[SHAPING_INFO_KEY][term]), terminated, truncated, info

    th.set_num_threads(1)
    task, eval_env = make_shaping_task(task_seed, actions), make_shaping_task(task_seed, actions)
    env = task if method == "mrf" else EmptyShapingWrapper(OneTermInTheReward(task) if method == "oracle" else task)
    evaluations: list[dict[str, Any]] = []

    class Evaluations(BaseCallback):
        """Every policy on r_o every eval_freq steps: it only logs, so it is outside num_timesteps."""

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_freq == 0:
                returns = evaluate_components(self.model, eval_env, n_eval_episodes=1)
                evaluations.append({"step": self.num_timesteps, **returns, **stored_successes(self.model)})
            return True

    model = MRF(
        "MlpPolicy",
        env,
        policy_kwargs=dict(net_arch=[64, 64]),
        learning_starts=1000,
        seed=seed,
        transfer=transfer or "guided",
    )
    start = time.perf_counter()
    model.learn(steps, callback=Evaluations())
    run = {
        "method": method,
        "task_seed": task_seed,
        "actions": actions,
        "term": term,
        "seed": seed,
        "steps": model.num_timesteps,
        "seconds": time.perf_counter() - start,
        "kinds": list(task.unwrapped.term_kinds),
        "names": list(model.auxiliary_names),
        "evaluations": evaluations,
    }
    if method == "mrf":
        model.component_returns = {name: evaluations[-1][name] for name in model.component_names}
        report = model.shaping_report()
        run["target_first_goal"] = report.target_first_goal
        run["report"] = [{key: getattr(row, key) for key in row.__dataclass_fields__} for row in report.rows]
        run["printed"] = str(report)
    return run


def stored_successes(model: Any) -> dict[str, Any]:
    """
    What the replay holds of the goals reached so far, for the transfer's diagnosis (docs/mrf.md, "Transfer"):
    each component's successes in training, and over the stored steps of episodes that ended at the goal, how many
    there are, their mean return ``G`` from that step, ``Q_o`` of the stored action and ``Q_o`` of ``pi_o``'s mode.
    """
    import torch as th

    schedule, buffer = model.behaviour_schedule, model.replay_buffer
    if schedule is None or buffer.episode_returns is None:
        return {}
    diagnosis: dict[str, Any] = {"successes": schedule.successes.count.tolist()}
    stored = buffer.buffer_size if buffer.full else buffer.pos
    rows = np.flatnonzero(np.isfinite(buffer.episode_returns.returns[:stored, 0]))
    diagnosis["success_steps"] = len(rows)
    if len(rows):
        rows = rows[-1024:]  # the newest, to bound the cost
        data = buffer._get_samples(rows)
        with th.no_grad():
            features = model.policy.features(data.observations)
            ratings = model.rate_component_actions(features)  # [C, B] at each mode
            q_o = model.critic.min_q(features.critic, None if model.policy.discrete else data.actions)[-1]
            stored_q = q_o.gather(-1, data.actions.long()).squeeze(-1) if model.policy.discrete else q_o
        diagnosis["success_return"] = float(data.episode_returns.mean())
        diagnosis["q_o_stored_action"] = float(stored_q.mean())
        diagnosis["q_o_target_action"] = float(ratings[-1].mean())
    return diagnosis


def first_reach(evaluations: list[dict[str, Any]], names: list[str]) -> float:
    """The first evaluation step at which any of ``names`` returned at least ``REACHED`` (NaN: never)."""
    for evaluation in evaluations:
        if any(evaluation[name] >= REACHED for name in names):
            return float(evaluation["step"])
    return float("nan")


def outcome(run: dict[str, Any]) -> tuple[float, float]:
    """``pi_o``'s first goal step and final return on ``r_o``."""
    return first_reach(run["evaluations"], ["target"]), run["evaluations"][-1]["target"]


def first_goal_or_never(run: dict[str, Any]) -> float:
    """``pi_o``'s first goal step, never counting as one evaluation interval past the budget (evaluations start at one
    interval): the step that a paired test compares."""
    goal = outcome(run)[0]
    return goal if goal == goal else run["steps"] + run["evaluations"][0]["step"]


def best_oracle(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The single-term run with the best final return on ``r_o``, the earlier first goal on a tie."""

    def key(run: dict[str, Any]) -> tuple[float, float]:
        first_goal, final = outcome(run)
        return final, -(first_goal if first_goal == first_goal else float("inf"))  # NaN: never, last

    return max(runs, key=key)


def rescored_verdicts(run: dict[str, Any]) -> list[str]:
    """The verdicts of an MRF run's report rows under the current thresholds, from the evidence the run stored."""
    from sb3_mrf.mrf.report import verdict_of_evidence

    target_return = run["evaluations"][-1]["target"]
    target_reached_goal = run["target_first_goal"] == run["target_first_goal"]  # NaN: never
    return [verdict_of_evidence(row, target_return, target_reached_goal) for row in run["report"]]


def summarise(runs: list[dict[str, Any]]) -> str:
    """The confusion matrix, the per-task table and the per-method totals, as markdown."""
    from sb3_mrf.envs.shaping_tasks import KIND_VERDICTS, KINDS
    from sb3_mrf.mrf.report import VERDICTS

    by_task: dict[tuple[str, int], dict[str, Any]] = {}
    for run in runs:
        task = by_task.setdefault((run["actions"], run["task_seed"]), {"oracle": []})
        if run["method"] == "oracle":
            task["oracle"].append(run)
        else:
            task[run["method"]] = run
    mrf_runs = [task["mrf"] for task in by_task.values() if "mrf" in task]
    for run in mrf_runs:
        run["verdicts"] = rescored_verdicts(run)
    labelled = [pair for run in mrf_runs for pair in zip(run["kinds"], run["verdicts"], strict=True)]
    confusion = Counter(labelled)
    lines = ["| kind | " + " | ".join(VERDICTS) + " |", "| --- |" + " --- |" * len(VERDICTS)]
    for kind in KINDS:
        lines.append(f"| {kind} | " + " | ".join(str(confusion[(kind, verdict)]) for verdict in VERDICTS) + " |")
    right = sum(count for (kind, found), count in confusion.items() if found in KIND_VERDICTS[kind])
    # absorbed is helpful early: calling an adverse or decoy term either is the error a user pays for
    false_credit = {
        found: sum(confusion[(kind, found)] for kind in ("adverse", "decoy")) for found in ("helpful", "absorbed")
    }
    lines += [
        "",
        f"Right: {right} of {sum(confusion.values())}; adverse or decoy terms called helpful or absorbed: "
        f"{sum(false_credit.values())} (helpful {false_credit['helpful']}).",
        "",
        "",
        "| task | kinds | verdicts | first auxiliary goal | MRF: first goal, final | SAC on r_o "
        "| oracle term: kind, first goal, final |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    at_goal: Counter = Counter()
    for (actions, task_seed), task in sorted(by_task.items()):
        cells = [f"{actions} {task_seed}"]
        mrf = task.get("mrf")
        cells.append(", ".join(mrf["kinds"]) if mrf else "")
        cells.append(", ".join(mrf["verdicts"]) if mrf else "")
        cells.append(f"{first_reach(mrf['evaluations'], mrf['names']):.0f}" if mrf else "")
        for method in ("mrf", "sac"):
            if method in task:
                first_goal, final = outcome(task[method])
                cells.append(f"{first_goal:.0f}, {final:.1f}")
                at_goal[method] += final >= REACHED
            else:
                cells.append("")
        if task["oracle"]:
            best = best_oracle(task["oracle"])
            first_goal, final = outcome(best)
            cells.append(f"{best['kinds'][best['term']]}, {first_goal:.0f}, {final:.1f}")
            at_goal["oracle"] += final >= REACHED
        else:
            cells.append("")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| method | tasks | ends at the goal |", "| --- | --- | --- |"]
    for method in METHODS:
        tasks = sum(1 for task in by_task.values() if (task["oracle"] if method == "oracle" else method in task))
        if tasks:
            lines.append(f"| {method} | {tasks} | {at_goal[method]} |")
    return "\n".join([*lines, "", transfer_summary(mrf_runs), "", oracle_comparison(by_task)]) + "\n"


def oracle_comparison(by_task: dict[tuple[str, int], dict[str, Any]], resamples: int = 2000) -> str:
    """
    Issue 48's last target, as docs/results.md ("Frozen for confirmation") states it: on the tasks with an MRF run
    and the oracle single term's, the mean paired difference of the first goal (MRF's step minus the oracle's, never
    one evaluation past the budget) with its 95% bootstrap CI over tasks; MRF is later only where the CI lies above 0.
    """
    pairs = [
        (first_goal_or_never(task["mrf"]), first_goal_or_never(best_oracle(task["oracle"])))
        for task in by_task.values()
        if "mrf" in task and task["oracle"]
    ]
    if not pairs:
        return ""
    ours, oracle = np.array(pairs).T
    differences = ours - oracle
    rng = np.random.default_rng(0)
    means = differences[rng.integers(len(differences), size=(resamples, len(differences)))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    verdict = "later than the oracle" if low > 0 else "not later than the oracle"
    return (
        f"First goal against the oracle single term, on {len(pairs)} tasks: MRF's mean {ours.mean():.0f}, the "
        f"oracle's {oracle.mean():.0f}; MRF minus the oracle {differences.mean():+.0f} [{low:+.0f}, {high:+.0f}] "
        f"(95% bootstrap CI, {resamples} resamples): {verdict}."
    )


def transfer_counts(mrf_runs: list[dict[str, Any]]) -> tuple[int, int, int, int]:
    """
    Issue 48's counts: the runs where an auxiliary policy reached the goal in an evaluation, those where ``pi_o`` did
    too, and within 20% of the budget after it, and the runs where ``pi_o`` ends at least at its best auxiliary's
    return.
    """
    taught = [
        run
        for run in mrf_runs
        if first_reach(run["evaluations"], run["names"]) == first_reach(run["evaluations"], run["names"])
    ]
    followed = within = 0
    for run in taught:
        auxiliary_goal, target_goal = first_reach(run["evaluations"], run["names"]), outcome(run)[0]
        followed += target_goal == target_goal
        within += target_goal - auxiliary_goal <= 0.2 * run["steps"]  # False on NaN
    as_good = sum(outcome(run)[1] >= max(run["evaluations"][-1][name] for name in run["names"]) for run in mrf_runs)
    return len(taught), followed, within, as_good


def transfer_summary(mrf_runs: list[dict[str, Any]]) -> str:
    """``transfer_counts`` in a sentence."""
    if not mrf_runs:
        return ""
    taught, followed, within, as_good = transfer_counts(mrf_runs)
    return (
        f"Transfer: an auxiliary policy reached the goal on {taught} of {len(mrf_runs)} runs; pi_o reached it "
        f"too on {followed}, within 20% of the budget after it on {within}. pi_o's final return is at least its best "
        f"auxiliary's on {as_good} of {len(mrf_runs)}."
    )


def read_runs(folder: str) -> list[dict[str, Any]]:
    """Every run stored in ``folder``'s ``runs/``."""
    runs_dir = os.path.join(folder, "runs")
    runs = []
    for name in sorted(os.listdir(runs_dir)):
        with open(os.path.join(runs_dir, name)) as f:
            runs.append(json.load(f))
    return runs


def paired_comparison(runs: list[dict[str, Any]], baseline_runs: list[dict[str, Any]]) -> str:
    """
    MRF's runs against another form's on the same tasks (at equal counted steps), as markdown: issue 48's counts on
    each side, the tasks where only one side ends at the goal with the exact two-sided sign test, and ``pi_o``'s first
    goal (never: the budget plus one evaluation) with the paired two-sided Wilcoxon test.
    """
    from scipy.stats import binomtest, wilcoxon

    def by_task(some_runs: list[dict[str, Any]]) -> dict[tuple[str, int], dict[str, Any]]:
        return {(run["actions"], run["task_seed"]): run for run in some_runs if run["method"] == "mrf"}

    ours, theirs = by_task(runs), by_task(baseline_runs)
    tasks = sorted(set(ours) & set(theirs))
    if not tasks:
        return "No task has an MRF run on both sides."
    lines = [
        f"Paired on {len(tasks)} tasks (this folder | the other):",
        "",
        "| side | aux reached / pi_o reached / within 20% | ends at the goal | final >= best aux | first goal, mean |",
        "| --- | --- | --- | --- | --- |",
    ]
    ends, first_goals = {}, {}
    for side, side_runs in (("this", ours), ("other", theirs)):
        paired = [side_runs[task] for task in tasks]
        ends[side] = [outcome(run)[1] >= REACHED for run in paired]
        first_goals[side] = [first_goal_or_never(run) for run in paired]
        counts = transfer_counts(paired)
        lines.append(
            f"| {side} | {counts[0]} / {counts[1]} / {counts[2]} | {sum(ends[side])} | {counts[3]} | "
            f"{sum(first_goals[side]) / len(tasks):.0f} |"
        )
    only_ours = sum(a and not b for a, b in zip(ends["this"], ends["other"], strict=True))
    only_theirs = sum(b and not a for a, b in zip(ends["this"], ends["other"], strict=True))
    sign_p = binomtest(only_ours, only_ours + only_theirs).pvalue if only_ours + only_theirs else 1.0
    differs = any(a != b for a, b in zip(first_goals["this"], first_goals["other"], strict=True))
    wilcoxon_p = wilcoxon(first_goals["this"], first_goals["other"]).pvalue if differs else 1.0
    lines += [
        "",
        f"Ends at the goal on one side only: this {only_ours}, the other {only_theirs} (sign test p = {sign_p:.2f}). "
        f"First goal: Wilcoxon p = {wilcoxon_p:.2f}.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task-seeds", default="0-9", help="task seeds, e.g. 0-9 (development) or 50-99 (held out)")
    parser.add_argument("--actions", nargs="+", default=["box", "discrete"], choices=["box", "discrete"])
    parser.add_argument("--methods", nargs="+", default=["mrf"], choices=METHODS)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--eval-freq", type=int, default=1_000)
    parser.add_argument("--seed", type=int, default=0, help="the learners' seed (the task seed draws the task)")
    parser.add_argument(
        "--transfer", type=json.loads, default=None, help="MRF's transfer fields as JSON, e.g. '{\"guide_coef\": 0}'"
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", required=True)
    parser.add_argument(
        "--summarise-only", action="store_true", help="train nothing: re-judge and summarise the runs in --out"
    )
    parser.add_argument(
        "--compare-with",
        nargs="+",
        default=[],
        help="folders of another form's runs on the same tasks: the summary ends with the paired comparison",
    )
    args = parser.parse_args(argv)
    from sb3_mrf.envs.shaping_tasks import ShapingTask

    runs_dir = os.path.join(args.out, "runs")
    os.makedirs(runs_dir, exist_ok=True)
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    if not args.summarise_only:
        with open(os.path.join(args.out, "versions.txt"), "a") as f:  # one line per command that added runs
            command = shlex.join(["python", "benchmarks/shaping_tasks.py", *(argv or sys.argv[1:])])
            f.write(f"command: {command}\ncommit: {commit}\n")
    jobs = []
    for actions in args.actions if not args.summarise_only else ():
        for task_seed in parse_seeds(args.task_seeds):
            n_terms = len(ShapingTask(task_seed, actions).term_kinds)
            for method in args.methods:
                jobs += [
                    (method, task_seed, actions, term) for term in (range(n_terms) if method == "oracle" else [None])
                ]
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {
            pool.submit(train_one, *job, args.steps, args.eval_freq, args.seed, args.transfer): job
            for job in jobs
            if not os.path.exists(os.path.join(runs_dir, run_name(*job) + ".json"))
        }
        for future, job in futures.items():
            run = {**future.result(), "commit": commit}
            with open(os.path.join(runs_dir, run_name(*job) + ".json"), "w") as f:
                json.dump(run, f, indent=1, default=float)
    runs = read_runs(args.out)
    summary = summarise(runs)
    if args.compare_with:
        baseline_runs = [run for folder in args.compare_with for run in read_runs(folder)]
        summary += "\n" + paired_comparison(runs, baseline_runs)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(summary)
    print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
