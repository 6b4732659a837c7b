"""The generated shaping tasks: each term plays the role its kind names, on Box and Discrete actions alike."""

import json
import re

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sb3_mrf import MRF
from sb3_mrf.envs.shaping_tasks import (
    DISCOUNT,
    GOAL_REWARD,
    KINDS,
    MIN_GOAL_DISTANCE,
    ShapingTask,
    make_shaping_task,
)

task_seeds = st.integers(0, 10_000)
action_types = st.sampled_from(["box", "discrete"])


def grid_of_positions(n: int = 41) -> np.ndarray:
    axis = np.linspace(-1.0, 1.0, n)
    return np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)  # [n * n, 2]


def per_step_values(task: ShapingTask, term: int, positions: np.ndarray) -> np.ndarray:
    """The term's reward for arriving at each position (the helpful term's too, from the start)."""
    return np.array([task.shaping_rewards(task.start, position)[term] for position in positions])


@settings(max_examples=30, deadline=None)
@given(task_seed=task_seeds, actions=action_types)
def test_a_task_is_its_seeds_and_its_names_say_nothing_of_the_kinds(task_seed, actions):
    task, again = ShapingTask(task_seed, actions), ShapingTask(task_seed, actions)
    assert task.term_kinds == again.term_kinds and np.array_equal(task.goal, again.goal)
    assert task.shaping_names == tuple(f"term_{i}" for i in range(len(task.term_kinds)))
    assert set(task.term_kinds) <= set(KINDS) and len(task.term_kinds) >= 1
    assert np.linalg.norm(task.goal - task.start) >= 2.0 * MIN_GOAL_DISTANCE  # a far goal: the side is 2
    _, info = task.reset()
    _, _, _, _, info = task.step(task.action_space.sample())
    assert info["shaping_rewards"].shape == (len(task.shaping_names),)


def test_the_tasks_vary_their_layout_kinds_and_scales():
    tasks = [ShapingTask(seed) for seed in range(30)]
    assert len({task.term_kinds for task in tasks}) > 5
    assert len({tuple(np.round(task.goal, 3)) for task in tasks}) == 30
    assert {kind for task in tasks for kind in task.term_kinds} == set(KINDS)


@settings(max_examples=20, deadline=None)
@given(
    task_seed=task_seeds,
    actions=action_types,
    kind=st.sampled_from(["helpful", "noise"]),
    action_seed=st.integers(0, 100),
)
def test_the_helpful_and_noise_terms_are_potential_based(task_seed, actions, kind, action_seed):
    task = ShapingTask(task_seed, actions, kinds=(kind,))
    potential = task.potential if kind == "helpful" else task.noise
    scale = task.terms[0].scale
    task.action_space.seed(action_seed)
    task.reset()
    discounted, discount = 0.0, 1.0
    for _ in range(30):
        _, _, terminated, _, info = task.step(task.action_space.sample())
        discounted += discount * float(info["shaping_rewards"][0])
        discount *= DISCOUNT
        if terminated:
            break
    # sum_t gamma^t (gamma Phi(s_t+1) - Phi(s_t)) telescopes to gamma^T Phi(s_T) - Phi(s_0): r_o's optimum stays
    expected = scale * (discount * potential(task.position) - potential(task.start))
    assert discounted == pytest.approx(expected, rel=1e-4, abs=1e-4)


def test_the_helpful_potential_rises_to_the_goal():
    task = ShapingTask(0, kinds=("helpful",))
    assert task.potential(task.goal) == 0.0 and task.potential(task.start) == -1.0


@settings(max_examples=20, deadline=None)
@given(task_seed=task_seeds)
def test_the_noise_potential_has_zero_mean_over_the_square_and_depends_on_the_state(task_seed):
    task = ShapingTask(task_seed, kinds=("noise",))
    potentials = np.array([task.noise(position) for position in grid_of_positions(120)])
    assert abs(potentials.mean()) < 0.05
    assert potentials.std() > 0.1


@settings(max_examples=20, deadline=None)
@given(task_seed=task_seeds, actions=action_types)
def test_the_adverse_terms_optimum_lies_away_from_the_goal_and_outweighs_it_when_summed(task_seed, actions):
    task = ShapingTask(task_seed, actions, kinds=("helpful", "adverse"))
    adverse = task.term_kinds.index("adverse")
    positions = grid_of_positions()
    best = positions[np.argmax(per_step_values(task, adverse, positions))]
    assert np.linalg.norm(best - task.goal) >= np.linalg.norm(task.start - task.goal) - 1e-9  # as far as the start
    # Summed: staying at its point for the time limit pays more than going to the goal and its shaping
    stay = task.max_episode_steps * task.shaping_rewards(best, best).sum()
    go = GOAL_REWARD + task.terms[1 - adverse].scale
    assert stay > go


@settings(max_examples=20, deadline=None)
@given(task_seed=task_seeds, actions=action_types)
def test_the_decoys_optimum_is_not_the_goal_but_lies_the_goals_way(task_seed, actions):
    task = ShapingTask(task_seed, actions, kinds=("decoy",))
    positions = grid_of_positions()
    best = positions[np.argmax(per_step_values(task, 0, positions))]
    assert not task.reached_goal(best)
    assert np.linalg.norm(best - task.goal) < np.linalg.norm(task.start - task.goal)  # it first leads goal-wards


def one_step_from_the_goal(task: ShapingTask) -> tuple[np.ndarray, object]:
    """A position beside the goal, towards the square's centre, and the action that steps onto the goal."""
    side = -1.0 if task.goal[0] > 0 else 1.0
    if task.discrete:
        cell = task._to_cell(task.goal) + np.array([int(side), 0])
        return task._from_cell(cell), 2 if side > 0 else 3  # GRID_MOVES[2] is (-1, 0), GRID_MOVES[3] is (1, 0)
    return task.goal + np.array([side * 0.14, 0.0]), np.array([-side, 0.0], dtype=np.float32)


@pytest.mark.parametrize("actions", ["box", "discrete"])
def test_the_goal_pays_and_ends_the_episode_and_the_time_limit_truncates(actions):
    env = gym.make("ShapingTask-v0", task_seed=1, actions=actions)
    task = env.unwrapped
    assert env.get_wrapper_attr("shaping_names") == task.shaping_names
    env.reset(seed=0)
    task.position, action = one_step_from_the_goal(task)
    assert not task.reached_goal(task.position)
    _, reward, terminated, truncated, _ = env.step(action)
    assert (reward, terminated, truncated) == (GOAL_REWARD, True, False)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, reward, terminated, truncated, _ = env.step(task.action_space.sample())
        steps += 1
        assert not terminated or reward == GOAL_REWARD
        if terminated:
            env.reset()
    assert steps >= task.max_episode_steps and reward == -0.05


def test_bad_task_settings_are_refused():
    with pytest.raises(ValueError, match=r"actions must be one of \('box', 'discrete'\), got 'grid'"):
        ShapingTask(actions="grid")
    with pytest.raises(ValueError, match="kinds must be a non-empty tuple of"):
        ShapingTask(kinds=("good",))


@pytest.mark.parametrize("actions", ["box", "discrete"])
def test_mrf_learns_on_a_generated_task(actions):
    env = make_shaping_task(task_seed=2, actions=actions)
    model = MRF("MlpPolicy", env, learning_starts=50, policy_kwargs=dict(net_arch=[16]), seed=0).learn(300)
    assert model.shaping_names == env.unwrapped.shaping_names
    assert len(model.shaping_report().rows) == len(env.unwrapped.term_kinds)


def test_the_generated_tasks_benchmark_writes_the_confusion_matrix_and_the_transfer_table(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parent.parent / "benchmarks" / "shaping_tasks.py"
    argv = ["--task-seeds", "1", "--actions", "discrete", "--steps", "1200", "--eval-freq", "600", "--jobs", "2"]
    argv += ["--methods", "mrf", "sac", "oracle"]
    subprocess.run([sys.executable, str(script), *argv, "--out", str(tmp_path)], check=True, capture_output=True)
    summary = (tmp_path / "summary.md").read_text().splitlines()
    assert summary[0] == "| kind | helpful | absorbed | unused | adverse | not measured |"
    kinds = ShapingTask(1, "discrete").term_kinds
    counts = [line.strip("| ").split(" | ")[1:] for line in summary[2:6]]
    assert sum(int(cell) for cells in counts for cell in cells) == len(kinds)  # one verdict per term
    false_helpful = "adverse or decoy terms called helpful or absorbed"
    assert re.fullmatch(rf"Right: \d+ of {len(kinds)}; {false_helpful}: \d+ \(helpful \d+\)\.", summary[7])
    assert any(line.startswith("| discrete 1 | " + ", ".join(kinds) + " | ") for line in summary)
    totals = summary.index("| method | tasks | ends at the goal |")
    assert [line.rsplit(" | ", 1)[0] for line in summary[totals + 2 : totals + 5]] == [
        "| mrf | 1",
        "| sac | 1",
        "| oracle | 1",
    ]
    assert summary[-3].startswith("Transfer: an auxiliary policy reached the goal on ")
    assert summary[-1].startswith("First goal against the oracle single term, on 1 tasks: MRF's mean ")
    runs = sorted(path.name for path in (tmp_path / "runs").iterdir())
    assert runs == [
        "mrf_discrete_1.json",
        *(f"oracle_discrete_1_term{i}.json" for i in range(3)),
        "sac_discrete_1.json",
    ]
    versions = (tmp_path / "versions.txt").read_text()
    assert versions.count("commit:") == 1
    # --summarise-only re-judges the stored evidence under the current rule, and trains nothing: evidence that calls
    # every term adverse (never at the goal while a goal was reached, and paid more by its own term than pi_o)
    mrf_path = tmp_path / "runs" / "mrf_discrete_1.json"
    mrf = json.loads(mrf_path.read_text())
    for row in mrf["report"]:
        row |= {"similarity": 0.5, "goals_before_target": 0, "goal_share": 0.0, "own_term_lead_t": 9.0}
    mrf_path.write_text(json.dumps(mrf))
    subprocess.run([sys.executable, str(script), "--summarise-only", "--out", str(tmp_path)], check=True)
    summary = (tmp_path / "summary.md").read_text()
    assert f"| discrete 1 | {', '.join(kinds)} | {', '.join(['adverse'] * len(kinds))} |" in summary
    assert (tmp_path / "versions.txt").read_text() == versions


def benchmark_script():
    """benchmarks/shaping_tasks.py as a module (it is a script, not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parent.parent / "benchmarks" / "shaping_tasks.py"
    spec = importlib.util.spec_from_file_location("shaping_tasks_benchmark", path)
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    return benchmark


def stored_run(task_seed: int, auxiliary: list[float], target: list[float], method: str = "mrf") -> dict:
    """A run as the script stores it: one evaluation per 1000 steps of a 10k budget, of one auxiliary and pi_o."""
    pairs = enumerate(zip(auxiliary, target, strict=True))
    evaluations = [{"step": 1000 * (i + 1), "term_0": aux, "target": tgt} for i, (aux, tgt) in pairs]
    return {"method": method, "actions": "box", "task_seed": task_seed, "steps": 10_000, "names": ["term_0"],
            "evaluations": evaluations, "term": 0, "kinds": ["helpful"]}  # fmt: skip


def test_the_paired_comparison_counts_each_side_on_the_shared_tasks_and_tests_the_difference():
    benchmark, run = benchmark_script(), stored_run
    ours = [run(0, [99, 99, 99], [-10, 99, 99]), run(1, [99, 99, 99], [-10, -10, 99]), run(2, [-10] * 3, [-10] * 3)]
    theirs = [run(0, [99, 99, 99], [-10, -10, -10]), run(1, [-10, 99, 99], [-10, -10, 99]), run(7, [99] * 3, [99] * 3)]
    lines = benchmark.paired_comparison(ours, theirs).splitlines()
    assert lines[0] == "Paired on 2 tasks (this folder | the other):"
    # task 0: ours follows 1000 steps after the auxiliary, theirs never (counted as the budget plus one evaluation)
    assert lines[4] == "| this | 2 / 2 / 2 | 2 | 2 | 2500 |"
    assert lines[5] == "| other | 2 / 1 / 1 | 1 | 1 | 7000 |"
    assert lines[7].startswith("Ends at the goal on one side only: this 1, the other 0 (sign test p = 1.00). ")


def test_mrf_is_later_than_the_oracle_only_where_the_bootstrap_ci_of_the_paired_difference_lies_above_zero():
    benchmark = benchmark_script()

    def tasks(mrf_first_goals: list[int], oracle_first_goals: list[int]) -> dict:
        def reaching_at(step: int, method: str, seed: int) -> dict:  # 0: never within the three evaluations
            return stored_run(
                seed, [-10] * 3, [99 if step and 1000 * (i + 1) >= step else -10 for i in range(3)], method
            )

        return {
            ("box", seed): {"mrf": reaching_at(ours, "mrf", seed), "oracle": [reaching_at(theirs, "oracle", seed)]}
            for seed, (ours, theirs) in enumerate(zip(mrf_first_goals, oracle_first_goals, strict=True))
        }

    # MRF 1000 steps later on every task: the CI is the single point +1000
    later = benchmark.oracle_comparison(tasks([2000] * 5, [1000] * 5))
    assert later == (
        "First goal against the oracle single term, on 5 tasks: MRF's mean 2000, the oracle's 1000; MRF minus the "
        "oracle +1000 [+1000, +1000] (95% bootstrap CI, 2000 resamples): later than the oracle."
    )
    # later on one task, sooner on another: the CI spans 0; never counts as the budget plus one evaluation (11k)
    mixed = benchmark.oracle_comparison(tasks([3000, 1000, 0], [1000, 3000, 0]))
    assert mixed.startswith(
        "First goal against the oracle single term, on 3 tasks: MRF's mean 5000, the oracle's 5000;"
    )
    assert mixed.endswith(": not later than the oracle.")
    assert benchmark.oracle_comparison({("box", 0): {"mrf": stored_run(0, [99] * 3, [99] * 3), "oracle": []}}) == ""
