"""The RL Zoo integration: the stock ``rl_zoo3`` runs ``--algo mrf`` (train, enjoy, -optimize, plots).

Most tests run the real ``rl_zoo3`` entry point in a subprocess, as a user would, in the interpreter
running pytest, where sb3-mrf must be installed (``pip install -e .``): that is what puts the start-up
hook in place. The install tests build regular, editable and sdist-built installs in throw-away
venvs and check the hook files land in site-packages, and that the benchmark runs from a wheel.
"""

import importlib.metadata
import importlib.util
import os
import pickle
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import yaml

import sb3_mrf
from sb3_mrf import MRF, zoo
from sb3_mrf.shaping_sets import PendulumShaping
from sb3_mrf.wrappers import ORIGINAL_REWARD_INFO_KEY, SHAPING_INFO_KEY

ROOT = Path(__file__).resolve().parent.parent
HYPERPARAMS = ROOT / "hyperparams"
HOOK_FILES = ("sb3_mrf_zoo_hook.py", "sb3_mrf_zoo_hook.pth", "sb3_mrf_zoo_hook.start")
# Torch's default threading turns a seconds-long trial into minutes on a two-core machine
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
# Small enough for seconds-long runs: learning starts after 100 steps, tiny nets
TINY = ["-params", "learning_starts:100", "policy_kwargs:dict(net_arch=[32])", "batch_size:32"]


def _hook_active() -> bool:
    """Whether this interpreter ran the start-up hook, i.e. sb3-mrf is installed where pytest runs."""
    return any(type(finder).__name__ == "ZooFinder" for finder in sys.meta_path)


needs_hook = pytest.mark.skipif(
    not _hook_active(), reason="sb3-mrf is not installed in this interpreter (pip install -e .): no start-up hook"
)


def zoo_cli(*args: str, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the stock ``rl_zoo3`` console script (the one next to this interpreter) with ``args``."""
    script = Path(sys.executable).parent / "rl_zoo3"
    command = [str(script)] if script.exists() else [sys.executable, "-m", "rl_zoo3.cli"]
    return run([*command, *args], env=env, timeout=timeout)


def run(command: list[str], env: dict | None = None, timeout: float = 600, cwd: Path | None = None):
    result = subprocess.run(
        command, env=env or ENV, capture_output=True, text=True, timeout=timeout, cwd=cwd, check=False
    )
    assert result.returncode == 0, f"{command} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result


@pytest.fixture(scope="module")
def registered_zoo():
    """The zoo modules with MRF registered (by the hook when it is active, else by hand)."""
    zoo.register()
    import rl_zoo3.enjoy
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    return rl_zoo3


# ---------------------------------------------------------------- the stock CLI accepts --algo mrf


@needs_hook
@pytest.mark.parametrize("script", ["train", "enjoy"])
def test_stock_rl_zoo3_parser_accepts_algo_mrf(script):
    result = zoo_cli(script, "--help")
    choices = result.stdout.split("--algo {", 1)[1].split("}", 1)[0].split(",")
    assert "mrf" in choices
    assert "RuntimeWarning" not in result.stderr, result.stderr


def test_python_m_sb3_mrf_zoo_registers_without_the_hook():
    env = {**ENV, "SB3_MRF_ZOO_HOOK": "0"}
    # With the hook switched off the stock zoo does not know mrf...
    stock = run([sys.executable, "-m", "rl_zoo3.cli", "train", "--help"], env=env)
    assert "mrf" not in stock.stdout.split("--algo {", 1)[1].split("}", 1)[0]
    # ...but our entry point registers it first
    ours = run([sys.executable, "-m", "sb3_mrf.zoo", "train", "--help"], env=env)
    assert "mrf" in ours.stdout.split("--algo {", 1)[1].split("}", 1)[0].split(",")


def test_hook_imports_nothing_until_rl_zoo3_is_imported():
    # -S: no site, so no installed hook; os is what site would have imported anyway
    code = textwrap.dedent(
        f"""
        import os, sys
        before = set(sys.modules)
        sys.path.insert(0, {str(ROOT)!r})
        import sb3_mrf_zoo_hook
        sb3_mrf_zoo_hook.install()
        sb3_mrf_zoo_hook.install()  # idempotent
        print(sorted(set(sys.modules) - before))
        print(sum(type(f).__name__ == "ZooFinder" for f in sys.meta_path))
        """
    )
    out = run([sys.executable, "-S", "-c", code]).stdout.splitlines()
    assert out == ["['sb3_mrf_zoo_hook']", "1"]


@needs_hook
def test_bare_interpreter_does_not_import_sb3_mrf_or_torch():
    code = "import sys; print('sb3_mrf' in sys.modules, 'torch' in sys.modules, 'rl_zoo3' in sys.modules)"
    assert run([sys.executable, "-c", code]).stdout.split() == ["False", "False", "False"]


def test_failing_callback_is_a_warning_not_a_broken_zoo():
    code = textwrap.dedent(
        f"""
        import os, sys, warnings
        sys.path.insert(0, {str(ROOT)!r})
        import sb3_mrf_zoo_hook
        sb3_mrf_zoo_hook._CALLBACKS["rl_zoo3.utils"] = "no_such_callback"
        os.environ["SB3_MRF_ZOO_HOOK"] = "1"
        sb3_mrf_zoo_hook.install()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import rl_zoo3
        print("mrf" in rl_zoo3.ALGOS, "sac" in rl_zoo3.ALGOS)
        print(any("could not register MRF" in str(w.message) for w in caught))
        """
    )
    # The installed hook is switched off at start-up; the one broken by hand is installed above
    out = run([sys.executable, "-c", code], env={**ENV, "SB3_MRF_ZOO_HOOK": "0"}).stdout.splitlines()
    assert out[-2:] == ["False True", "True"]


# ---------------------------------------------------------------- the callbacks


def test_registers_algo_sampler_converter_and_enjoy_loader(registered_zoo):
    assert registered_zoo.utils.ALGOS["mrf"] is MRF
    assert registered_zoo.ALGOS is registered_zoo.utils.ALGOS
    assert registered_zoo.hyperparams_opt.HYPERPARAMS_SAMPLER["mrf"] is zoo.sample_mrf_params
    assert registered_zoo.hyperparams_opt.HYPERPARAMS_CONVERTER["mrf"] is zoo.convert_mrf_params
    assert registered_zoo.enjoy.ALGOS["mrf"] is zoo.MRFEnjoyLoader
    # The zoo's own algos stay, and registering twice changes nothing
    assert registered_zoo.enjoy.ALGOS["sac"] is registered_zoo.utils.ALGOS["sac"]
    init = registered_zoo.exp_manager.ExperimentManager.__init__
    zoo.register()
    assert registered_zoo.exp_manager.ExperimentManager.__init__ is init


def test_default_config_is_the_project_mrf_yml_and_an_explicit_one_wins(registered_zoo, tmp_path):
    import argparse

    manager_cls = registered_zoo.exp_manager.ExperimentManager
    default = manager_cls(argparse.Namespace(), "mrf", "Pendulum-v1", str(tmp_path))
    assert Path(default.config) == HYPERPARAMS / "mrf.yml"
    explicit = manager_cls(argparse.Namespace(), "mrf", "Pendulum-v1", str(tmp_path), config="other.yml")
    assert explicit.config == "other.yml"
    # Other algos keep the zoo's own default
    sac = manager_cls(argparse.Namespace(), "sac", "Pendulum-v1", str(tmp_path))
    assert Path(sac.config).parent == Path(registered_zoo.__file__).parent / "hyperparams"


def test_sampler_searches_mrf_knobs_and_builds_an_mrf(registered_zoo):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(5):
        trial = study.ask()
        kwargs = zoo.sample_mrf_params(trial, n_actions=1, n_envs=1, additional_args={})
        study.tell(trial, 0.0)
        assert {"transfer", "original_reward_auxiliary", "learning_rate", "gamma"} <= set(kwargs)
        assert set(kwargs["transfer"]) == {"guide_coef"}
        assert kwargs["ent_coef"].startswith("auto_")
        assert kwargs["policy_kwargs"]["n_critics"] in (2, 3, 4)
        assert kwargs["gradient_steps"] == kwargs["train_freq"]
        # The converter maps a stored trial's params the same way (the zoo's --trial-id path)
        assert zoo.convert_mrf_params(trial.params) == kwargs
    env = PendulumShaping(gym.make("Pendulum-v1"))
    kwargs["policy_kwargs"]["net_arch"] = [16]
    model = MRF("MlpPolicy", env, buffer_size=1000, learning_starts=10, **{**kwargs, "batch_size": 8})
    model.learn(40)


@pytest.mark.parametrize(("n_actions", "box"), [(1, True), (0, False)])
def test_sampler_proposes_edac_only_for_box_actions_with_an_ensemble(registered_zoo, n_actions, box):
    # The zoo's n_actions is action_space.shape[0] for Box actions and 0 for Discrete ones
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    ensembles = 0
    for _ in range(20):
        trial = study.ask()
        kwargs = zoo.sample_mrf_params(trial, n_actions=n_actions, n_envs=1, additional_args={})
        study.tell(trial, 0.0)
        ensemble = kwargs["policy_kwargs"]["n_critics"] > 2
        ensembles += ensemble
        assert ("critic_diversity_coef" in kwargs) == (box and ensemble)
    assert ensembles > 0


def test_enjoy_loader_allocates_a_one_transition_buffer(registered_zoo, tmp_path):
    env = PendulumShaping(gym.make("Pendulum-v1"))
    MRF("MlpPolicy", env, buffer_size=5000, policy_kwargs=dict(net_arch=[16])).save(tmp_path / "model")
    model = registered_zoo.enjoy.ALGOS["mrf"].load(str(tmp_path / "model.zip"), device="cpu")
    assert isinstance(model, MRF)
    assert model.replay_buffer.buffer_size == 1


# ---------------------------------------------------------------- the yml files


def _yml_entries():
    for name in ("mrf", "sac_original", "sac_shaping", "sac_potential"):
        for env_id, hyperparams in yaml.safe_load((HYPERPARAMS / f"{name}.yml").read_text()).items():
            yield pytest.param(name, env_id, hyperparams, id=f"{name}-{env_id}")


@pytest.mark.parametrize(("config", "env_id", "hyperparams"), list(_yml_entries()))
def test_yml_entry_builds_its_env_with_the_rewards_its_method_needs(registered_zoo, config, env_id, hyperparams):
    assert {"n_timesteps", "policy"} <= set(hyperparams)
    wrapper_class = registered_zoo.utils.get_wrapper_class(hyperparams)
    env = gym.make(env_id)
    if wrapper_class is not None:
        env = wrapper_class(env)
    env.reset(seed=0)
    for _ in range(3):
        _, reward, _, _, info = env.step(env.action_space.sample())
    assert np.isfinite(reward)
    if config == "mrf":
        names = env.get_wrapper_attr("shaping_names")
        assert len(names) > 0 and info[SHAPING_INFO_KEY].shape == (len(names),)
    elif config in ("sac_shaping", "sac_potential"):
        assert ORIGINAL_REWARD_INFO_KEY in info
    env.close()


def test_mrf_yml_covers_every_shipped_env_and_the_zoo_standard_tasks():
    entries = yaml.safe_load((HYPERPARAMS / "mrf.yml").read_text())
    standard = {"Pendulum-v1", "MountainCarContinuous-v0", "LunarLanderContinuous-v3", "Hopper-v5"}
    assert set(sb3_mrf.envs.ENV_IDS) | standard <= set(entries)
    baselines = [yaml.safe_load((HYPERPARAMS / f"sac_{name}.yml").read_text()) for name in ("original", "shaping")]
    continuous = {env_id for env_id in entries if isinstance(gym.make(env_id).action_space, gym.spaces.Box)}
    for baseline in baselines:
        assert set(baseline) == continuous


# ---------------------------------------------------------------- end to end through the stock zoo


@pytest.fixture(scope="module")
def trained_box(tmp_path_factory):
    """``rl_zoo3 train --algo mrf`` on a Box env with a shaping env_wrapper; returns the log folder."""
    if not _hook_active():
        pytest.skip("sb3-mrf is not installed in this interpreter (pip install -e .): no start-up hook")
    logs = tmp_path_factory.mktemp("logs")
    result = zoo_cli(
        "train", "--algo", "mrf", "--env", "Pendulum-v1", "-n", "600", "--seed", "1", "-f", str(logs),
        # 2 eval episodes: all_plots squeezes a single run with a single episode down to a scalar
        "--eval-freq", "300", "--eval-episodes", "2", *TINY,
    )  # fmt: skip
    assert f"Loading hyperparameters from: {HYPERPARAMS / 'mrf.yml'}" in result.stdout
    return logs


def test_zoo_trained_model_loads_with_mrf_load(trained_box):
    model = MRF.load(trained_box / "mrf" / "Pendulum-v1_1" / "Pendulum-v1.zip", device="cpu")
    assert model.num_timesteps == 600
    assert tuple(model.shaping_names) == ("upright", "still", "effort")
    obs = PendulumShaping(gym.make("Pendulum-v1")).reset(seed=0)[0]
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1,)


def test_zoo_enjoy_runs_a_zoo_trained_model(trained_box):
    result = zoo_cli(
        "enjoy", "--algo", "mrf", "--env", "Pendulum-v1", "-f", str(trained_box), "--no-render", "-n", "400"
    )
    assert "Mean reward" in result.stdout


def test_zoo_plots_read_the_mrf_logs(trained_box, tmp_path):
    zoo_cli("plot_train", "-a", "mrf", "-e", "Pendulum-v1", "-f", str(trained_box))
    zoo_cli(
        "all_plots", "-a", "mrf", "-e", "Pendulum-v1", "-f", str(trained_box), "--no-display",
        "-o", str(tmp_path / "results"),
    )  # fmt: skip
    assert (tmp_path / "results.pkl").is_file()


def _optimize(env_id: str, log_folder: Path, *params: str) -> optuna.Study:
    """
    ``rl_zoo3 train -optimize``: two TPE trials of 150 steps, 50 of them learning; the study from the zoo's report.

    ``--seed 6`` fixes the sampled configs: the first has an ensemble of critics, and neither is slow (a
    [400, 300] net with 512-batches). ``-params`` cannot make the nets smaller: the sampled ``net_arch`` wins.
    """
    result = zoo_cli(
        "train", "--algo", "mrf", "--env", env_id, "-n", "150", "--seed", "6", "-f", str(log_folder), "-optimize",
        "--n-trials", "2", "--n-evaluations", "1", "--eval-episodes", "1", "--sampler", "tpe", "--pruner", "median",
        "--no-optim-plots", "-params", "learning_starts:100", *params,
    )  # fmt: skip
    (report,) = (log_folder / "mrf").glob(f"report_{env_id}_2-trials-150-tpe-median_*.pkl")
    with report.open("rb") as file:
        study = pickle.load(file)
    # The zoo prunes a trial whose learn() raises a ValueError or AssertionError, and counts it as finished
    states = [trial.state for trial in study.trials]
    assert states == [optuna.trial.TrialState.COMPLETE] * 2, result.stdout[-3000:]
    assert all(np.isfinite(trial.value) for trial in study.trials)
    assert study.trials[0].params["n_critics"] > 2, "--seed 6 no longer samples an ensemble first: pick another seed"
    return study


@needs_hook
def test_zoo_optimize_on_a_box_env_completes_its_trials_and_searches_edac(tmp_path):
    study = _optimize("Pendulum-v1", tmp_path)
    assert "critic_diversity_coef" in study.trials[0].params
    assert all("guide_coef" in trial.params for trial in study.trials)


@needs_hook
@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "HungryThirsty-v0"])
def test_zoo_optimize_on_a_discrete_env_completes_its_trials_without_edac(env_id, tmp_path):
    # A small buffer_size (not searched): HungryThirsty's mrf.yml entry has 200k
    study = _optimize(env_id, tmp_path, "buffer_size:1000")
    assert all("critic_diversity_coef" not in trial.params for trial in study.trials)
    assert all("guide_coef" in trial.params for trial in study.trials)


@needs_hook
def test_zoo_trains_discrete_random_walk(tmp_path):
    zoo_cli(
        "train", "--algo", "mrf", "--env", "RandomWalk-v0", "-n", "300", "--seed", "1", "-f", str(tmp_path),
        "--eval-freq", "-1", *TINY,
    )  # fmt: skip
    zoo_cli("enjoy", "--algo", "mrf", "--env", "RandomWalk-v0", "-f", str(tmp_path), "--no-render", "-n", "50")
    assert MRF.load(tmp_path / "mrf" / "RandomWalk-v0_1" / "RandomWalk-v0.zip", device="cpu").num_timesteps == 300


@needs_hook
def test_two_workers_share_one_journal_file_study(tmp_path):
    """Distributed search: two processes on one ``--storage`` journal file fill one study."""
    storage = tmp_path / "optuna" / "mrf.log"
    command = [str(Path(sys.executable).parent / "rl_zoo3"), "train", "--algo", "mrf", "--env", "Pendulum-v1"]
    command += ["-n", "150", "-f", str(tmp_path / "logs"), "-optimize", "--n-trials", "1", "--n-evaluations", "1"]
    command += ["--eval-episodes", "1", "--no-optim-plots", "--storage", str(storage), "--study-name", "shared"]
    command += ["--sampler", "random", "-params", "learning_starts:100"]
    # One seed per worker, else both would sample the same configs
    workers = [
        subprocess.Popen(
            [*command, "--seed", str(seed)], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for seed in (1, 2)
    ]
    for worker in workers:
        _, stderr = worker.communicate(timeout=600)
        assert worker.returncode == 0, stderr[-5000:]
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    study = optuna.load_study(study_name="shared", storage=journal)
    assert len(study.get_trials(states=[optuna.trial.TrialState.COMPLETE])) == 2
    assert all("guide_coef" in trial.params for trial in study.trials)


# ---------------------------------------------------------------- installs
# Each builds in a throw-away venv that borrows this interpreter's packages (pip, setuptools, torch, the zoo)
# through a path-only .pth, so no download is needed and it takes seconds. site runs no .pth file of a folder
# added that way, so this interpreter's own sb3_mrf (an editable install's finder) and hook stay out of it.

needs_build_tools = pytest.mark.skipif(
    importlib.util.find_spec("pip") is None or shutil.which("git") is None,
    reason="needs pip and git in the interpreter running the tests",
)


def _build_isolation_flags() -> list[str]:
    """Build with this interpreter's setuptools when it can (no download), else let pip fetch pyproject's."""
    try:
        setuptools_major = int(importlib.metadata.version("setuptools").split(".")[0])
    except importlib.metadata.PackageNotFoundError:
        return []
    # setuptools < 70.1 needs the wheel package to build wheels
    has_wheel = importlib.util.find_spec("wheel") is not None
    return ["--no-build-isolation"] if setuptools_major >= 69 and (setuptools_major >= 71 or has_wheel) else []


def _copy_project(dest: Path) -> Path:
    """Copy the checkout's files, less what git ignores (build/, egg-info), to ``dest``."""
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for name in files:
        if (ROOT / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, dest / name)
    return dest


def _venv_with_our_deps(path: Path) -> Path:
    """A fresh venv that sees this interpreter's packages (pip, setuptools, torch, rl_zoo3) but not its .pth files."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(path)], check=True)
    python = path / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    # Appended after the venv's own site-packages: what gets installed there wins
    (Path(site) / "_sb3_mrf_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python


def _installed_site_packages(python: Path) -> Path:
    out = subprocess.run([str(python), "-c", "import site; print(site.getsitepackages()[0])"], capture_output=True)
    return Path(out.stdout.decode().strip())


def _check_install(python: Path, expected_config: Path) -> None:
    site_packages = _installed_site_packages(python)
    for name in ("sb3_mrf_zoo_hook.pth", "sb3_mrf_zoo_hook.start"):
        assert (site_packages / name).is_file(), (
            f"{name} missing from {sorted(p.name for p in site_packages.iterdir())}"
        )
    # site runs .pth files in name order: ours must come after setuptools' __editable__ ones, which may be
    # what puts sb3_mrf_zoo_hook on sys.path
    pth_files = sorted(p.name for p in site_packages.glob("*.pth"))
    editable = [i for i, name in enumerate(pth_files) if name.startswith("__editable__")]
    assert all(i < pth_files.index("sb3_mrf_zoo_hook.pth") for i in editable)
    code = "import rl_zoo3, sb3_mrf.zoo; print('mrf' in rl_zoo3.ALGOS); print(sb3_mrf.zoo.default_config_path())"
    out = run([str(python), "-c", code], env={**ENV, "PYTHONPATH": ""}, cwd=Path("/")).stdout.splitlines()
    assert out[-2:] == ["True", str(expected_config)]
    result = run([str(python), "-m", "rl_zoo3.cli", "train", "--help"], cwd=Path("/"))
    assert "mrf" in result.stdout.split("--algo {", 1)[1].split("}", 1)[0].split(",")


@needs_build_tools
@pytest.mark.parametrize("source", ["directory", "sdist"])
def test_regular_install_ships_hook_and_hyperparams(tmp_path, source):
    project = _copy_project(tmp_path / "project")
    python = _venv_with_our_deps(tmp_path / "venv")
    target = str(project)
    if source == "sdist":
        if importlib.util.find_spec("setuptools") is None:
            pytest.skip("building the sdist needs setuptools in the interpreter running the tests")
        # A wheel built from the sdist: MANIFEST.in must carry the hook files and the yml
        run([sys.executable, "-c", "from setuptools import build_meta; build_meta.build_sdist('dist')"], cwd=project)
        (sdist,) = (project / "dist").glob("*.tar.gz")
        target = str(sdist)
    run([str(python), "-m", "pip", "install", "--no-deps", *_build_isolation_flags(), target], cwd=tmp_path)
    site_packages = _installed_site_packages(python)
    assert (site_packages / "sb3_mrf_zoo_hook.py").is_file()
    _check_install(python, site_packages / "sb3_mrf" / "hyperparams" / "mrf.yml")


@needs_build_tools
def test_editable_install_ships_hook_and_reads_the_checkout_hyperparams(tmp_path):
    project = _copy_project(tmp_path / "project")
    python = _venv_with_our_deps(tmp_path / "venv")
    run([str(python), "-m", "pip", "install", "--no-deps", *_build_isolation_flags(), "-e", str(project)], cwd=tmp_path)
    _check_install(python, project / "hyperparams" / "mrf.yml")


@needs_build_tools
def test_the_benchmark_runs_from_an_installed_wheel_with_every_config_it_names(tmp_path):
    """``pip install sb3-mrf``, then ``python -m sb3_mrf.benchmark`` outside any checkout."""
    project = _copy_project(tmp_path / "project")
    dist = tmp_path / "dist"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", *_build_isolation_flags(), "-w", str(dist), str(project)])
    (wheel,) = dist.glob("*.whl")
    with zipfile.ZipFile(wheel) as archive:
        packaged = {Path(name).name for name in archive.namelist() if name.startswith("sb3_mrf/hyperparams/")}
    assert packaged == {path.name for path in HYPERPARAMS.glob("*.yml")}
    python = _venv_with_our_deps(tmp_path / "venv")
    run([str(python), "-m", "pip", "install", "--no-deps", str(wheel)], cwd=tmp_path)
    configs = _installed_site_packages(python) / "sb3_mrf" / "hyperparams"
    # No PYTHONPATH and a folder outside the checkout: only the installed copy can be found
    elsewhere, env = tmp_path / "elsewhere", {**ENV, "PYTHONPATH": ""}
    elsewhere.mkdir()
    plan = "methods.plan('paper', None, None, [0], 'small', '.')[0]"
    code = f"from sb3_mrf.benchmark import methods; print(*{{s.conf for s in {plan}}})"
    confs = run([str(python), "-c", code], env=env, cwd=elsewhere).stdout.split()
    assert {Path(conf).parent for conf in confs} == {configs}
    assert {Path(conf).name for conf in confs} == packaged  # every method of every env, every shipped yml
    args = ["--suite", "random_walk", "--methods", "dqn", "--seeds", "1", "--n-timesteps", "200", "--out", "bench"]
    run([str(python), "-m", "sb3_mrf.benchmark", *args], env=env, cwd=elsewhere)
    assert "| RandomWalk-v0 | dqn | 1 |" in (elsewhere / "bench" / "summary.md").read_text()
    log = (elsewhere / "bench" / "runs" / "RandomWalk-v0" / "dqn" / "seed0" / "train.log").read_text()
    assert f"-conf {configs / 'dqn_original.yml'} " in log.splitlines()[0]
