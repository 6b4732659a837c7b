"""Multi-seed benchmark of MRF against its baselines, every run through the RL Zoo.

    python -m sb3_mrf.benchmark --suite paper --seeds 5 --budget small [--envs ...] [--methods ...]
        [--jobs 2] [--backend ray [--address HOST:PORT]] [--out results/paper_small]

Each (env, method, seed) is one ``rl_zoo3 train`` subprocess with the shipped configs of ``hyperparams/``
(MRF knobs changed through the zoo's ``--hyperparams key:value``), its own log folder
``<out>/runs/<env>/<method>/seed<k>/`` and ``--eval-freq``/``--eval-episodes``, so that the zoo writes its
``evaluations.npz``. A run whose final model and ``evaluations.npz`` exist is not redone, so an interrupted
benchmark resumes and disjoint shards (``--envs``/``--seeds``/``--first-seed``) may share one ``--out``. Nor is
a run archived in ``<out>/raw.npz``, the small file that is committed where git ignores the run folders: on a
clean clone, a benchmark adds seeds and methods to the committed results and redoes none of them.

The runs go to ``--jobs`` local processes or, with ``--backend ray``, each to one Ray task on a local Ray or
on the cluster at ``--address``. A task trains in a scratch folder of its node and sends the run folder back
to ``<out>``, so the nodes need sb3-mrf installed but no shared file system.

Evaluation is on ``r_o``: the zoo's ``EvalCallback`` reads returns off the ``Monitor`` that
``make_vec_env`` puts *under* the yml's ``env_wrapper``, so the summed and potential shaping wrappers of
the ``sac_rs``/``sac_pbrs`` baselines change what the agent learns from, never what is scored
(``tests/test_benchmark.py`` checks it). MRF runs also use ``BenchmarkDiagnosticsCallback``, which writes
lambda, similarity and every component's own evaluation on ``r_o`` to ``diagnostics.npz``.

Then ``aggregate`` writes ``summary.md``/``summary.csv`` (final and area-under-curve IQM with 95%
stratified-bootstrap CIs from ``rliable``, and the fraction of solved seeds) and ``lambda.md``, and
``sb3_mrf.benchmark_plots`` draws the PNG figures. See ``docs/results.md``.
"""

import argparse
import csv
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_mrf.callbacks import LambdaLoggerCallback, registered_eval_env
from sb3_mrf.mrf.report import ShapingTermReport
from sb3_mrf.wrappers import SHAPING_INFO_KEY, SHAPING_NAMES_ATTR, SummedShapingWrapper
from sb3_mrf.zoo import config_path

# ---------------------------------------------------------------- what is run


@dataclass(frozen=True)
class EnvSetup:
    """
    How one env is benchmarked.

    :param budgets: ``n_timesteps`` per budget name
    :param eval_freq: steps between evaluations, per budget name
    :param eval_episodes: episodes per evaluation (all policies are deterministic)
    :param solve_threshold: a seed solves the task when its final evaluation return is at least this
    :param discrete: Discrete actions: SAC-based baselines run as MRF with n = 0
    :param potential: dotted path of a state potential for ``sac_pbrs`` on a discrete env (None: absent)
    :param methods: the methods of the ``paper`` suite on this env
    :param dense_return: also evaluate pi_o on ``r_o + sum_i f_i`` (Lunar Lander: gymnasium's own return)
    :param small_hyperparams: zoo overrides of the ``small`` budget for every method (e.g. an earlier
        ``learning_starts`` where the yml's would take most of the small budget)
    :param paper_list_hyperparams: zoo overrides that give the paper's methods (``MRF_METHODS``,
        ``PAPER_BOUND_METHOD``, ``component_lists``) the paper's own shaping list, where ``mrf.yml``'s entry adds a
        term beyond it (Hungry-Thirsty's novelty term); the transfer methods keep the entry's list
    :param component_lists: methods that run ``mrf.yml``'s own entry with another shaping list, each
        with the ``env_kwargs`` that select it (Hungry-Thirsty: the paper's MRF_5)
    """

    budgets: dict[str, int]
    eval_freq: dict[str, int]
    eval_episodes: int
    solve_threshold: float | None
    discrete: bool
    potential: str | None = None
    methods: tuple[str, ...] = ()
    dense_return: bool = False
    small_hyperparams: dict[str, Any] = field(default_factory=dict)
    paper_list_hyperparams: dict[str, Any] = field(default_factory=dict)
    component_lists: dict[str, dict[str, Any]] = field(default_factory=dict)


MRF_METHODS = ("mrf", "mrf_reg", "mrf_reg_adv")
# mrf_reg under the paper's own Eq. 8 (kl_coef 1), on the envs whose mrf.yml entry sets another kl_coef
PAPER_BOUND_METHOD = "mrf_reg_kl1"
# Sec. 4.2's shorter list on Hungry-Thirsty: MRF_5 is r1..r3 and the f = 0 auxiliary. Its MRF_7 (r1..r5 and
# the f = 0 auxiliary) is the yml's entry as it is, which mrf_reg_adv runs.
HUNGRY_THIRSTY_LISTS = {"mrf_5": {"distance_shaping": False}}
# Transfer beyond Eq. 8 (docs/mrf.md, "Transfer"): mrf.yml's entry under the paper's bound (kl_coef 1), with
# critic-guided distillation and scheduled behaviour each on or off. mrf_paper is the paper's method as it is;
# mrf_transfer has both; mrf_transfer_best adds the target critic's best-policy bootstrap.
TRANSFER_METHODS: dict[str, dict[str, str]] = {
    "mrf_paper": {"transfer": "paper", "behaviour": "target", "target_bootstrap": "own"},
    "mrf_guided": {"transfer": "guided", "behaviour": "target", "target_bootstrap": "own"},
    "mrf_scheduled": {"transfer": "paper", "behaviour": "scheduled", "target_bootstrap": "own"},
    "mrf_transfer": {"transfer": "guided", "behaviour": "scheduled", "target_bootstrap": "own"},
    "mrf_transfer_best": {"transfer": "guided", "behaviour": "scheduled", "target_bootstrap": "best"},
}
# What answers "does transfer beat the baselines": the three SAC baselines, the paper, and both mechanisms.
TRANSFER_SUITE_METHODS = ("sac", "sac_rs", "sac_pbrs", "mrf_paper", "mrf_transfer")
ENVS: dict[str, EnvSetup] = {
    # Goal: +100 at S_G, -0.1 per step, so any return above 90 reached the goal (the best is 99.8).
    "RandomWalk-v0": EnvSetup(
        budgets={"small": 5_000, "full": 10_000},
        eval_freq={"small": 250, "full": 500},
        eval_episodes=2,
        solve_threshold=90.0,
        discrete=True,
        potential="sb3_mrf.shaping_sets.random_walk_potential",
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, *TRANSFER_METHODS, "dqn"),
    ),
    # r_o: 1 per step when not hungry, 200 steps. No accepted "solved" level: none is claimed.
    # Sec. 4.2 compares MRF_0 (sac: discrete SAC, no shaping), MRF_5 (mrf_5) and MRF_7 (mrf_reg_adv).
    "HungryThirsty-v0": EnvSetup(
        budgets={"small": 20_000, "full": 200_000},
        eval_freq={"small": 2_000, "full": 10_000},
        eval_episodes=5,
        solve_threshold=None,
        discrete=True,
        methods=("sac", "sac_rs", *MRF_METHODS, *HUNGRY_THIRSTY_LISTS, *TRANSFER_METHODS, "dqn"),
        component_lists=HUNGRY_THIRSTY_LISTS,
        paper_list_hyperparams={"env_wrapper": None},
    ),
    # +100 at the goal minus 0.1 a^2: 90 or more is a goal reached at a small energy cost (MRF's target in 20k steps).
    "MountainCarContinuousShaped-v0": EnvSetup(
        budgets={"small": 20_000, "full": 50_000},
        eval_freq={"small": 2_000, "full": 5_000},
        eval_episodes=5,
        solve_threshold=90.0,
        discrete=False,
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, PAPER_BOUND_METHOD, *TRANSFER_METHODS, "sac_gsde"),
    ),
    # The same task with the zoo's standard id and the speed and approach shaping of sb3_mrf.shaping_sets:
    # the speed term's own policy reaches the goal without exploration noise; the paper's approach and away do not.
    "MountainCarContinuous-v0": EnvSetup(
        budgets={"small": 20_000, "full": 50_000},
        eval_freq={"small": 2_000, "full": 5_000},
        eval_episodes=5,
        solve_threshold=90.0,
        discrete=False,
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, PAPER_BOUND_METHOD, *TRANSFER_METHODS, "sac_gsde"),
    ),
    # Sparse r_o: the terminal +-100 and the fuel costs. 50 or more: landed (provisional threshold).
    "LunarLanderContinuousSparse-v3": EnvSetup(
        budgets={"small": 20_000, "full": 500_000},
        eval_freq={"small": 5_000, "full": 10_000},
        eval_episodes=5,
        solve_threshold=50.0,
        discrete=False,
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, *TRANSFER_METHODS),
        dense_return=True,
        small_hyperparams={"learning_starts": 2_000},
    ),
    # gymnasium's Hopper reward; 2500 as the usual "hops well" level (provisional threshold).
    "HopperShaped-v5": EnvSetup(
        budgets={"small": 10_000, "full": 1_000_000},
        eval_freq={"small": 2_500, "full": 10_000},
        eval_episodes=5,
        solve_threshold=2500.0,
        discrete=False,
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, *TRANSFER_METHODS),
        small_hyperparams={"learning_starts": 2_000},
    ),
}
SUITES: dict[str, dict[str, tuple[str, ...]]] = {
    "paper": {env_id: setup.methods for env_id, setup in ENVS.items()},
    # Sec. 4.1 alone
    "random_walk": {"RandomWalk-v0": ENVS["RandomWalk-v0"].methods},
    # Sec. 4.2 alone: MRF_0, MRF_5, MRF_7
    "hungry_thirsty": {"HungryThirsty-v0": ("sac", "mrf_5", "mrf_reg_adv")},
    # Transfer against the baselines, on every env that has them (Hungry-Thirsty has no potential: no sac_pbrs)
    "transfer": {
        env_id: tuple(method for method in (*TRANSFER_SUITE_METHODS, "dqn") if method in setup.methods)
        for env_id, setup in ENVS.items()
    },
}
ALL_METHODS = (
    "sac",
    "sac_rs",
    "sac_pbrs",
    *MRF_METHODS,
    PAPER_BOUND_METHOD,
    *TRANSFER_METHODS,
    *HUNGRY_THIRSTY_LISTS,
    "dqn",
    "sac_gsde",
)


RunKey = tuple[str, str, int]  # (env, method, seed)


@dataclass
class RunSpec:
    """One zoo run: ``rl_zoo3 train --algo <algo> -conf <conf> --env <env_id> ... --hyperparams <...>``."""

    env_id: str
    method: str
    seed: int
    algo: str
    conf: str
    n_timesteps: int
    eval_freq: int
    eval_episodes: int
    folder: str
    hyperparams: dict[str, Any] = field(default_factory=dict)

    def command(self) -> list[str]:
        """The zoo command line; ``--hyperparams`` values are Python literals, which the zoo ``eval``s."""
        cmd = [sys.executable, "-m", "sb3_mrf.zoo", "train", "--algo", self.algo, "--env", self.env_id]
        cmd += ["-conf", self.conf, "-f", self.folder, "--seed", str(self.seed), "-n", str(self.n_timesteps)]
        cmd += ["--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes)]
        cmd += ["--n-eval-envs", "1", "--num-threads", "1", "--device", "cpu", "--verbose", "0"]
        if self.hyperparams:
            cmd += ["--hyperparams", *(f"{key}:{value!r}" for key, value in self.hyperparams.items())]
        return cmd

    @property
    def key(self) -> RunKey:
        """(env, method, seed): what identifies the run in a folder and in its ``raw.npz`` archive."""
        return self.env_id, self.method, self.seed

    @property
    def run_dir(self) -> str:
        """The zoo's own run folder inside ``folder`` (``-f``): ``<algo>/<env>_1``."""
        return os.path.join(self.folder, self.algo, f"{self.env_id}_1")


def is_finished(spec: RunSpec) -> bool:
    """A run is finished when the zoo saved its final model and its evaluations (the resume rule)."""
    return os.path.isfile(os.path.join(spec.run_dir, f"{spec.env_id}.zip")) and os.path.isfile(
        os.path.join(spec.run_dir, "evaluations.npz")
    )


def make_run_spec(env_id: str, method: str, seed: int, budget: str, out: str) -> RunSpec:
    """
    The zoo invocation of one method on one env.

    - ``sac``, ``sac_rs``, ``sac_pbrs``: SB3's SAC with ``hyperparams/sac_{original,shaping,potential}.yml``
      on Box actions. On Discrete actions (no SB3 SAC), MRF with n = 0 (discrete SAC, the paper's MRF_0)
      from ``mrf.yml``'s entry, its shaping set emptied by ``EmptyShapingWrapper`` after, for ``sac_rs``,
      summing it into the reward, or, for ``sac_pbrs``, adding the env's potential-based term.
    - ``mrf``: ``mrf.yml`` with ``reg_coef 0`` (the paper's basic MRF), raw-Q fusion.
    - ``mrf_reg``: ``mrf.yml``'s ``reg_coef`` (MRF's default 1.0 where the entry sets none), raw-Q fusion.
    - ``mrf_reg_adv``: as ``mrf_reg`` with ``fusion: advantage`` (docs/mrf.md, "A known weakness").
    - ``mrf_reg_kl1``: as ``mrf_reg`` with ``kl_coef: 1``, the paper's Eq. 8, where the entry sets another.
      These four keep ``transfer: paper`` and ``behaviour: target``, whatever MRF's defaults are.
    - ``mrf_paper``, ``mrf_guided``, ``mrf_scheduled``, ``mrf_transfer``: ``mrf.yml``'s entry with ``kl_coef: 1``
      and the ``transfer`` and ``behaviour`` of ``TRANSFER_METHODS``.
    - ``mrf_5`` (Hungry-Thirsty, Sec. 4.2): ``mrf.yml``'s entry unchanged but for the paper's MRF_5
      shaping list (``EnvSetup.component_lists``). The entry as it is, MRF_7, is ``mrf_reg_adv``.
    - ``dqn``: SB3's DQN, ``hyperparams/dqn_original.yml`` (discrete envs).
    - ``sac_gsde``: the zoo's tuned SAC with gSDE, ``hyperparams/sac_gsde.yml`` (Mountain Car).
    """
    setup = ENVS[env_id]
    folder = os.path.join(out, "runs", env_id, method, f"seed{seed}")
    spec = RunSpec(
        env_id=env_id,
        method=method,
        seed=seed,
        algo="mrf",
        conf=config_path("mrf.yml"),
        n_timesteps=setup.budgets[budget],
        eval_freq=setup.eval_freq[budget],
        eval_episodes=setup.eval_episodes,
        folder=folder,
    )
    diagnostics = {
        "sb3_mrf.benchmark.BenchmarkDiagnosticsCallback": {
            "log_path": os.path.join(folder, "diagnostics.npz"),
            "eval_freq": setup.eval_freq[budget],
            "n_eval_episodes": setup.eval_episodes,
        }
    }
    sac_confs = {"sac": "sac_original.yml", "sac_rs": "sac_shaping.yml", "sac_pbrs": "sac_potential.yml"}
    if method in sac_confs and not setup.discrete:
        spec.algo, spec.conf = "sac", config_path(sac_confs[method])
    elif method in sac_confs:
        wrappers: list[Any] = []
        if method == "sac_rs":
            wrappers.append("sb3_mrf.wrappers.SummedShapingWrapper")
        elif method == "sac_pbrs":
            if setup.potential is None:
                raise ValueError(f"sac_pbrs is not defined on {env_id}: it has no state potential")
            gamma = read_zoo_entry(spec.conf, env_id).get("gamma", 0.99)
            wrappers.append({"sb3_mrf.shaping_sets.PotentialShaping": {"potential": setup.potential, "gamma": gamma}})
        wrappers.append("sb3_mrf.benchmark.EmptyShapingWrapper")
        # n = 0 with nothing added: the yml's f = 0 auxiliary would make it MRF with m = 1, not SAC
        spec.hyperparams = {"env_wrapper": wrappers, "callback": [diagnostics], "original_reward_auxiliary": False}
    elif method in (*MRF_METHODS, PAPER_BOUND_METHOD):
        entry = read_zoo_entry(spec.conf, env_id)
        reg_coef = 0.0 if method == "mrf" else float(entry.get("reg_coef", 1.0))
        fusion = "advantage" if method == "mrf_reg_adv" else "q"
        spec.hyperparams = {"reg_coef": reg_coef, "fusion": fusion, "callback": [diagnostics]}
        spec.hyperparams.update({**TRANSFER_METHODS["mrf_paper"], **setup.paper_list_hyperparams})
        if method == PAPER_BOUND_METHOD:
            spec.hyperparams["kl_coef"] = 1.0
    elif method in TRANSFER_METHODS:
        spec.hyperparams = {**TRANSFER_METHODS[method], "kl_coef": 1.0, "callback": [diagnostics]}
    elif method in setup.component_lists:
        spec.hyperparams = {"env_kwargs": setup.component_lists[method], "callback": [diagnostics]}
        spec.hyperparams.update({**TRANSFER_METHODS["mrf_paper"], **setup.paper_list_hyperparams})
    elif method in HUNGRY_THIRSTY_LISTS:
        raise ValueError(f"{method} is one of Hungry-Thirsty's shaping lists (Sec. 4.2), not defined on {env_id}")
    elif method == "dqn":
        if not setup.discrete:
            raise ValueError(f"dqn needs Discrete actions, {env_id} has Box actions")
        spec.algo, spec.conf = "dqn", config_path("dqn_original.yml")
    elif method == "sac_gsde":
        spec.algo, spec.conf = "sac", config_path("sac_gsde.yml")
    else:
        raise ValueError(f"unknown method {method!r}, expected one of {ALL_METHODS}")
    if setup.dense_return:
        dense = {
            "sb3_mrf.benchmark.DenseReturnCallback": {
                "log_path": os.path.join(folder, "dense.npz"),
                "eval_freq": setup.eval_freq[budget],
                "n_eval_episodes": setup.eval_episodes,
            }
        }
        spec.hyperparams["callback"] = [*spec.hyperparams.get("callback", []), dense]
    if budget == "small":
        spec.hyperparams.update(setup.small_hyperparams)
    if env_id not in read_zoo_config(spec.conf):
        raise ValueError(f"{os.path.basename(spec.conf)} has no entry for {env_id}: {method} is absent there")
    return spec


def read_zoo_config(path: str) -> dict[str, Any]:
    """A zoo yml file, with its ``!!float`` tags."""
    import yaml

    with open(path) as f:
        return yaml.load(f, Loader=yaml.UnsafeLoader) or {}


def read_zoo_entry(path: str, env_id: str) -> dict[str, Any]:
    """One env's entry of a zoo yml file (empty if absent)."""
    return read_zoo_config(path).get(env_id, {})


def plan(
    suite: str, envs: Sequence[str] | None, methods: Sequence[str] | None, seeds: Sequence[int], budget: str, out: str
) -> tuple[list[RunSpec], list[str]]:
    """Every run of a suite (filtered by ``envs``/``methods``), and a note for each method absent on an env."""
    specs, absent = [], []
    for env_id, env_methods in SUITES[suite].items():
        if envs and env_id not in envs:
            continue
        for method in env_methods:
            if methods and method not in methods:
                continue
            for seed in seeds:
                try:
                    specs.append(make_run_spec(env_id, method, seed, budget, out))
                except ValueError as e:
                    absent.append(f"{env_id} {method}: {e}")
                    break
    return specs, absent


RunResult = tuple[RunSpec, str, float]  # (spec, status: "done", "skipped" or "failed (rc N)", seconds)


def run_one(spec: RunSpec, force: bool = False) -> RunResult:
    """Train one run in a subprocess unless finished; its stdout/stderr go to ``<folder>/train.log``."""
    if is_finished(spec) and not force:
        return spec, "skipped", 0.0
    # An unfinished folder is a crashed or interrupted run: start it again from scratch
    shutil.rmtree(spec.folder, ignore_errors=True)
    os.makedirs(spec.folder)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    start = time.perf_counter()
    with open(os.path.join(spec.folder, "train.log"), "w") as log:
        log.write(" ".join(spec.command()) + "\n")
        log.flush()
        result = subprocess.run(spec.command(), stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    status = "done" if result.returncode == 0 and is_finished(spec) else f"failed (rc {result.returncode})"
    return spec, status, time.perf_counter() - start


def relocated(spec: RunSpec, folder: str) -> RunSpec:
    """``spec`` writing into ``folder`` instead: its zoo folder and every path under it in ``--hyperparams``."""

    def move(value: Any) -> Any:
        if isinstance(value, str) and (value == spec.folder or value.startswith(spec.folder + os.sep)):
            return folder + value[len(spec.folder) :]
        if isinstance(value, dict):
            return {key: move(item) for key, item in value.items()}
        if isinstance(value, list):
            return [move(item) for item in value]
        return value

    return replace(spec, folder=folder, hyperparams=move(spec.hyperparams))


def run_in_scratch(spec: RunSpec, conf: str) -> tuple[str, float, dict[str, bytes]]:
    """
    ``run_one`` in a scratch folder of the machine it runs on, which need not see ``spec.folder`` nor ``spec.conf``.

    What one Ray task runs: the driver sends the yml it planned from and writes the files returned into
    ``spec.folder``.

    :param spec: The run
    :param conf: The text of ``spec.conf``
    :return: The status, the seconds, and the run folder's files by their path inside it
    """
    with tempfile.TemporaryDirectory(prefix="sb3_mrf_run_") as scratch:
        conf_path = os.path.join(scratch, os.path.basename(spec.conf))
        Path(conf_path).write_text(conf)
        moved = replace(relocated(spec, os.path.join(scratch, "run")), conf=conf_path)
        _, status, seconds = run_one(moved)
        files = Path(moved.folder).rglob("*")
        return status, seconds, {str(f.relative_to(moved.folder)): f.read_bytes() for f in files if f.is_file()}


def _on_local_processes(specs: Sequence[RunSpec], jobs: int, force: bool) -> Iterator[RunResult]:
    """Every run through ``run_one``, ``jobs`` at a time on this machine, as they end."""
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for future in as_completed([pool.submit(run_one, spec, force) for spec in specs]):
            yield future.result()


def import_ray() -> ModuleType:
    """Ray, an optional dependency, or an ImportError that says how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ImportError('--backend ray needs Ray, an optional dependency: pip install "sb3-mrf[ray]"') from e
    return ray


def _on_ray(
    ray: ModuleType, specs: Sequence[RunSpec], jobs: int, force: bool, address: str | None
) -> Iterator[RunResult]:
    """
    Every run as one Ray task of one CPU (``run_in_scratch``), as they end; finished runs are skipped unless
    ``force``, as ``run_one`` does.

    :param ray: The ``ray`` module
    :param address: The cluster's address (``ray start``'s, or ``auto``); None: a new local Ray of ``jobs`` CPUs
    """
    if address:
        ray.init(address=address)
    else:
        ray.init(address="local", num_cpus=jobs)
    try:
        task = ray.remote(num_cpus=1)(run_in_scratch)
        pending = {}
        for spec in specs:
            if is_finished(spec) and not force:
                yield spec, "skipped", 0.0
            else:
                pending[task.remote(spec, Path(spec.conf).read_text())] = spec
        while pending:
            [ref], _ = ray.wait(list(pending))
            spec = pending.pop(ref)
            status, seconds, files = ray.get(ref)
            # As run_one does: the new run replaces whatever the folder held
            shutil.rmtree(spec.folder, ignore_errors=True)
            for name, data in files.items():
                path = Path(spec.folder, name)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            yield spec, status, seconds
    finally:
        ray.shutdown()


def run_all(
    specs: Sequence[RunSpec], jobs: int = 2, force: bool = False, backend: str = "local", address: str | None = None
) -> list[RunResult]:
    """
    Run every spec, with a progress bar.

    :param specs: The runs
    :param jobs: Runs at once on this machine: local processes, or the CPUs of the local Ray that ``ray`` starts
    :param force: Redo finished runs
    :param backend: ``local``: ``run_one`` in local processes; ``ray``: one Ray task per run (``run_in_scratch``)
    :param address: With ``ray``, the cluster's address (``ray start``'s, or ``auto``); None: a new local Ray
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    if backend == "local":
        runs = _on_local_processes(specs, jobs, force)
    elif backend == "ray":
        runs = _on_ray(import_ray(), specs, jobs, force, address)
    else:
        raise ValueError(f"unknown backend {backend!r}, expected 'local' or 'ray'")
    results = []
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()) as bar:
        task = bar.add_task("runs", total=len(specs))
        for spec, status, seconds in runs:
            results.append((spec, status, seconds))
            bar.console.print(f"{spec.env_id} {spec.method} seed {spec.seed}: {status} ({seconds:.0f} s)")
            bar.advance(task)
    return results


# ---------------------------------------------------------------- zoo-side helpers (named in --hyperparams)


class EmptyShapingWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Hide the env's shaping rewards from MRF, so that MRF trains with n = 0: discrete SAC on the reward.

    Put it last: a ``SummedShapingWrapper`` or ``PotentialShaping`` before it has already used the terms.
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        setattr(self, SHAPING_NAMES_ATTR, ())

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[SHAPING_INFO_KEY] = np.zeros(0, dtype=np.float32)
        return obs, reward, terminated, truncated, info


class BenchmarkDiagnosticsCallback(LambdaLoggerCallback):
    """
    ``LambdaLoggerCallback`` with its own ``r_o`` eval env, writing what it logs to ``log_path`` (npz).

    The zoo builds callbacks from yml kwargs, which cannot hold an env: this callback makes its eval env
    from the training env's spec, without the yml's wrappers, so its reward is the registered env's,
    ``r_o``, and seeds it with the model's seed, as the zoo seeds its own eval env. Saved arrays:
    ``train_timesteps``, ``lambda`` ``[T, n_aux]``, ``similarity`` ``[T, n_aux]``, ``eval_timesteps``,
    ``eval_returns`` ``[E, n_components]``, the names, and the final shaping report's columns as
    ``report_<column>`` ``[n_aux]`` (``MRF.shaping_report``).

    :param log_path: the npz file to write at the end of training
    :param record_freq: record lambda and similarity every ``record_freq`` steps
    :param eval_freq: evaluate every component every ``eval_freq`` steps
    :param n_eval_episodes: episodes per component and evaluation
    """

    def __init__(
        self, log_path: str, record_freq: int = 50, eval_freq: int = 1000, n_eval_episodes: int = 2, verbose: int = 0
    ):
        super().__init__(eval_env=None, eval_freq=eval_freq, n_eval_episodes=n_eval_episodes, verbose=verbose)
        self.log_path = log_path
        self.record_freq = record_freq
        self._train_rows: list[tuple[int, list[float], list[float]]] = []
        self._eval_rows: list[tuple[int, list[float]]] = []
        self._last_record = -record_freq
        self._saved = False

    def _init_callback(self) -> None:
        self.eval_env = registered_eval_env(self.training_env, self.model.seed)
        super()._init_callback()

    def _on_rollout_start(self) -> None:
        super()._on_rollout_start()
        stats = self.model.fusion_stats
        if "lambda" in stats and self.num_timesteps - self._last_record >= self.record_freq:
            self._last_record = self.num_timesteps
            similarity = stats.get("similarity", np.full(len(stats["lambda"]), np.nan))
            self._train_rows.append(
                (self.num_timesteps, [float(v) for v in stats["lambda"]], [float(v) for v in similarity])
            )

    def evaluate_components(self) -> dict[str, float]:
        result = super().evaluate_components()
        self._eval_rows.append((self.num_timesteps, [result[name] for name in self.model.component_names]))
        return result

    def _on_training_end(self) -> None:
        # The zoo calls on_training_end once more after learn() (to close its progress bar)
        if self._saved:
            return
        self._saved = True
        self.evaluate_components()
        n_aux, n_rows = len(self.model.auxiliary_names), len(self._train_rows)
        report_rows = self.model.shaping_report().rows
        report = {
            f"report_{name}": np.array([getattr(row, name) for row in report_rows])
            for name in (report_field.name for report_field in fields(ShapingTermReport))
            if name != "name"
        }
        os.makedirs(os.path.dirname(self.log_path) or ".", exist_ok=True)
        np.savez(
            self.log_path,
            train_timesteps=np.array([row[0] for row in self._train_rows], dtype=np.int64),
            lambda_=np.array([row[1] for row in self._train_rows], dtype=np.float64).reshape(n_rows, n_aux),
            similarity=np.array([row[2] for row in self._train_rows], dtype=np.float64).reshape(n_rows, n_aux),
            auxiliary_names=np.array(self.model.auxiliary_names, dtype=str),
            eval_timesteps=np.array([row[0] for row in self._eval_rows], dtype=np.int64),
            eval_returns=np.array([row[1] for row in self._eval_rows], dtype=np.float64),
            component_names=np.array(self.model.component_names, dtype=str),
            **report,
        )
        super()._on_training_end()


class DenseReturnCallback(BaseCallback):
    """
    Evaluate the acting policy on ``r_o + sum_i f_i`` as well, into ``log_path`` (npz).

    For Lunar Lander (sparse), whose four shaping terms sum with ``r_o`` to gymnasium's own reward, this is
    the return that published LunarLanderContinuous numbers use. The eval env is the registered env (by the
    training env's id and kwargs) under ``SummedShapingWrapper``, with the ``Monitor`` on top, so that it
    records the summed reward, seeded with the model's seed. Saved arrays: ``timesteps`` ``[E]``, ``results``
    ``[E, episodes]``.

    :param log_path: the npz file, rewritten after every evaluation
    :param eval_freq: evaluate every ``eval_freq`` calls of ``env.step``
    :param n_eval_episodes: episodes per evaluation (deterministic)
    """

    def __init__(self, log_path: str, eval_freq: int = 10_000, n_eval_episodes: int = 5, verbose: int = 0):
        super().__init__(verbose)
        self.log_path = log_path
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self._timesteps: list[int] = []
        self._results: list[list[float]] = []

    def _init_callback(self) -> None:
        self.eval_env = registered_eval_env(self.training_env, self.model.seed, SummedShapingWrapper)

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self.evaluate()
        return True

    def evaluate(self) -> None:
        """One evaluation, appended to ``log_path``."""
        returns, _ = evaluate_policy(
            self.model, self.eval_env, n_eval_episodes=self.n_eval_episodes, return_episode_rewards=True
        )
        self._timesteps.append(self.num_timesteps)
        self._results.append([float(r) for r in returns])
        self.logger.record("eval/dense_mean_reward", float(np.mean(returns)))
        os.makedirs(os.path.dirname(self.log_path) or ".", exist_ok=True)
        np.savez(self.log_path, timesteps=np.array(self._timesteps), results=np.array(self._results))


# ---------------------------------------------------------------- aggregation


def load_curve(spec: RunSpec) -> tuple[np.ndarray, np.ndarray]:
    """The zoo's ``evaluations.npz`` of a run: timesteps ``[T]`` and mean return per evaluation ``[T]``."""
    data = np.load(os.path.join(spec.run_dir, "evaluations.npz"))
    return data["timesteps"], data["results"].mean(axis=1)


def load_diagnostics(spec: RunSpec) -> dict[str, np.ndarray] | None:
    """A run's ``diagnostics.npz`` (MRF runs), or None."""
    path = os.path.join(spec.folder, "diagnostics.npz")
    if not os.path.isfile(path):
        return None
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def area_under_curve(curves: np.ndarray) -> np.ndarray:
    """Normalised area under each learning curve ``[seeds, T]``: the mean return over the evaluations."""
    return curves.mean(axis=-1)


def solve_fraction(final_scores: np.ndarray, threshold: float | None) -> float:
    """Fraction of seeds whose final return is at least ``threshold`` (NaN when the env has none)."""
    if threshold is None or len(final_scores) == 0:
        return float("nan")
    return float(np.mean(final_scores >= threshold))


def iqm_with_ci(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """
    IQM of ``scores`` ``[seeds]`` and its 95% stratified-bootstrap CI (rliable; one task, one stratum).

    :return: (iqm, low, high)
    """
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(seed)  # rliable draws from numpy's global generator
    point, interval = rly.get_interval_estimates(
        {"m": np.asarray(scores, dtype=np.float64).reshape(-1, 1)},
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=reps,
    )
    return float(point["m"][0]), float(interval["m"][0, 0]), float(interval["m"][1, 0])


def iqm_curve_with_ci(curves: np.ndarray, reps: int = 500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """IQM over seeds at each evaluation of ``curves`` ``[seeds, T]``: ``[T]`` and its CI ``[2, T]``."""
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(seed)
    curves = np.asarray(curves, dtype=np.float64)
    point, interval = rly.get_interval_estimates(
        {"m": curves[:, None, :]},  # [seeds, tasks=1, T]
        lambda s: np.array([metrics.aggregate_iqm(s[..., t]) for t in range(s.shape[-1])]),
        reps=reps,
    )
    return point["m"], interval["m"]


@dataclass
class RunRecord:
    """One finished run, loaded from its zoo folder or from the ``raw.npz`` archive of ``--out``."""

    timesteps: np.ndarray  # [T]
    curve: np.ndarray  # [T], mean return per evaluation
    diagnostics: dict[str, np.ndarray] | None = None  # MRF runs: ``diagnostics.npz``'s arrays
    dense_final: float | None = None  # the final return on r_o + sum_i f_i (DenseReturnCallback)


@dataclass
class MethodResult:
    """The runs of one method on one env, loaded."""

    env_id: str
    method: str
    seeds: list[int]
    timesteps: np.ndarray  # [T]
    curves: np.ndarray  # [seeds, T]
    diagnostics: list[dict[str, np.ndarray]]
    # [seeds], the final return on r_o + sum_i f_i (DenseReturnCallback), NaN for a seed without one;
    # None when no seed has one
    dense_final: np.ndarray | None = None


def load_run(spec: RunSpec) -> RunRecord:
    """A finished run's evaluations, diagnostics and dense final return, from its zoo folder."""
    timesteps, curve = load_curve(spec)
    dense_path = os.path.join(spec.folder, "dense.npz")
    dense_final = float(np.load(dense_path)["results"][-1].mean()) if os.path.isfile(dense_path) else None
    return RunRecord(timesteps, curve, load_diagnostics(spec), dense_final)


def collect(specs: Sequence[RunSpec], archive: dict[RunKey, RunRecord] | None = None) -> dict[RunKey, RunRecord]:
    """
    Every finished run of ``specs``: from its zoo folder, or else from ``archive`` (``read_archive``).

    The folder wins, so a run redone with ``--force`` replaces its archived copy.
    """
    runs = {}
    for spec in specs:
        if is_finished(spec):
            runs[spec.key] = load_run(spec)
        elif archive and spec.key in archive:
            runs[spec.key] = archive[spec.key]
    return runs


def group_runs(runs: dict[RunKey, RunRecord]) -> dict[tuple[str, str], MethodResult]:
    """Runs grouped by (env, method), in seed order; curves are cut to the shortest run."""
    grouped: dict[tuple[str, str], list[tuple[int, RunRecord]]] = {}
    for (env_id, method, seed), run in sorted(runs.items()):
        grouped.setdefault((env_id, method), []).append((seed, run))
    results = {}
    for (env_id, method), group in grouped.items():
        length = min(len(run.timesteps) for _, run in group)
        dense = [run.dense_final for _, run in group]
        results[(env_id, method)] = MethodResult(
            env_id=env_id,
            method=method,
            seeds=[seed for seed, _ in group],
            timesteps=group[0][1].timesteps[:length],
            curves=np.stack([run.curve[:length] for _, run in group]),
            diagnostics=[run.diagnostics for _, run in group if run.diagnostics is not None],
            dense_final=None if all(d is None for d in dense) else np.array(dense, dtype=np.float64),
        )
    return results


def summarise(results: dict[tuple[str, str], MethodResult]) -> list[dict[str, Any]]:
    """One row per (env, method): final and AUC IQM with CIs, and the solve fraction."""
    rows = []
    for (env_id, method), result in results.items():
        final = result.curves[:, -1]
        final_iqm = iqm_with_ci(final)
        auc_iqm = iqm_with_ci(area_under_curve(result.curves))
        threshold = ENVS[env_id].solve_threshold
        # A seed archived before dense_final was kept has none: the dense IQM is over the seeds that do
        dense_final = np.array([]) if result.dense_final is None else result.dense_final
        dense_final = dense_final[~np.isnan(dense_final)]
        dense = iqm_with_ci(dense_final) if len(dense_final) else (float("nan"),) * 3
        rows.append(
            {
                "env": env_id,
                "method": method,
                "seeds": len(result.seeds),
                "steps": int(result.timesteps[-1]),
                "final_iqm": final_iqm[0],
                "final_ci_low": final_iqm[1],
                "final_ci_high": final_iqm[2],
                "auc_iqm": auc_iqm[0],
                "auc_ci_low": auc_iqm[1],
                "auc_ci_high": auc_iqm[2],
                "solved": solve_fraction(final, threshold),
                "solve_threshold": threshold,
                "dense_seeds": len(dense_final),
                "dense_final_iqm": dense[0],
                "dense_final_ci_low": dense[1],
                "dense_final_ci_high": dense[2],
            }
        )
    order = {m: i for i, m in enumerate(ALL_METHODS)}
    return sorted(rows, key=lambda row: (row["env"], order.get(row["method"], 99)))


def final_window(values: np.ndarray, fraction: float = 0.1) -> np.ndarray:
    """Mean over the last ``fraction`` of the records ``[T, n]`` (at least one): a final value less noisy than
    the last record, which is one batch's mean."""
    tail = max(1, round(len(values) * fraction))
    return values[-tail:].mean(axis=0)


def lambda_rows(results: dict[tuple[str, str], MethodResult], small: float = 0.1) -> list[dict[str, Any]]:
    """
    Per MRF method and auxiliary component: final lambda and similarity over seeds, and seeds below ``small``.

    "Final" is the mean over the last 10% of training's records (``final_window``).
    """
    rows = []
    for (env_id, method), result in results.items():
        runs = [d for d in result.diagnostics if len(d["train_timesteps"]) > 0 and d["lambda_"].shape[1] > 0]
        if not runs:
            continue
        final_lambda = np.stack([final_window(d["lambda_"]) for d in runs])  # [seeds, n_aux]
        final_similarity = np.stack([final_window(d["similarity"]) for d in runs])  # [seeds, n_aux]
        for i, name in enumerate(runs[0]["auxiliary_names"]):
            rows.append(
                {
                    "env": env_id,
                    "method": method,
                    "component": str(name),
                    "seeds": len(runs),
                    "final_lambda_mean": float(final_lambda[:, i].mean()),
                    "final_lambda_min": float(final_lambda[:, i].min()),
                    "final_lambda_max": float(final_lambda[:, i].max()),
                    f"seeds_lambda_below_{small}": int((final_lambda[:, i] < small).sum()),
                    "final_similarity_mean": float(np.nanmean(final_similarity[:, i])),
                }
            )
    return rows


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "n/a" if np.isnan(value) else f"{value:.2f}"
    return "n/a" if value is None else str(value)


def write_tables(rows: list[dict[str, Any]], lambdas: list[dict[str, Any]], out: str) -> None:
    """``summary.csv``/``summary.md`` and ``lambda.csv``/``lambda.md`` in ``out``."""
    os.makedirs(out, exist_ok=True)
    for name, table in (("summary", rows), ("lambda", lambdas)):
        if not table:
            continue
        columns = list(table[0])
        with open(os.path.join(out, f"{name}.csv"), "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(table)
    lines = [
        "| env | method | seeds | steps | final IQM [95% CI] | AUC IQM [95% CI] | solved |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        solved = "n/a" if np.isnan(row["solved"]) else f"{round(row['solved'] * row['seeds'])}/{row['seeds']}"
        lines.append(
            f"| {row['env']} | {row['method']} | {row['seeds']} | {row['steps']} | {row['final_iqm']:.1f} "
            f"[{row['final_ci_low']:.1f}, {row['final_ci_high']:.1f}] | {row['auc_iqm']:.1f} "
            f"[{row['auc_ci_low']:.1f}, {row['auc_ci_high']:.1f}] | {solved} |"
        )
    if any(not np.isnan(row["dense_final_iqm"]) for row in rows):
        lines.append("")
        lines.append("Final IQM of the return on r_o + sum_i f_i (Lunar Lander: gymnasium's dense return):")
        lines.append("")
        lines += ["| env | method | seeds | dense final IQM [95% CI] |", "| --- | --- | --- | --- |"]
        lines += [
            f"| {row['env']} | {row['method']} | {row['dense_seeds']} | {row['dense_final_iqm']:.1f} "
            f"[{row['dense_final_ci_low']:.1f}, {row['dense_final_ci_high']:.1f}] |"
            for row in rows
            if not np.isnan(row["dense_final_iqm"])
        ]
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    if lambdas:
        columns = list(lambdas[0])
        lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
        lines += ["| " + " | ".join(_fmt(row[c]) for c in columns) + " |" for row in lambdas]
        with open(os.path.join(out, "lambda.md"), "w") as f:
            f.write("\n".join(lines) + "\n")


def git_head() -> str:
    """The commit checked out in the tree this package runs from ("unknown" outside a git checkout)."""
    package_dir = os.path.dirname(os.path.abspath(__file__))
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False, cwd=package_dir
    ).stdout.strip()
    return commit or "unknown"


def write_versions(out: str, argv: Sequence[str], started_at: str) -> None:
    """
    Append the exact command and the versions of this training invocation to ``out/versions.txt``.

    Appended, not overwritten: a folder filled by several commands (``--methods`` added later) keeps the
    provenance of every run in it. Written once the runs end, so the commit they started from is passed in;
    the commit at the end is added where it differs (an editable install: each run used the tree as it started).

    :param started_at: ``git_head()`` before the first run
    """
    from importlib.metadata import version

    import rl_zoo3
    import rliable  # noqa: F401
    import stable_baselines3
    import torch

    ended_at = git_head()
    lines = [
        "command: " + " ".join(["python -m sb3_mrf.benchmark", *argv]),
        f"git HEAD when the runs started: {started_at}",
        *([f"git HEAD when they ended (commits made while they ran): {ended_at}"] if ended_at != started_at else []),
        f"python: {platform.python_version()}",
        f"platform: {platform.platform()}",
        f"cpu count: {os.cpu_count()}",
        f"stable_baselines3: {stable_baselines3.__version__}",
        f"rl_zoo3: {rl_zoo3.__version__}",
        f"torch: {torch.__version__}",
        f"gymnasium: {gym.__version__}",
        f"numpy: {np.__version__}",
        f"rliable: {version('rliable')}",
        f"sb3_mrf: {version('sb3_mrf')}",
    ]
    path = os.path.join(out, "versions.txt")
    separator = "\n" if os.path.exists(path) else ""
    with open(path, "a") as f:
        f.write(separator + "\n".join(lines) + "\n")


# diagnostics.npz's per-seed series and the x axis each is recorded on; the names are the same for every seed
DIAGNOSTIC_SERIES = (
    ("lambda_", "train_timesteps"),
    ("similarity", "train_timesteps"),
    ("eval_returns", "eval_timesteps"),
)
DIAGNOSTIC_NAMES = ("auxiliary_names", "component_names")


def write_raw(results: dict[tuple[str, str], MethodResult], out: str) -> None:
    """
    Every run's curve and diagnostics in one ``raw.npz`` (small, unlike the zoo's run folders, which git
    ignores): the archive that ``read_archive`` resumes from.

    Keys ``<env>/<method>/<field>``: ``seeds``, ``timesteps``, ``curves`` ``[seeds, T]`` (the zoo's
    evaluations, mean over episodes), ``dense_final`` ``[seeds]`` where a seed has one (NaN for the others)
    and, where every seed has diagnostics (MRF), ``lambda``/``similarity`` ``[seeds, T', n_aux]``,
    ``train_timesteps``, ``eval_returns`` ``[seeds, E, n_components]``, ``eval_timesteps`` and the names.
    """
    arrays: dict[str, np.ndarray] = {}
    for (env_id, method), result in results.items():
        prefix = f"{env_id}/{method}/"
        arrays[prefix + "seeds"] = np.array(result.seeds)
        arrays[prefix + "timesteps"] = result.timesteps
        arrays[prefix + "curves"] = result.curves
        if result.dense_final is not None:
            arrays[prefix + "dense_final"] = result.dense_final
        runs = result.diagnostics
        if runs and len(runs) == len(result.seeds):
            for key, x_key in DIAGNOSTIC_SERIES:
                length = min(len(d[x_key]) for d in runs)
                arrays[prefix + key.rstrip("_")] = np.stack([d[key][:length] for d in runs])
                arrays[prefix + x_key] = runs[0][x_key][:length]
            for key in DIAGNOSTIC_NAMES:
                arrays[prefix + key] = runs[0][key]
    np.savez_compressed(os.path.join(out, "raw.npz"), **arrays)


def read_archive(out: str) -> dict[RunKey, RunRecord]:
    """
    The runs archived in ``out/raw.npz`` (``write_raw``), one record per seed; empty without the file.

    A clone of the repository has the committed ``raw.npz`` but not the run folders, so these count as
    finished: a benchmark resumed on a clean clone adds seeds and methods to the committed ones, and
    redoes none. Archives written before ``dense_final`` was kept have no dense return (``summarise``).
    """
    path = os.path.join(out, "raw.npz")
    if not os.path.isfile(path):
        return {}
    runs = {}
    with np.load(path) as data:
        for seeds_key in (key for key in data.files if key.endswith("/seeds")):
            prefix = seeds_key[: -len("seeds")]
            env_id, method = prefix.strip("/").split("/")
            # Each access of an npz key decompresses it: read every array of the method once
            fields = {key[len(prefix) :]: data[key] for key in data.files if key.startswith(prefix)}
            dense = fields.get("dense_final")
            for i, seed in enumerate(fields["seeds"]):
                diagnostics = None
                if "lambda" in fields:
                    diagnostics = {key: fields[key.rstrip("_")][i] for key, _ in DIAGNOSTIC_SERIES}
                    diagnostics |= {key: fields[key] for _, key in DIAGNOSTIC_SERIES}
                    diagnostics |= {key: fields[key] for key in DIAGNOSTIC_NAMES}
                dense_final = None if dense is None or np.isnan(dense[i]) else float(dense[i])
                runs[(env_id, method, int(seed))] = RunRecord(
                    fields["timesteps"], fields["curves"][i], diagnostics, dense_final
                )
    return runs


def aggregate(specs: Sequence[RunSpec], out: str) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """
    Tables and figures of every finished run of ``specs``, into ``out``.

    ``raw.npz`` is rewritten with these runs and every other run it archived (other seeds, methods or envs),
    so that aggregating a subset never drops what the folder holds.
    """
    from sb3_mrf.benchmark_plots import plot_all

    archive = read_archive(out)
    runs = collect(specs, archive)
    results = group_runs(runs)
    rows, lambdas = summarise(results), lambda_rows(results)
    write_tables(rows, lambdas, out)
    write_raw(group_runs(archive | runs), out)
    plot_all(results, out)
    return rows, lambdas


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m sb3_mrf.benchmark", description=__doc__.split("\n")[0])
    parser.add_argument("--suite", choices=sorted(SUITES), default="paper")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are first-seed .. first-seed + seeds - 1")
    parser.add_argument("--budget", choices=("small", "full"), default="small")
    parser.add_argument("--envs", nargs="+", choices=sorted(ENVS), help="only these envs")
    parser.add_argument("--methods", nargs="+", choices=ALL_METHODS, help="only these methods")
    parser.add_argument("--n-timesteps", type=int, help="override the budget's steps (and eval every 1/10 of it)")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel on this machine (or in a local Ray)")
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help='local: processes on this machine; ray: one Ray task per run (pip install "sb3-mrf[ray]")',
    )
    parser.add_argument(
        "--address", help="--backend ray: the cluster's address (ray start's, or auto); default: a new local Ray"
    )
    parser.add_argument("--out", default=None, help="output folder (default: results/<suite>_<budget>)")
    parser.add_argument("--force", action="store_true", help="redo finished runs")
    parser.add_argument("--aggregate-only", action="store_true", help="train nothing, aggregate what exists")
    args = parser.parse_args(argv)
    if args.address and args.backend != "ray":
        parser.error("--address is the Ray cluster's: it needs --backend ray")
    out = args.out or os.path.join("results", f"{args.suite}_{args.budget}")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    specs, absent = plan(args.suite, args.envs, args.methods, seeds, args.budget, out)
    if args.n_timesteps:
        for spec in specs:
            spec.n_timesteps = args.n_timesteps
            spec.eval_freq = max(args.n_timesteps // 10, 1)
            for callback in spec.hyperparams.get("callback", []):
                next(iter(callback.values()))["eval_freq"] = spec.eval_freq
    for note in absent:
        print(f"absent: {note}")
    os.makedirs(out, exist_ok=True)
    if not args.aggregate_only:
        archived = read_archive(out)
        todo = [spec for spec in specs if args.force or not (is_finished(spec) or spec.key in archived)]
        todo.sort(key=lambda spec: spec.seed)  # seed-major: an interrupted benchmark has every method's first seeds
        where = f"the Ray cluster at {args.address}" if args.address else f"{args.jobs} jobs"
        print(f"{len(specs)} runs, {len(specs) - len(todo)} already finished, {len(todo)} to train, {where}")
        started_at = git_head()
        failed = [r for r in run_all(todo, args.jobs, args.force, args.backend, args.address) if r[1] != "done"]
        for spec, status, _ in failed:
            print(f"FAILED {spec.env_id} {spec.method} seed {spec.seed}: {status}, see {spec.folder}/train.log")
        write_versions(out, argv, started_at)
    rows, _ = aggregate(specs, out)
    if rows:
        with open(os.path.join(out, "summary.md")) as f:
            print(f.read())
    else:
        print("no finished runs to aggregate")
    return 0


if __name__ == "__main__":
    # Run the importable module, not this __main__ copy, so that Ray pickles its tasks by reference
    from sb3_mrf.benchmark import main as _main

    sys.exit(_main())
