"""The benchmark harness: aggregation, resume, method configs, evaluation on r_o, and one tiny end-to-end run."""

import csv
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from rl_zoo3.utils import get_wrapper_class
from scipy import stats
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env

from sb3_mrf import MRF
from sb3_mrf.benchmark.aggregation import (
    CONTENDER,
    collect,
    comparison_rows,
    group_runs,
    read_archive,
    report_rows,
    summarise,
    verdict_counts,
    with_oracle_term,
    write_raw,
    write_tables,
)
from sb3_mrf.benchmark.methods import (
    ENVS,
    METHODS,
    ORACLE_TERM,
    PAPER_METHODS,
    PAPERS_TRANSFER,
    SUITES,
    TRANSFER_METHODS,
    RunSpec,
    is_finished,
    make_run_spec,
    novelty_bonus_wrappers,
    read_zoo_config,
    read_zoo_entry,
    term_method,
)
from sb3_mrf.benchmark.orso import ORSO
from sb3_mrf.benchmark.records import (
    RunRecord,
    area_under_curve,
    final_window,
    iqm_curve_with_ci,
    iqm_with_ci,
    solve_fraction,
)
from sb3_mrf.benchmark.runner import git_head, main, relocated, run_all, run_one, write_versions
from sb3_mrf.callbacks import BenchmarkDiagnosticsCallback, DenseReturnCallback
from sb3_mrf.mrf.report import REPORT_COLUMNS
from sb3_mrf.mrf.transfer import TransferConfig
from sb3_mrf.wrappers import (
    ORIGINAL_REWARD_INFO_KEY,
    SHAPING_INFO_KEY,
    EmptyShapingWrapper,
    SingleShapingWrapper,
    SummedShapingWrapper,
)
from sb3_mrf.zoo import config_path


def test_iqm_is_the_interquartile_mean_and_its_ci_contains_it():
    scores = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0])
    iqm, low, high = iqm_with_ci(scores, reps=500)
    assert iqm == pytest.approx(stats.trim_mean(scores, 0.25))  # the outlier 100 is trimmed
    assert low <= iqm <= high
    assert high < 100.0


def test_iqm_of_identical_seeds_has_a_zero_width_ci():
    iqm, low, high = iqm_with_ci(np.full(5, 99.8), reps=200)
    assert iqm == low == high == pytest.approx(99.8)


def test_iqm_curve_follows_synthetic_learning_curves():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 11)
    curves = 100 * t[None, :] + rng.normal(0, 1, (6, 11))  # [seeds, T], a noisy ramp
    iqm, ci = iqm_curve_with_ci(curves, reps=200)
    assert iqm.shape == (11,) and ci.shape == (2, 11)
    assert np.all(ci[0] <= iqm + 1e-9) and np.all(iqm <= ci[1] + 1e-9)
    np.testing.assert_allclose(iqm, 100 * t, atol=3.0)


def test_area_under_curve_is_the_mean_return_over_evaluations():
    curves = np.array([[0.0, 50.0, 100.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(area_under_curve(curves), [50.0, 0.0])


def test_solve_fraction_counts_final_returns_at_the_threshold():
    assert solve_fraction(np.array([99.8, 99.8, -1.0, 90.0]), 90.0) == 0.75
    assert np.isnan(solve_fraction(np.array([1.0]), None))


def _fake_spec(tmp_path) -> RunSpec:
    return make_run_spec("RandomWalk-v0", "dqn", 0, "small", str(tmp_path))


def test_a_finished_run_is_not_redone(tmp_path):
    spec = _fake_spec(tmp_path)
    os.makedirs(spec.run_dir)
    np.savez(os.path.join(spec.run_dir, "evaluations.npz"), timesteps=[1], results=[[1.0]])
    assert not is_finished(spec)  # no final model yet: interrupted
    open(os.path.join(spec.run_dir, f"{spec.env_id}.zip"), "w").close()
    assert is_finished(spec)
    assert run_one(spec)[1] == "skipped"


def test_an_unfinished_run_is_started_again_from_scratch(tmp_path, monkeypatch):
    spec = _fake_spec(tmp_path)
    os.makedirs(spec.run_dir)
    stale = os.path.join(spec.run_dir, "evaluations.npz")
    np.savez(stale, timesteps=[1], results=[[1.0]])
    monkeypatch.setattr(RunSpec, "command", lambda self: ["true"])  # train nothing
    _, status, _ = run_one(spec)
    assert status.startswith("failed") and not os.path.exists(stale)


def test_methods_map_to_the_shipped_configs():
    discrete_sac = make_run_spec("RandomWalk-v0", "sac_rs", 0, "small", "out")
    assert discrete_sac.algo == "mrf"  # SB3's SAC has no Discrete version: MRF with n = 0
    assert discrete_sac.hyperparams["env_wrapper"] == [
        "sb3_mrf.wrappers.SummedShapingWrapper",
        "sb3_mrf.wrappers.EmptyShapingWrapper",
    ]
    assert discrete_sac.hyperparams["original_reward_auxiliary"] is False  # n = 0, not m = 1
    box_sac = make_run_spec("MountainCarContinuousShaped-v1", "sac_pbrs", 0, "small", "out")
    assert (box_sac.algo, os.path.basename(box_sac.conf)) == ("sac", "sac_potential.yml")
    assert make_run_spec("RandomWalk-v0", "mrf", 0, "small", "out").hyperparams["reg_coef"] == 0.0
    assert make_run_spec("RandomWalk-v0", "mrf_reg", 0, "small", "out").hyperparams["reg_coef"] == 10.0
    assert make_run_spec("RandomWalk-v0", "mrf_reg_adv", 0, "small", "out").hyperparams["fusion"] == "advantage"
    paper_bound = make_run_spec("MountainCarContinuous-v0", "mrf_reg_kl1", 0, "small", "out").hyperparams
    assert paper_bound["kl_coef"] == 1.0  # the paper form's tuned value there is 100
    paper_form = make_run_spec("MountainCarContinuous-v0", "mrf_reg", 0, "small", "out").hyperparams
    assert (paper_form["transfer"], paper_form["kl_coef"]) == ("paper", 100.0)
    # The default is the entry as it is, its transfer too: the segments of Hungry-Thirsty's, the only one that sets any
    for env_id in ENVS:
        default = make_run_spec(env_id, "mrf_default", 0, "small", "out").hyperparams
        assert set(default) <= {"callback", *ENVS[env_id].small_hyperparams}, env_id
    segments = read_zoo_entry(config_path("mrf.yml"), "HungryThirsty-v0")["transfer"]
    assert segments == {"segment_length": 20, "auxiliary_segment_length": 20}
    with pytest.raises(ValueError, match="no state potential"):
        make_run_spec("HungryThirsty-v0", "sac_pbrs", 0, "small", "out")
    with pytest.raises(ValueError, match="Discrete"):
        make_run_spec("HopperShaped-v5", "dqn", 0, "small", "out")
    with pytest.raises(ValueError, match="unknown method 'ppo', expected one of"):
        make_run_spec("RandomWalk-v0", "ppo", 0, "small", "out")
    with pytest.raises(ValueError, match="unknown backend 'slurm', expected 'local' or 'ray'"):
        run_all([], backend="slurm")
    tqc = make_run_spec("LunarLanderContinuousSparse-v3", "tqc", 0, "small", "out")
    assert (tqc.algo, os.path.basename(tqc.conf)) == ("tqc", "tqc_original.yml")
    with pytest.raises(ValueError, match="tqc needs Box actions, RandomWalk-v0 has Discrete actions"):
        make_run_spec("RandomWalk-v0", "tqc", 0, "small", "out")


def test_help_prints_every_method_with_its_description(capsys):
    with pytest.raises(SystemExit) as exit_status:
        main(["--help"])
    assert exit_status.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    for name, method in METHODS.items():
        assert method.name == name
        assert method.description and "\n" not in method.description, name
        assert any(line.split()[:1] == [name] and line.endswith(method.description) for line in lines), name


def test_every_method_of_every_suite_is_in_the_table():
    suite_methods = {method for suite in SUITES.values() for methods in suite.values() for method in methods}
    assert suite_methods <= set(METHODS)
    assert {method for setup in ENVS.values() for method in setup.methods} == set(METHODS)  # none unused


EMPTY, SUMMED = "sb3_mrf.wrappers.EmptyShapingWrapper", "sb3_mrf.wrappers.SummedShapingWrapper"
# How e3d1702 ran each method that stays: (algo, conf) on Box actions and on Discrete actions (None: not defined)
KEPT_RECIPES = {
    "sac": (("sac", "sac_original.yml"), ("mrf", "mrf.yml")),
    "sac_rs": (("sac", "sac_shaping.yml"), ("mrf", "mrf.yml")),
    "sac_pbrs": (("sac", "sac_potential.yml"), ("mrf", "mrf.yml")),
    "sac_novelty": (("sac", "sac_original.yml"), ("mrf", "mrf.yml")),
    **{method: (("mrf", "mrf.yml"),) * 2 for method in (*PAPER_METHODS, "mrf_reg_kl1", "mrf_5", "mrf_default_2q")},
    **{method: (("mrf", "mrf.yml"),) * 2 for method in TRANSFER_METHODS},
    "dqn": (None, ("dqn", "dqn_original.yml")),
    "sac_gsde": (("sac", "sac_gsde.yml"), None),
    "tqc": (("tqc", "tqc_original.yml"), None),
}
# Added since e3d1702: the oracle single term's runs and ORSO (reward_selection_methods), and SAC at MRF's nets
ADDED_BASELINES = {"sac_mrf_nets"}
# ...and the env_wrapper each set where it set one (elsewhere: the entry's): the Discrete SAC baselines' MRF with
# n = 0, sac_novelty's term, and the paper's shaping list of the paper's methods where the entry's adds to it
NOVELTY = "sb3_mrf.shaping_sets.CountNoveltyShaping"
POTENTIAL = "sb3_mrf.shaping_sets.PotentialShaping"
KEPT_WRAPPERS = {
    ("RandomWalk-v0", "sac"): [EMPTY],
    ("RandomWalk-v0", "sac_rs"): [SUMMED, EMPTY],
    ("RandomWalk-v0", "sac_pbrs"): [
        {POTENTIAL: {"potential": "sb3_mrf.shaping_sets.random_walk_potential", "gamma": 0.99}},
        EMPTY,
    ],
    ("HungryThirsty-v0", "sac"): [EMPTY],
    # summed shaping sums every term of MRF's entry: unlike at e3d1702 (changed in f79c15b), with the entry's novelty
    # term where it has one
    ("HungryThirsty-v0", "sac_rs"): [{NOVELTY: {"beta": 1.0}}, SUMMED, EMPTY],
    ("MountainCarContinuousShaped-v1", "sac_rs"): [{NOVELTY: {"beta": 1.0, "bin_size": [0.1, 0.01]}}, SUMMED],
    ("MountainCarContinuous-v0", "sac_rs"): ["sb3_mrf.shaping_sets.MountainCarContinuousShaping", SUMMED],
    ("LunarLanderContinuousSparse-v3", "sac_rs"): [
        {"sb3_mrf.wrappers.SummedShapingTerm": {"keep_terms": False}},
        SUMMED,
    ],
    ("HopperShaped-v5", "sac_rs"): [SUMMED],
    ("HungryThirsty-v0", "sac_novelty"): [EMPTY, {NOVELTY: {"beta": 1.0}}, SUMMED, EMPTY],
    ("MountainCarContinuousShaped-v1", "sac_novelty"): [
        EMPTY,
        {NOVELTY: {"beta": 1.0, "bin_size": [0.1, 0.01]}},
        SUMMED,
    ],
    **{
        (env_id, method): None
        for env_id in ("HungryThirsty-v0", "MountainCarContinuousShaped-v1", "LunarLanderContinuousSparse-v3")
        for method in (*PAPER_METHODS, "mrf_reg_kl1", "mrf_5")
        if method in ENVS[env_id].methods
    },
}


def reward_selection_methods(env_id: str) -> set[str]:
    """The baselines added since e3d1702 on an env: a sac_term<i> per term of its entry, and ORSO on Box actions."""
    setup = ENVS[env_id]
    return {term_method(i) for i in range(len(setup.shaping_terms))} | (set() if setup.discrete else {"orso"})


@pytest.mark.parametrize("env_id", sorted(ENVS))
def test_the_kept_methods_run_the_algo_conf_and_wrappers_they_ran_before(env_id):
    setup = ENVS[env_id]
    kept = [method for method in setup.methods if method in KEPT_RECIPES]
    assert set(setup.methods) - set(kept) - ADDED_BASELINES == reward_selection_methods(env_id)  # tested below
    for method in kept:
        spec = make_run_spec(env_id, method, 0, "full", "out")
        box, discrete = KEPT_RECIPES[method]
        assert (spec.algo, os.path.basename(spec.conf)) == (discrete if setup.discrete else box), method
        assert spec.hyperparams.get("env_wrapper", "the entry's") == KEPT_WRAPPERS.get((env_id, method), "the entry's")
        callbacks = [next(iter(callback)) for callback in spec.hyperparams.get("callback", [])]
        diagnostics = ["sb3_mrf.callbacks.BenchmarkDiagnosticsCallback"] if spec.algo == "mrf" else []
        dense = ["sb3_mrf.callbacks.DenseReturnCallback"] if setup.dense_return else []
        assert callbacks == diagnostics + dense, method


# MRF's constructor parameters that TransferConfig replaced or that were deleted with the evaluated guide
REMOVED_PARAMETERS = {
    "target_gamma",
    "target_bootstrap",
    "target_objective",
    "behaviour",
    "behaviour_kwargs",
    "episode_return_bound",
    "diagnostic_interval",
    "guide_coef",
    "guide_margin",
    "guide_eval_freq",
    "guide_eval_episodes",
    "guide_eval_memory",
    "guide_eval_env",
    "reg_norm",
}


def test_no_method_passes_a_removed_mrf_parameter():
    for env_id in ENVS:
        for method in METHODS:
            try:
                spec = make_run_spec(env_id, method, 0, "small", "out")
            except ValueError:
                continue  # not defined there
            assert not REMOVED_PARAMETERS & set(spec.hyperparams), (env_id, method)


# The zoo's tuned TQC entry that each Box env's tqc_original.yml entry copies: the task under the env's r_o
TQC_ZOO_ENTRIES = {
    "MountainCarContinuousShaped-v1": "MountainCarContinuous-v0",
    "MountainCarContinuous-v0": "MountainCarContinuous-v0",
    "LunarLanderContinuousSparse-v3": "LunarLanderContinuous-v3",
    "HopperShaped-v5": "Hopper-v4",
}


def test_the_tqc_baseline_runs_the_zoos_tuned_entries_on_every_box_env():
    import rl_zoo3

    zoo = read_zoo_config(os.path.join(os.path.dirname(rl_zoo3.__file__), "hyperparams", "tqc.yml"))
    ours = read_zoo_config(config_path("tqc_original.yml"))
    box_envs = sorted(env_id for env_id, setup in ENVS.items() if not setup.discrete)
    assert sorted(ours) == sorted(TQC_ZOO_ENTRIES) == box_envs
    for env_id, zoo_id in TQC_ZOO_ENTRIES.items():
        assert ours[env_id] == zoo[zoo_id], env_id
        assert "tqc" in SUITES["paper"][env_id] and "tqc" in SUITES["transfer"][env_id], env_id


def test_a_tiny_tqc_run_trains_sb3_contribs_tqc_through_the_zoo(tmp_path):
    from sb3_contrib import TQC

    spec = make_run_spec("HopperShaped-v5", "tqc", 0, "small", str(tmp_path))
    spec.n_timesteps, spec.eval_freq, spec.eval_episodes = 200, 200, 1
    spec.hyperparams |= {"learning_starts": 100, "policy_kwargs": {"net_arch": [16]}}
    assert run_one(spec)[1] == "done"
    model = TQC.load(os.path.join(spec.run_dir, f"{spec.env_id}.zip"), device="cpu")
    assert model.top_quantiles_to_drop_per_net == 5  # the zoo's Hopper entry
    assert model._n_updates == 100  # one gradient step per env step after learning_starts
    [row] = summarise(group_runs(collect([spec])))
    assert (row["env"], row["method"], row["seeds"], row["steps"]) == ("HopperShaped-v5", "tqc", 1, 200)


def test_hungry_thirsty_runs_the_papers_component_lists(tmp_path):
    """Sec. 4.2: MRF_0 is discrete SAC (no component but the target), MRF_5 has r1..r3 and the f = 0 auxiliary."""
    out = str(tmp_path / "bench")
    args = ["--suite", "hungry_thirsty", "--seeds", "1", "--methods", "sac", "mrf_5", "--n-timesteps", "200"]
    assert main([*args, "--out", out]) == 0
    names = {
        method: list(
            np.load(os.path.join(out, "runs", "HungryThirsty-v0", method, "seed0", "diagnostics.npz"))[
                "component_names"
            ]
        )
        for method in ("sac", "mrf_5")
    }
    assert names == {"sac": ["target"], "mrf_5": ["consume", "count_norm", "singh_optimal", "original", "target"]}
    with pytest.raises(ValueError, match="Hungry-Thirsty"):
        make_run_spec("RandomWalk-v0", "mrf_5", 0, "small", "out")


def test_evaluation_returns_are_on_r_o_under_the_summed_shaping():
    # The zoo's make_vec_env puts the Monitor, which EvalCallback reads, under the yml's env_wrapper
    env = make_vec_env("RandomWalk-v0", wrapper_class=lambda e: EmptyShapingWrapper(SummedShapingWrapper(e)))
    env.reset()
    shaped_return = 0.0
    for _ in range(3):  # right, right, right: the goal
        _, reward, done, infos = env.step(np.array([1]))
        shaped_return += float(reward[0])
    assert done[0]
    assert infos[0][SHAPING_INFO_KEY].shape == (0,)  # MRF sees n = 0
    assert infos[0]["episode"]["r"] == pytest.approx(99.8)  # r_o: 2 steps of -0.1, then +100
    assert shaped_return != pytest.approx(99.8)


TINY_RANDOM_WALK = ["--suite", "random_walk", "--seeds", "1", "--methods", "mrf_reg", "dqn", "--n-timesteps", "300"]


@pytest.fixture(scope="module")
def tiny_random_walk(tmp_path_factory) -> Path:
    """The ``--out`` of a tiny Random Walk benchmark on the local processes: an MRF run and a DQN run."""
    out = tmp_path_factory.mktemp("bench")
    assert main([*TINY_RANDOM_WALK, "--out", str(out)]) == 0
    return out


def test_tiny_random_walk_benchmark_writes_the_table_and_the_figures(tiny_random_walk):
    out = str(tiny_random_walk)
    table = Path(out, "summary.md").read_text()
    assert "| RandomWalk-v0 | mrf_reg | 1 |" in table and "| RandomWalk-v0 | dqn | 1 |" in table
    for name in ("curves", "lambda", "similarity", "components"):
        assert os.path.getsize(os.path.join(out, f"{name}_RandomWalk-v0.png")) > 0
    diagnostics = np.load(os.path.join(out, "runs", "RandomWalk-v0", "mrf_reg", "seed0", "diagnostics.npz"))
    assert diagnostics["lambda_"].shape[1] == 3  # approach, leave_left, away
    np.testing.assert_allclose(diagnostics["lambda_"].sum(axis=1), 1.0, atol=1e-5)
    assert list(diagnostics["component_names"]) == ["approach", "leave_left", "away", "target"]
    assert "away" in Path(out, "lambda.md").read_text()
    assert "command: python -m sb3_mrf.benchmark" in Path(out, "versions.txt").read_text()
    assert "RandomWalk-v0/mrf_reg/lambda" in np.load(os.path.join(out, "raw.npz")).files


def test_the_tiny_benchmark_tabulates_each_mrf_runs_shaping_report(tiny_random_walk):
    with open(os.path.join(tiny_random_walk, "report.csv")) as f:
        report = list(csv.DictReader(f))
    assert [row["term"] for row in report] == ["approach", "leave_left", "away"]  # DQN has no report
    diagnostics = np.load(
        os.path.join(tiny_random_walk, "runs", "RandomWalk-v0", "mrf_reg", "seed0", "diagnostics.npz")
    )
    assert [row["recorded_verdict"] for row in report] == list(diagnostics["report_verdict"])
    assert [row["verdict"] for row in report] == list(diagnostics["report_verdict"])  # judged by the same rule
    assert float(report[0]["target_return"]) == pytest.approx(float(diagnostics["report_target_return"]))
    counts = Path(tiny_random_walk, "verdicts.md").read_text().splitlines()
    assert counts[0] == "| env | method | term | seeds | helpful | absorbed | unused | adverse | not measured |"
    cells = [[int(cell) for cell in line.strip("| ").split(" | ")[3:]] for line in counts[2:]]
    assert len(cells) == 3 and all(seeds == 1 and sum(verdicts) == 1 for seeds, *verdicts in cells)


def test_ray_tasks_give_the_runs_of_the_local_processes(tiny_random_walk, tmp_path):
    """The tiny benchmark on a local Ray of 2 CPUs: the same files, curves and diagnostics as the local processes."""
    pytest.importorskip("ray")
    local, on_ray = tiny_random_walk, tmp_path / "ray"
    assert main([*TINY_RANDOM_WALK, "--out", str(on_ray), "--backend", "ray", "--jobs", "2"]) == 0

    def files(out: Path) -> list[str]:
        return sorted(str(path.relative_to(out)) for path in (out / "runs").rglob("*"))

    assert files(on_ray) == files(local)  # the run folders came back from the scratch folders they trained in
    expected, got = np.load(local / "raw.npz"), np.load(on_ray / "raw.npz")
    assert sorted(got.files) == sorted(expected.files) and "RandomWalk-v0/mrf_reg/lambda" in got.files
    for key in expected.files:
        np.testing.assert_array_equal(got[key], expected[key], err_msg=key)


def test_the_subpackage_runs_as_a_module_with_the_runners_command_line(tmp_path):
    """``python -m sb3_mrf.benchmark`` runs ``sb3_mrf.benchmark.runner.main`` (the package's ``__main__``)."""
    args = ["--suite", "random_walk", "--methods", "dqn", "--seeds", "1", "--aggregate-only", "--out", str(tmp_path)]
    result = subprocess.run(
        [sys.executable, "-m", "sb3_mrf.benchmark", *args], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert "no finished runs to aggregate" in result.stdout


def test_the_ray_backend_without_ray_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as where it is not installed
    with pytest.raises(ImportError, match=r'pip install "sb3-mrf\[ray\]"'):
        run_all([], backend="ray")


def test_a_relocated_run_writes_all_its_files_under_the_new_folder(tmp_path):
    spec = make_run_spec("RandomWalk-v0", "mrf_reg", 0, "small", str(tmp_path / "out"))
    moved = relocated(spec, str(tmp_path / "scratch"))
    assert moved.run_dir == os.path.join(tmp_path, "scratch", "mrf", "RandomWalk-v0_1")
    [diagnostics] = moved.hyperparams["callback"]
    assert diagnostics["sb3_mrf.callbacks.BenchmarkDiagnosticsCallback"]["log_path"] == str(
        tmp_path / "scratch" / "diagnostics.npz"
    )
    assert str(tmp_path / "out") not in " ".join(moved.command())
    assert spec.folder == str(tmp_path / "out" / "runs" / "RandomWalk-v0" / "mrf_reg" / "seed0")  # a copy


def _mrf_record(seed: int) -> RunRecord:
    rng = np.random.default_rng(seed)
    diagnostics = {
        "train_timesteps": np.array([50, 100, 150]),
        "lambda_": rng.dirichlet(np.ones(2), size=3),
        "similarity": rng.uniform(-1, 1, size=(3, 2)),
        "eval_timesteps": np.array([100, 200]),
        "eval_returns": rng.normal(size=(2, 3)),
        "auxiliary_names": np.array(["approach", "away"]),
        "component_names": np.array(["approach", "away", "target"]),
        **{f"report_{column}": rng.normal(size=2) for column in REPORT_COLUMNS if column != "verdict"},
        "report_verdict": np.array(["helpful", "adverse"]),
        "report_target_return": np.float64(rng.normal()),
    }
    return RunRecord(np.array([100, 200]), rng.normal(size=2), diagnostics, dense_final=float(seed))


def test_the_raw_archive_gives_back_every_run_it_was_written_from(tmp_path):
    runs = {("RandomWalk-v0", "mrf_reg", seed): _mrf_record(seed) for seed in (0, 3)}
    runs[("RandomWalk-v0", "dqn", 1)] = RunRecord(np.array([100, 200]), np.array([-1.0, 99.8]))
    write_raw(group_runs(runs), str(tmp_path))
    archive = read_archive(str(tmp_path))
    assert sorted(archive) == sorted(runs)
    for key, run in runs.items():
        np.testing.assert_array_equal(archive[key].curve, run.curve)
        np.testing.assert_array_equal(archive[key].timesteps, run.timesteps)
        assert archive[key].dense_final == run.dense_final
        assert (archive[key].diagnostics is None) == (run.diagnostics is None)
        for name, value in (run.diagnostics or {}).items():
            np.testing.assert_array_equal(archive[key].diagnostics[name], value)
    assert read_archive(str(tmp_path / "absent")) == {}


def test_verdicts_are_counted_per_term_over_the_seeds_reports():
    runs = {("RandomWalk-v0", "mrf_reg", seed): _mrf_record(seed) for seed in (0, 3)}
    for run in runs.values():
        run.diagnostics["report_target_return"] = np.float64(np.nan)  # recorded before pi_o's return was kept
    runs[("RandomWalk-v0", "mrf_reg", 3)].diagnostics["report_verdict"] = np.array(["unused", "adverse"])
    runs[("RandomWalk-v0", "dqn", 1)] = RunRecord(np.array([100, 200]), np.array([-1.0, 99.8]))
    report = report_rows(runs)
    assert [(row["seed"], row["term"], row["verdict"]) for row in report] == [
        (0, "approach", "helpful"),
        (0, "away", "adverse"),
        (3, "approach", "unused"),
        (3, "away", "adverse"),
    ]
    assert [
        (row["term"], row["seeds"], row["helpful"], row["unused"], row["adverse"]) for row in verdict_counts(report)
    ] == [
        ("approach", 2, 1, 1, 0),
        ("away", 2, 0, 0, 2),
    ]


def test_the_report_table_judges_recorded_columns_by_the_current_rule():
    record = _mrf_record(0)
    columns = {"preferred": 0.0, "guide_share": 0.0, "similarity": -0.12, "acting_lead_t": -3.4}
    record.diagnostics |= {f"report_{name}": np.array([value, value]) for name, value in columns.items()}
    record.diagnostics["report_return_on_r_o"] = np.array([93.3, -6.0])  # approach and away on Mountain Car
    record.diagnostics["report_goal_share"] = np.array([0.6, 0.0])  # away's policy never reached the goal
    record.diagnostics["report_own_term_lead_t"] = np.array([-1.0, 5.0])  # and earned more of its term than pi_o
    record.diagnostics["report_verdict"] = np.array(["unused", "unused"])  # the rule before the return clause
    record.diagnostics["report_target_return"] = np.float64(97.0)
    report = report_rows({("MountainCarContinuousShaped-v1", "mrf_default", 0): record})
    assert [(row["verdict"], row["recorded_verdict"]) for row in report] == [
        ("unused", "unused"),
        ("adverse", "unused"),
    ]
    assert [row["target_return"] for row in report] == [97.0, 97.0]


def test_grouped_runs_are_in_seed_order_and_cut_to_the_shortest():
    short = RunRecord(np.array([100]), np.array([5.0]), dense_final=1.0)
    runs = {("RandomWalk-v0", "dqn", 2): _mrf_record(2), ("RandomWalk-v0", "dqn", 0): short}
    result = group_runs(runs)[("RandomWalk-v0", "dqn")]
    assert result.seeds == [0, 2]
    np.testing.assert_array_equal(result.curves, [[5.0], [runs[("RandomWalk-v0", "dqn", 2)].curve[0]]])
    np.testing.assert_array_equal(result.dense_final, [1.0, 2.0])
    runs[("RandomWalk-v0", "dqn", 0)] = RunRecord(np.array([100]), np.array([5.0]))  # archived before dense_final
    np.testing.assert_array_equal(group_runs(runs)[("RandomWalk-v0", "dqn")].dense_final, [np.nan, 2.0])
    del runs[("RandomWalk-v0", "dqn", 2)]
    assert group_runs(runs)[("RandomWalk-v0", "dqn")].dense_final is None


def test_the_dense_return_is_tabulated_over_the_seeds_that_have_one(tmp_path):
    runs = {("LunarLanderContinuousSparse-v3", "sac", seed): _mrf_record(seed) for seed in (0, 1, 2)}
    runs[("LunarLanderContinuousSparse-v3", "sac", 3)] = RunRecord(np.array([100, 200]), np.array([0.0, 1.0]))
    [row] = summarise(group_runs(runs))
    assert (row["seeds"], row["dense_seeds"]) == (4, 3)
    assert row["dense_final_iqm"] == pytest.approx(1.0)  # the IQM of 0, 1, 2
    write_raw(group_runs(runs), str(tmp_path))
    assert read_archive(str(tmp_path))[("LunarLanderContinuousSparse-v3", "sac", 3)].dense_final is None


def test_a_clean_clone_adds_seeds_to_the_committed_archive_and_redoes_none(tmp_path, capsys):
    out = str(tmp_path / "bench")
    args = ["--suite", "random_walk", "--methods", "dqn", "--n-timesteps", "200", "--out", out]
    assert main([*args, "--seeds", "1"]) == 0
    first = np.load(os.path.join(out, "raw.npz"))["RandomWalk-v0/dqn/curves"]
    shutil.rmtree(os.path.join(out, "runs"))  # what a clone has: raw.npz, not the ignored run folders
    capsys.readouterr()
    assert main([*args, "--seeds", "2"]) == 0
    assert "2 runs, 1 already finished, 1 to train" in capsys.readouterr().out
    raw = np.load(os.path.join(out, "raw.npz"))
    np.testing.assert_array_equal(raw["RandomWalk-v0/dqn/seeds"], [0, 1])
    np.testing.assert_array_equal(raw["RandomWalk-v0/dqn/curves"][0], first[0])
    # aggregating one seed tabulates that seed and keeps the other in the archive
    assert main([*args, "--seeds", "1", "--first-seed", "1", "--aggregate-only"]) == 0
    assert "| RandomWalk-v0 | dqn | 1 |" in Path(out, "summary.md").read_text()
    np.testing.assert_array_equal(np.load(os.path.join(out, "raw.npz"))["RandomWalk-v0/dqn/seeds"], [0, 1])


def test_versions_keep_every_command_that_trained_into_the_folder(tmp_path):
    write_versions(str(tmp_path), ["--methods", "sac"], git_head())
    write_versions(str(tmp_path), ["--methods", "dqn"], git_head())
    text = Path(tmp_path, "versions.txt").read_text()
    commands = [line for line in text.splitlines() if line.startswith("command:")]
    assert commands == [
        "command: python -m sb3_mrf.benchmark --methods sac",
        "command: python -m sb3_mrf.benchmark --methods dqn",
    ]
    assert text.count("stable_baselines3: ") == 2
    assert "when they ended" not in text


def test_versions_name_both_commits_when_one_was_made_while_the_runs_went(tmp_path):
    write_versions(str(tmp_path), ["--methods", "sac"], "0" * 40)
    text = Path(tmp_path, "versions.txt").read_text()
    assert f"git HEAD when the runs started: {'0' * 40}\n" in text
    assert f"git HEAD when they ended (commits made while they ran): {git_head()}\n" in text


def test_final_lambda_is_the_mean_over_the_last_tenth_of_training():
    values = np.concatenate([np.zeros((90, 2)), np.ones((10, 2))])  # [T, n_aux]
    np.testing.assert_allclose(final_window(values), [1.0, 1.0])
    np.testing.assert_allclose(final_window(values[:3]), [0.0, 0.0])  # at least one record


@pytest.mark.parametrize(
    "make_callback, saved",
    [
        (lambda path: DenseReturnCallback(path, eval_freq=20, n_eval_episodes=3), "results"),
        (lambda path: BenchmarkDiagnosticsCallback(path, eval_freq=20, n_eval_episodes=3), "eval_returns"),
    ],
    ids=["dense", "components"],
)
def test_evaluations_are_the_same_when_the_same_seed_trains_again(tmp_path, make_callback, saved):
    # Lunar Lander starts every episode with a random push, so an unseeded eval env scores differently
    def evaluations(seed: int, name: str) -> np.ndarray:
        path = str(tmp_path / f"{name}.npz")
        model = MRF("MlpPolicy", "LunarLanderContinuousSparse-v3", learning_starts=100, seed=seed)
        model.learn(20, callback=make_callback(path))
        return np.load(path)[saved]

    first = evaluations(0, "first")
    np.testing.assert_array_equal(first, evaluations(0, "again"))
    assert not np.array_equal(first, evaluations(1, "other"))


def test_dense_return_callback_scores_r_o_plus_the_shaping(tmp_path):
    path = str(tmp_path / "dense.npz")
    model = DQN("MlpPolicy", "RandomWalk-v0", learning_starts=10, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(40, callback=DenseReturnCallback(path, eval_freq=20, n_eval_episodes=1))
    dense = np.load(path)
    np.testing.assert_array_equal(dense["timesteps"], [20, 40])
    # Random Walk and the greedy policy are deterministic: replay the episode. The three shaping terms sum to the
    # index of the state reached (-|S_G - s'| + |s' - S_L| + |S_G - s'|), so each step scores r_o + s'
    # (seed 0 walks right to the goal: -0.1 + 4, -0.1 + 5, 100 + 6)
    env = gym.make("RandomWalk-v0")
    obs, _ = env.reset(seed=0)
    expected, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, r_o, terminated, truncated, _ = env.step(action)
        expected += r_o + env.unwrapped.state
        done = terminated or truncated
    assert dense["results"][-1, 0] == pytest.approx(expected, abs=1e-4)


# The transfer methods: the paper's form, each mechanism added to it alone, and MRF's default
PAPER_TRANSFER = TransferConfig.paper()
EXPECTED_TRANSFERS = {
    "mrf_paper": PAPER_TRANSFER,
    "mrf_guided": replace(PAPER_TRANSFER, guide_coef=10.0),
    "mrf_scheduled": replace(PAPER_TRANSFER, behaviour="scheduled", auxiliary_segment_length=100),
    "mrf_default": TransferConfig(),
}


@pytest.mark.parametrize("method", TRANSFER_METHODS)
def test_each_transfer_method_is_the_papers_form_with_one_mechanism_or_mrfs_default(method):
    spec = make_run_spec("RandomWalk-v0", method, 0, "small", "out")
    options = {key: value for key, value in spec.hyperparams.items() if key != "callback"}
    model = MRF("MlpPolicy", "RandomWalk-v0", policy_kwargs=dict(net_arch=[8]), **options)
    assert model.transfer == EXPECTED_TRANSFERS[method]
    assert TransferConfig(**PAPERS_TRANSFER) == PAPER_TRANSFER  # the dicts name every field it changes


@pytest.mark.parametrize("env_id", ["MountainCarContinuousShaped-v1", "HungryThirsty-v0"])
def test_sac_novelty_learns_r_o_plus_the_entrys_novelty_alone(env_id):
    wrappers = novelty_bonus_wrappers(env_id)
    env = get_wrapper_class({"env_wrapper": wrappers})(gym.make(env_id))  # as the zoo builds it
    assert env.get_wrapper_attr("shaping_names") == ("novelty",)  # the env's own terms are dropped
    env.reset(seed=0)
    for _ in range(5):
        _, reward, _, _, info = env.step(env.action_space.sample())
        assert reward == pytest.approx(info["original_reward"] + info[SHAPING_INFO_KEY][0])
    spec = make_run_spec(env_id, "sac_novelty", 0, "small", "out")
    if spec.algo == "sac":  # SB3's SAC on Box actions, with sac's own config
        assert (os.path.basename(spec.conf), spec.hyperparams["env_wrapper"]) == ("sac_original.yml", wrappers)
    else:  # Discrete: MRF with n = 0, its shaping set emptied after the sum
        assert spec.hyperparams["env_wrapper"] == [*wrappers, "sb3_mrf.wrappers.EmptyShapingWrapper"]
    with pytest.raises(ValueError, match=r"sac_novelty adds the novelty term of mrf\.yml's entry, and Pendulum-v1"):
        novelty_bonus_wrappers("Pendulum-v1")


def test_hoppers_two_critic_ablation_is_the_default_with_the_entrys_net_and_two_critics():
    spec = make_run_spec("HopperShaped-v5", "mrf_default_2q", 0, "small", "out")
    options = {key: value for key, value in spec.hyperparams.items() if key != "callback"}
    entry = read_zoo_entry(spec.conf, "HopperShaped-v5")
    assert entry["policy_kwargs"] == "dict(net_arch=[256, 256], n_critics=5)"
    assert options["policy_kwargs"] == {"net_arch": [256, 256], "n_critics": 2}
    assert entry["critic_diversity_coef"] > 0.0 == options["critic_diversity_coef"]
    default = make_run_spec("HopperShaped-v5", "mrf_default", 0, "small", "out").hyperparams
    assert {key: options[key] for key in default if key != "callback"} == {
        key: value for key, value in default.items() if key != "callback"
    }
    model = MRF("MlpPolicy", "HopperShaped-v5", **options)
    assert model.critic.n_critics == 2 and model.critic_diversity_coef == 0.0
    with pytest.raises(ValueError, match="Hopper's ensemble ablation"):
        make_run_spec("LunarLanderContinuousSparse-v3", "mrf_default_2q", 0, "small", "out")


def test_lunar_landers_entry_is_the_sum_as_the_only_term_and_the_papers_methods_keep_the_four_terms():
    env_id = "LunarLanderContinuousSparse-v3"
    entry = read_zoo_entry(config_path("mrf.yml"), env_id)
    # MRF's default there: the ten-seed summed-only set at [64, 64] (5b462ae), in the yml
    assert entry["policy_kwargs"] == "dict(net_arch=[64, 64])"
    env = get_wrapper_class(entry)(gym.make(env_id))
    assert env.get_wrapper_attr("shaping_names") == ("summed",)
    # The sum of the env's four terms is gymnasium's shaping: r_o + summed is its dense reward
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(30):
        _, reward, *_, info = env.step(env.action_space.sample())
        assert reward + info[SHAPING_INFO_KEY][0] == pytest.approx(info["dense_reward"], abs=1e-4)
    for method in PAPER_METHODS:
        spec = make_run_spec(env_id, method, 0, "small", "out")
        assert spec.hyperparams["env_wrapper"] is None, method
    assert gym.make(env_id).get_wrapper_attr("shaping_names") == ("position", "velocity", "angle", "leg_contact")


@pytest.mark.parametrize(
    "env_id, paper_methods",
    [("HungryThirsty-v0", ("mrf", "mrf_reg_adv", "mrf_5")), ("MountainCarContinuousShaped-v1", PAPER_METHODS)],
)
def test_the_papers_methods_run_the_papers_list_and_transfer_methods_add_novelty(env_id, paper_methods):
    spec = make_run_spec(env_id, "mrf_default", 0, "small", "out")
    assert "CountNoveltyShaping" in str(read_zoo_entry(spec.conf, env_id)["env_wrapper"])  # the shipped entry explores
    assert "env_wrapper" not in spec.hyperparams
    for method in paper_methods:
        spec = make_run_spec(env_id, method, 0, "small", "out")
        assert spec.hyperparams["env_wrapper"] is None, method
        assert spec.hyperparams["transfer"] == "paper", method


# ---------------------------------------------------------------- the oracle single term and ORSO


def entry_env(env_id: str) -> gym.Env:
    """The env as mrf.yml's entry builds it in the zoo: the terms MRF gets."""
    wrapper_class = get_wrapper_class(read_zoo_entry(config_path("mrf.yml"), env_id))
    return wrapper_class(gym.make(env_id)) if wrapper_class else gym.make(env_id)


def test_each_envs_terms_are_its_entrys_and_give_it_one_single_term_run_each():
    for env_id, setup in ENVS.items():
        assert entry_env(env_id).get_wrapper_attr("shaping_names") == setup.shaping_terms, env_id
        assert reward_selection_methods(env_id) <= set(setup.methods), env_id
    most = max(len(setup.shaping_terms) for setup in ENVS.values())
    assert [name for name in METHODS if name.startswith("sac_term")] == [term_method(i) for i in range(most)]


@pytest.mark.parametrize("env_id", ["MountainCarContinuousShaped-v1", "RandomWalk-v0"])
def test_a_single_term_run_adds_exactly_its_term_and_empties_the_shaping(env_id):
    setup = ENVS[env_id]
    for term in range(len(setup.shaping_terms)):
        spec = make_run_spec(env_id, term_method(term), 0, "small", "out")
        single = {"sb3_mrf.wrappers.SingleShapingWrapper": {"term": term}}
        entry = read_zoo_entry(config_path("mrf.yml"), env_id).get("env_wrapper") or []
        if setup.discrete:  # MRF with n = 0 on r_o + f_i
            assert (spec.algo, os.path.basename(spec.conf)) == ("mrf", "mrf.yml")
            assert spec.hyperparams["env_wrapper"] == [*entry, single, EMPTY]
            assert spec.hyperparams["original_reward_auxiliary"] is False
        else:  # the SAC entry users would run, changed in its reward alone
            assert (spec.algo, os.path.basename(spec.conf)) == ("sac", "sac_original.yml")
            assert "env_wrapper" not in read_zoo_entry(spec.conf, env_id)
            assert spec.hyperparams == {"env_wrapper": [*entry, single]}
        env, reference = get_wrapper_class(spec.hyperparams)(gym.make(env_id)), entry_env(env_id)
        assert env.get_wrapper_attr("shaping_names") == ()
        env.reset(seed=0)
        reference.reset(seed=0)
        env.action_space.seed(0)
        for _ in range(20):
            action = env.action_space.sample()
            _, reward, terminated, truncated, info = env.step(action)
            _, r_o, *_, reference_info = reference.step(action)
            assert reward == pytest.approx(r_o + reference_info[SHAPING_INFO_KEY][term], abs=1e-6), term
            assert info[ORIGINAL_REWARD_INFO_KEY] == r_o and info[SHAPING_INFO_KEY].shape == (0,)
            if terminated or truncated:
                env.reset()
                reference.reset()


def test_a_term_the_env_lacks_is_refused_naming_its_terms_and_the_fix():
    problem = r"sac_term3 is not defined on MountainCarContinuousShaped-v1: its mrf\.yml entry has 3 shaping terms"
    fix = r" \(approach, away, novelty\), so run sac_term0, sac_term1, sac_term2"
    with pytest.raises(ValueError, match=problem + fix):
        make_run_spec("MountainCarContinuousShaped-v1", "sac_term3", 0, "small", "out")
    env = gym.make("MountainCarContinuousShaped-v1")  # without the entry's novelty term: 2
    for term in (2, -1, 1.0, True):
        with pytest.raises(
            ValueError, match=r"emits 2 shaping terms \('approach', 'away'\), give term an index from 0 to 1"
        ):
            SingleShapingWrapper(env, term)
    with pytest.raises(ValueError, match="emits no shaping rewards to add: wrap it in ShapingRewardWrapper"):
        SingleShapingWrapper(gym.make("Pendulum-v1"), 0)


def _curve(*returns: float) -> RunRecord:
    return RunRecord(np.array([100, 200]), np.array(returns))


def test_the_oracle_term_is_the_term_of_the_best_mean_final_return_on_the_seeds_every_term_has(tmp_path):
    runs = {
        # speed: the best single seed (90), a mean of 50 over seeds 0-2
        **{("MountainCarContinuous-v0", "sac_term0", seed): _curve(0.0, r) for seed, r in enumerate([90, 10, 50])},
        # approach: a mean of 60 over seeds 0-2; seed 3, which speed lacks, is not judged
        **{("MountainCarContinuous-v0", "sac_term1", seed): _curve(0.0, r) for seed, r in enumerate([60, 60, 60, -99])},
        # the same final return on every term: the higher AUC, then the lower index, wins
        ("RandomWalk-v0", "sac_term0", 0): _curve(0.0, 99.8),
        ("RandomWalk-v0", "sac_term1", 0): _curve(50.0, 99.8),
        ("RandomWalk-v0", "sac_term2", 0): _curve(50.0, 99.8),
        ("HopperShaped-v5", "sac_term0", 0): _curve(1.0, 2.0),  # forward alone: no oracle
        ("HopperShaped-v5", "sac", 0): _curve(1.0, 2.0),
    }
    results, notes = with_oracle_term(group_runs(runs))
    oracle = results[("MountainCarContinuous-v0", ORACLE_TERM)]
    assert oracle.seeds == [0, 1, 2]
    np.testing.assert_array_equal(oracle.curves, [[0.0, 60.0]] * 3)
    np.testing.assert_array_equal(results[("RandomWalk-v0", ORACLE_TERM)].curves, [[50.0, 99.8]])
    assert ("HopperShaped-v5", ORACLE_TERM) not in results
    assert notes == [
        "HopperShaped-v5: no oracle_term (no finished run of sac_term1, sac_term2)",
        "MountainCarContinuous-v0: oracle_term is sac_term1 (approach); mean final (AUC) over 3 seeds: speed 50.0 "
        "(25.0), approach 60.0 (30.0)",
        "RandomWalk-v0: oracle_term is sac_term1 (leave_left); mean final (AUC) over 1 seeds: approach 99.8 (49.9), "
        "leave_left 99.8 (74.9), away 99.8 (74.9)",
    ]
    rows = summarise(results)
    assert [row["method"] for row in rows if row["env"] == "MountainCarContinuous-v0"] == [
        "sac_term0",
        "sac_term1",
        ORACLE_TERM,
    ]
    write_tables(rows, [], str(tmp_path), oracle=notes)
    summary = Path(tmp_path, "summary.md").read_text()
    assert "| MountainCarContinuous-v0 | oracle_term | 3 | 200 | 60.0 [60.0, 60.0] |" in summary
    assert f"- {notes[1]}" in summary


def test_the_comparison_says_ahead_only_at_p_below_005_and_compares_equal_steps_only(tmp_path):
    ten_high = {("RandomWalk-v0", CONTENDER, seed): _curve(0.0, 90.0 + seed) for seed in range(10)}
    runs = {
        **ten_high,
        **{("RandomWalk-v0", "sac", seed): _curve(0.0, float(seed)) for seed in range(10)},
        # interleaved with the contender's finals: neither side is ahead
        **{("RandomWalk-v0", "sac_pbrs", seed): _curve(0.0, 90.5 + seed) for seed in range(10)},
        **{("RandomWalk-v0", "mrf_paper", seed): _curve(50.0, 99.0 + seed) for seed in range(10)},
        ("RandomWalk-v0", "dqn", 0): RunRecord(np.array([100, 300]), np.array([0.0, 0.0])),
        ("MountainCarContinuous-v0", "sac", 0): _curve(0.0, 1.0),  # no contender on this env: no row
    }
    rows = {row["method"]: row for row in comparison_rows(group_runs(runs))}
    assert set(rows) == {"sac", "sac_pbrs", "mrf_paper", "dqn"}
    assert rows["sac"]["final"] == "ahead" and rows["sac"]["final_p_ahead"] < 0.001
    assert rows["sac_pbrs"]["final"] == "level" and rows["sac_pbrs"]["final_p_ahead"] > 0.05
    assert rows["mrf_paper"]["final"] == "behind" and rows["mrf_paper"]["auc"] == "behind"
    assert rows["dqn"]["final"] == "not compared (unequal steps)"
    write_tables([], [], str(tmp_path), comparison=list(rows.values()))
    table = Path(tmp_path, "comparison.md").read_text()
    assert "| RandomWalk-v0 | sac | 10 | 200 | ahead | 0.00 | 1.00 | ahead |" in table


def test_orso_yml_is_each_box_envs_sac_entry_with_the_terms_mrf_gets():
    orso, sac = read_zoo_config(config_path("orso.yml")), read_zoo_config(config_path("sac_original.yml"))
    assert sorted(orso) == sorted(env_id for env_id, setup in ENVS.items() if not setup.discrete)
    for env_id, entry in orso.items():
        shaping = read_zoo_entry(config_path("mrf.yml"), env_id).get("env_wrapper")
        assert entry == {**sac[env_id], "round_steps": 1000, **({"env_wrapper": shaping} if shaping else {})}, env_id
    with pytest.raises(ValueError, match="orso needs Box actions, HungryThirsty-v0 has Discrete actions"):
        make_run_spec("HungryThirsty-v0", "orso", 0, "small", "out")


def test_a_tiny_orso_run_trains_through_the_zoo_and_saves_its_model(tmp_path):
    spec = make_run_spec("MountainCarContinuousShaped-v1", "orso", 0, "small", str(tmp_path))
    assert (spec.algo, os.path.basename(spec.conf)) == ("orso", "orso.yml")
    spec.n_timesteps, spec.eval_freq, spec.eval_episodes = 300, 150, 1
    spec.hyperparams |= {"learning_starts": 100, "batch_size": 64, "policy_kwargs": {"net_arch": [16]}}
    assert run_one(spec)[1] == "done"
    model = ORSO.load(os.path.join(spec.run_dir, f"{spec.env_id}.zip"), device="cpu")
    assert tuple(model.term_names) == ("approach", "away", "novelty")  # the entry's terms, one learner each
    assert model.num_timesteps == 300
    assert [list(r) for r in model.rounds] == [[0, 300]]  # no 999-step episode ended: one round, the first learner's
    np.testing.assert_array_equal(np.load(os.path.join(spec.run_dir, "evaluations.npz"))["timesteps"], [150, 300])
    [row] = summarise(group_runs(collect([spec])))
    assert (row["env"], row["method"], row["seeds"], row["steps"]) == ("MountainCarContinuousShaped-v1", "orso", 1, 300)


def test_sac_at_mrfs_nets_is_the_zoos_sac_with_the_mrf_entrys_policy_kwargs():
    spec = make_run_spec("LunarLanderContinuousSparse-v3", "sac_mrf_nets", 0, "full", "out")
    assert (spec.algo, os.path.basename(spec.conf)) == ("sac", "sac_original.yml")
    assert spec.hyperparams["policy_kwargs"] == "dict(net_arch=[64, 64])"
    zoo_sac = make_run_spec("LunarLanderContinuousSparse-v3", "sac", 0, "full", "out")
    assert "policy_kwargs" not in zoo_sac.hyperparams  # the zoo's [256, 256]
