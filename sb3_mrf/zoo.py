"""RL Zoo glue: ``rl_zoo3 train --algo mrf``, ``enjoy`` and ``-optimize`` with the stock, unmodified zoo.

``--algo orso`` (``train`` and ``enjoy``) is the benchmark's online reward selection baseline,
``sb3_mrf.benchmark.orso.ORSO``, with ``hyperparams/orso.yml`` as its default config.

The zoo has no plugin hook, so ``sb3_mrf_zoo_hook`` (a stdlib-only module run at interpreter start
by a ``.pth``/``.start`` file) calls the ``register_*`` callbacks below right after the matching zoo
module has executed. Each callback takes that module object: ``from rl_zoo3 import ALGOS`` would fail
there, as the ``rl_zoo3`` package is only half initialised at that point. Each callback is idempotent.

``python -m sb3_mrf.zoo train ...`` is the zoo's own CLI with MRF registered first, for interpreters
that do not run ``.pth`` files (``python -S``, some embedded or frozen setups).

This module imports neither ``rl_zoo3`` nor ``optuna`` at import time.
"""

import functools
import inspect
import sys
from collections import ChainMap
from pathlib import Path
from types import ModuleType
from typing import Any

ALGO_NAME = "mrf"
ORSO_NAME = "orso"
# The default --conf-file of each algo registered here
DEFAULT_CONFIGS = {ALGO_NAME: f"{ALGO_NAME}.yml", ORSO_NAME: f"{ORSO_NAME}.yml"}

# Where the shipped configs live: inside the package in a wheel (copied there by setup.py's build_py),
# at the repository root in a checkout or an editable install.
_PACKAGE_DIR = Path(__file__).resolve().parent
_CONFIG_DIRS = (_PACKAGE_DIR / "hyperparams", _PACKAGE_DIR.parent / "hyperparams")


def config_path(name: str) -> str:
    """
    One of this project's shipped RL Zoo configs, ``hyperparams/<name>``, wherever the package runs from.

    What every user of the shipped configs calls (``--algo mrf``'s default, the benchmark's methods).

    :param name: The file name, e.g. ``"mrf.yml"`` or ``"sac_original.yml"``
    :return: Path of the packaged copy in an installed wheel, else of the checkout's top-level file
    """
    for directory in _CONFIG_DIRS:
        if (directory / name).is_file():
            return str(directory / name)
    raise FileNotFoundError(
        f"sb3-mrf's hyperparams/{name} is missing (looked in {[str(d) for d in _CONFIG_DIRS]}); reinstall sb3-mrf."
    )


def default_config_path() -> str:
    """
    The default ``--conf-file`` of ``--algo mrf``: this project's ``hyperparams/mrf.yml``.

    :return: Its path, from ``config_path``
    """
    return config_path(DEFAULT_CONFIGS[ALGO_NAME])


class MRFEnjoyLoader:
    """
    What ``enjoy`` and ``record_video`` see as ``ALGOS["mrf"]``: ``MRF.load`` with a one-transition buffer.

    The zoo shrinks the replay buffer of the off-policy algorithms it knows from a hard-coded list;
    MRF is not on it, so without this a full ``buffer_size`` (one reward column per component) would
    be allocated just to watch the agent.
    """

    @staticmethod
    def load(path: str, **kwargs: Any) -> Any:
        from sb3_mrf import MRF

        kwargs.setdefault("buffer_size", 1)
        # As the zoo does for its own off-policy algos: handle_timeout_termination excludes it
        kwargs.setdefault("optimize_memory_usage", False)
        return MRF.load(path, **kwargs)


def register_algo(utils_module: ModuleType) -> None:
    """Add ``mrf`` and ``orso`` to ``rl_zoo3.utils.ALGOS``, which ``train``'s parser reads for ``--algo``'s choices."""
    from sb3_mrf import MRF
    from sb3_mrf.benchmark.orso import ORSO

    utils_module.ALGOS.setdefault(ALGO_NAME, MRF)
    utils_module.ALGOS.setdefault(ORSO_NAME, ORSO)


def register_sampler(hyperparams_opt_module: ModuleType) -> None:
    """Add the ``mrf`` sampler and converter to ``rl_zoo3.hyperparams_opt``."""
    hyperparams_opt_module.HYPERPARAMS_SAMPLER.setdefault(ALGO_NAME, sample_mrf_params)
    hyperparams_opt_module.HYPERPARAMS_CONVERTER.setdefault(ALGO_NAME, convert_mrf_params)


def register_default_config(exp_manager_module: ModuleType) -> None:
    """
    Default ``ExperimentManager``'s config to this package's ``mrf.yml`` for ``--algo mrf`` (``orso.yml`` for
    ``--algo orso``).

    The zoo looks for ``hyperparams/<algo>.yml`` inside its own package. An explicit ``--conf-file``
    (``config=``) still wins.
    """
    manager_cls = exp_manager_module.ExperimentManager
    init = manager_cls.__init__
    if getattr(init, "_sb3_mrf_default_config", False):
        return
    signature = inspect.signature(init)

    @functools.wraps(init)
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        bound = signature.bind(self, *args, **kwargs)
        algo = bound.arguments.get("algo")
        if algo in DEFAULT_CONFIGS and not bound.arguments.get("config"):
            bound.arguments["config"] = config_path(DEFAULT_CONFIGS[algo])
        init(*bound.args, **bound.kwargs)

    __init__._sb3_mrf_default_config = True  # type: ignore[attr-defined]
    manager_cls.__init__ = __init__


def register_enjoy_loader(module: ModuleType) -> None:
    """Let ``enjoy`` (or ``record_video``) load ``mrf`` models through ``MRFEnjoyLoader``."""
    algos = module.ALGOS
    if isinstance(algos, ChainMap) and ALGO_NAME in algos.maps[0]:
        return
    # A view, not a copy: algos registered in rl_zoo3.utils.ALGOS later stay visible
    module.ALGOS = ChainMap({ALGO_NAME: MRFEnjoyLoader}, algos)


def register() -> None:
    """
    Register MRF in the zoo now, importing it; what the start-up hook does lazily.

    Unlike the hook, this raises on failure: it is called on purpose.
    """
    import rl_zoo3.enjoy
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.record_video
    import rl_zoo3.utils

    register_algo(rl_zoo3.utils)
    register_sampler(rl_zoo3.hyperparams_opt)
    register_default_config(rl_zoo3.exp_manager)
    register_enjoy_loader(rl_zoo3.enjoy)
    register_enjoy_loader(rl_zoo3.record_video)


def sample_mrf_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Optuna sampler for MRF: SAC's knobs plus those of MRF's default (``transfer="guided"``).
    The paper form's ``reg_coef``, ``kl_coef`` and ``fusion`` are not searched: under the default they
    feed the lambda diagnostics and the shaping report, not ``pi_o``.

    Search space, by the names Optuna stores (``convert_mrf_params`` maps them to MRF's arguments):

    - SAC's, as the zoo's SAC sampler: ``one_minus_gamma``, ``learning_rate``, ``batch_size_pow``,
      ``train_freq`` (with ``gradient_steps = train_freq``), ``tau``, ``net_arch``;
    - ``n_critics``: Q-networks per component, 2 to 4 (2 is SAC's clipped double Q);
    - ``ent_coef_init``: the initial temperature, learned from there (``ent_coef="auto_<init>"``);
    - ``guide_coef``: ``TransferConfig.guide_coef``, the largest weight of the guided pull, 1 to 100 (how strongly
      ``pi_o`` follows an auxiliary policy rated better than itself);
    - ``original_reward_auxiliary``: also train a component on ``r_o`` alone;
    - ``critic_diversity_coef``: weight of EDAC's term that keeps a component's critics apart, only
      sampled for Box actions with ``n_critics > 2`` (else MRF's default, 0): it compares the critics'
      action gradients, which Discrete actions do not have.

    :param trial: The Optuna trial
    :param n_actions: The zoo's ``action_space.shape[0]`` for Box actions, and 0 for any other space
        (it is set for action noise only), so 0 means Discrete here
    :param n_envs: Unused
    :param additional_args: Unused (HER is not supported by MRF)
    :return: The sampled hyperparameters, converted to MRF's keyword arguments
    """
    params = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        # 64 to 512: each gradient step trains one critic set per component
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 9),
        "train_freq": trial.suggest_int("train_freq", 1, 8),
        "tau": trial.suggest_float("tau", 0.001, 0.08, log=True),
        "net_arch": trial.suggest_categorical("net_arch", ["small", "medium", "big"]),
        "n_critics": trial.suggest_int("n_critics", 2, 4),
        "ent_coef_init": trial.suggest_float("ent_coef_init", 0.01, 1.0, log=True),
        "guide_coef": trial.suggest_float("guide_coef", 1.0, 100.0, log=True),
        "original_reward_auxiliary": trial.suggest_categorical("original_reward_auxiliary", [True, False]),
    }
    # EDAC's diversity term only means something with more than SAC's two critics, and needs Box actions
    if n_actions > 0 and params["n_critics"] > 2:
        params["critic_diversity_coef"] = trial.suggest_float("critic_diversity_coef", 1e-4, 1.0, log=True)
    trial.set_user_attr("gamma", 1 - params["one_minus_gamma"])
    trial.set_user_attr("batch_size", 2 ** params["batch_size_pow"])
    return convert_mrf_params(params)


def convert_mrf_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Map the names Optuna stores for ``sample_mrf_params`` to MRF's keyword arguments.

    The zoo also calls this on a stored trial's params (``--storage ... --trial-id``).

    :param sampled_params: Trial params, keyed as in ``sample_mrf_params``
    :return: Keyword arguments for ``MRF``
    """
    # Called by the zoo once rl_zoo3 is fully imported
    from rl_zoo3.hyperparams_opt import convert_offpolicy_params

    params = dict(sampled_params)
    n_critics = params.pop("n_critics", None)
    ent_coef_init = params.pop("ent_coef_init", None)
    guide_coef = params.pop("guide_coef", None)
    # gamma, batch_size, gradient_steps and policy_kwargs["net_arch"], as for SAC
    hyperparams = convert_offpolicy_params(params)
    if n_critics is not None:
        hyperparams["policy_kwargs"]["n_critics"] = n_critics
    if ent_coef_init is not None:
        hyperparams["ent_coef"] = f"auto_{ent_coef_init}"
    if guide_coef is not None:
        hyperparams["transfer"] = {"guide_coef": guide_coef}
    return hyperparams


def main() -> None:
    """``rl_zoo3``'s CLI (``train``, ``enjoy``, ``plot_train``, ...) with MRF registered first."""
    register()
    from rl_zoo3.cli import main as zoo_main

    if len(sys.argv) < 2:
        sys.exit("usage: python -m sb3_mrf.zoo {train,enjoy,plot_train,plot_from_file,all_plots} [args]")
    zoo_main()


if __name__ == "__main__":
    # Run the importable module, not this __main__ copy, so the hook's callbacks and ours are the same
    from sb3_mrf.zoo import main as _main

    _main()
