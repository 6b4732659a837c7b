"""What the benchmark runs: the envs and their budgets, the methods, the suites, and one zoo run per key.

A key is (env, method, seed). Imported by the runner, the aggregation and the plots; it imports none of them. Each
method is one row of ``METHODS``: its one-line description (what ``--help`` prints) and the zoo configuration it
runs. ``git log`` and ``docs/experiments.md`` keep the methods retired from the table.
"""

import copy
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

from sb3_mrf.mrf.transfer import TransferConfig
from sb3_mrf.zoo import config_path


@dataclass(frozen=True)
class EnvSetup:
    """
    How one env is benchmarked.

    :param budgets: ``n_timesteps`` per budget name
    :param eval_freq: steps between evaluations, per budget name
    :param eval_episodes: episodes per evaluation (all policies are deterministic)
    :param solve_threshold: a seed solves the task when its final evaluation return is at least this
    :param discrete: Discrete actions: SAC-based baselines run as MRF with n = 0
    :param shaping_terms: the names of the shaping terms of the env's ``mrf.yml`` entry, in order: one ``sac_term<i>``
        run per term, and ORSO's learners (``tests/test_benchmark.py`` checks them against the env the entry builds)
    :param potential: dotted path of a state potential for ``sac_pbrs`` on a discrete env (None: absent)
    :param methods: the methods of the ``paper`` suite on this env
    :param dense_return: also evaluate pi_o on ``r_o + sum_i f_i`` (Lunar Lander: gymnasium's own return)
    :param small_hyperparams: zoo overrides of the ``small`` budget for every method (e.g. an earlier
        ``learning_starts`` where the yml's would take most of the small budget)
    :param paper_form_hyperparams: zoo overrides of the paper's methods (``papers_mrf``): the paper's own shaping
        list, where ``mrf.yml``'s entry adds a term beyond it (the novelty terms of Hungry-Thirsty and the paper's
        Mountain Car) or sums its terms into one (Lunar Lander; the transfer methods keep the entry's list), and the
        paper form's tuned ``kl_coef``, which the entries do not set (MRF's default objective has no KL term)
    """

    budgets: dict[str, int]
    eval_freq: dict[str, int]
    eval_episodes: int
    solve_threshold: float | None
    discrete: bool
    shaping_terms: tuple[str, ...]
    potential: str | None = None
    methods: tuple[str, ...] = ()
    dense_return: bool = False
    small_hyperparams: dict[str, Any] = field(default_factory=dict)
    paper_form_hyperparams: dict[str, Any] = field(default_factory=dict)


# The zoo overrides of a method on one env, from the env's id and setup
Hyperparams = Callable[[str, EnvSetup], dict[str, Any]]


def fixed(**hyperparams: Any) -> Hyperparams:
    """The same zoo overrides on every env."""
    return lambda env_id, setup: hyperparams


NO_OVERRIDES = fixed()


@dataclass(frozen=True)
class Recipe:
    """One zoo configuration: ``--algo``, ``-conf`` (a file of ``hyperparams/``) and the overrides of its entry."""

    algo: str
    conf: str
    hyperparams: Hyperparams = NO_OVERRIDES


@dataclass(frozen=True)
class Method:
    """
    One benchmark method: what ``--help`` says of it, how it runs, and where it is defined.

    :param name: what ``--methods`` and the tables call it
    :param description: one line, printed by ``--help``
    :param recipe: how it runs
    :param discrete_recipe: how it runs on Discrete actions, where ``recipe``'s algorithm has none (SB3's SAC)
    :param actions: the one action space it is defined on (None: both)
    :param envs: the only envs it is defined on (empty: every env whose conf has an entry)
    """

    name: str
    description: str
    recipe: Recipe
    discrete_recipe: Recipe | None = None
    actions: Literal["Box", "Discrete"] | None = None
    envs: tuple[str, ...] = ()

    def recipe_on(self, env_id: str, setup: EnvSetup) -> Recipe:
        """How it runs on ``env_id``, or a ValueError that says why it is not defined there."""
        actions = "Discrete" if setup.discrete else "Box"
        if self.actions not in (None, actions):
            raise ValueError(f"{self.name} needs {self.actions} actions, {env_id} has {actions} actions")
        if self.envs and env_id not in self.envs:
            raise ValueError(f"{self.name} is defined on {', '.join(self.envs)} only ({self.description})")
        return self.discrete_recipe if setup.discrete and self.discrete_recipe else self.recipe


MRF_CONF = "mrf.yml"
EMPTY_SHAPING = "sb3_mrf.wrappers.EmptyShapingWrapper"
SUMMED_SHAPING = "sb3_mrf.wrappers.SummedShapingWrapper"
NOVELTY_WRAPPER = "sb3_mrf.shaping_sets.CountNoveltyShaping"
SINGLE_SHAPING = "sb3_mrf.wrappers.SingleShapingWrapper"
# The aggregation's row of the oracle single term: per env, the sac_term<i> it selects (aggregation.with_oracle_term)
ORACLE_TERM = "oracle_term"


def mrf_entry(hyperparams: Hyperparams = NO_OVERRIDES) -> Recipe:
    """MRF with ``mrf.yml``'s entry of the env and ``hyperparams``."""
    return Recipe("mrf", MRF_CONF, hyperparams)


def papers_mrf(fusion: str, reg_coef: float | None = None, **hyperparams: Any) -> Recipe:
    """
    The paper's MRF (``transfer: paper``) on the paper's shaping list: ``mrf.yml``'s entry with ``fusion``,
    ``reg_coef`` (None: the entry's, MRF's default 1.0 where it sets none; spelled out, so that the command shows it),
    the env's ``paper_form_hyperparams``, then ``hyperparams``.
    """

    def build(env_id: str, setup: EnvSetup) -> dict[str, Any]:
        if reg_coef is None:
            coef = float(read_zoo_entry(config_path(MRF_CONF), env_id).get("reg_coef", 1.0))
        else:
            coef = reg_coef
        return {"reg_coef": coef, "fusion": fusion, "transfer": "paper", **setup.paper_form_hyperparams, **hyperparams}

    return mrf_entry(build)


# The fields in which TransferConfig.paper() departs from MRF's default: a transfer dict overrides the default, so the
# paper's form with one mechanism added names each of them
PAPERS_TRANSFER = {
    name: value for name, value in asdict(TransferConfig.paper()).items() if value != getattr(TransferConfig(), name)
}


def paper_form_with(**transfer: Any) -> Recipe:
    """``mrf.yml``'s entry under Eq. 8 (``kl_coef`` 1) with the paper's transfer, changed by ``transfer``."""
    return mrf_entry(fixed(transfer={**PAPERS_TRANSFER, **transfer} if transfer else "paper", kl_coef=1.0))


def single_reward_mrf(reward_wrappers: Callable[[str, EnvSetup], list[Any]]) -> Recipe:
    """
    SAC on Discrete actions, which SB3's SAC has not: MRF with n = 0 (discrete SAC, the paper's MRF_0) from
    ``mrf.yml``'s entry, its shaping set emptied by ``EmptyShapingWrapper`` after ``reward_wrappers`` changed the
    reward it learns from.
    """

    def build(env_id: str, setup: EnvSetup) -> dict[str, Any]:
        # n = 0 with nothing added: the yml's f = 0 auxiliary would make it MRF with m = 1, not SAC
        return {"env_wrapper": [*reward_wrappers(env_id, setup), EMPTY_SHAPING], "original_reward_auxiliary": False}

    return Recipe("mrf", MRF_CONF, build)


def potential_shaping(env_id: str, setup: EnvSetup) -> list[Any]:
    """``sac_pbrs``'s reward on a Discrete env: ``r_o + gamma Phi(s') - Phi(s)`` at the entry's gamma."""
    if setup.potential is None:
        raise ValueError(f"sac_pbrs is not defined on {env_id}: it has no state potential")
    gamma = read_zoo_entry(config_path(MRF_CONF), env_id).get("gamma", 0.99)
    return [{"sb3_mrf.shaping_sets.PotentialShaping": {"potential": setup.potential, "gamma": gamma}}]


def novelty_bonus_wrappers(env_id: str) -> list[Any]:
    """
    The ``env_wrapper`` list of ``sac_novelty``: the env's shaping dropped, then the novelty term of its ``mrf.yml``
    entry added and summed into the reward. The zoo's ``Monitor`` sits below, so evaluations still score ``r_o``.
    """
    novelty = [wrapper for wrapper in entry_wrappers(env_id) if wrapper_name(wrapper) == NOVELTY_WRAPPER]
    if not novelty:
        raise ValueError(f"sac_novelty adds the novelty term of mrf.yml's entry, and {env_id}'s adds none")
    return [EMPTY_SHAPING, *novelty, SUMMED_SHAPING]


def summed_shaping(env_id: str) -> list[Any]:
    """
    The ``env_wrapper`` list of ``sac_rs``: ``mrf.yml``'s entry's (its shaping set, and any term it adds to the env's,
    such as a novelty bonus), then every term summed into the reward. Summed shaping sums what MRF fuses: a term that
    MRF's entry adds goes to this baseline too (issue 47), where ``sac_shaping.yml``'s entry sums the env's own terms.
    """
    return [*entry_wrappers(env_id), SUMMED_SHAPING]


def term_method(term: int) -> str:
    """The name of the oracle single term's run on term ``term`` of the env's ``mrf.yml`` entry."""
    return f"sac_term{term}"


def single_term_wrappers(term: int) -> Callable[[str, EnvSetup], list[Any]]:
    """
    The ``env_wrapper`` list of ``sac_term<term>``: ``mrf.yml``'s entry's, then ``SingleShapingWrapper`` adding its
    term ``term`` to the reward and emptying the shaping. A ValueError where the entry has fewer terms names them.
    """

    def wrappers(env_id: str, setup: EnvSetup) -> list[Any]:
        terms = setup.shaping_terms
        if term >= len(terms):
            defined = ", ".join(term_method(i) for i in range(len(terms)))
            raise ValueError(
                f"{term_method(term)} is not defined on {env_id}: its mrf.yml entry has {len(terms)} shaping terms "
                f"({', '.join(terms)}), so run {defined}"
            )
        return [*entry_wrappers(env_id), {SINGLE_SHAPING: {"term": term}}]

    return wrappers


def single_term_method(term: int) -> Method:
    """
    ``sac_term<term>``: SAC on ``r_o + f_term`` with the env's ``sac_original.yml`` entry unchanged but for the reward
    (Discrete: MRF with n = 0 from ``mrf.yml``'s), one of the runs that ``oracle_term`` selects among.
    """
    wrappers = single_term_wrappers(term)
    return Method(
        term_method(term),
        f"SAC on r_o + f_{term}, term {term} of mrf.yml's entry (Discrete: MRF with n = 0); oracle_term: the best term",
        Recipe("sac", "sac_original.yml", lambda env_id, setup: {"env_wrapper": wrappers(env_id, setup)}),
        single_reward_mrf(wrappers),
    )


METHODS: dict[str, Method] = {
    method.name: method
    for method in (
        Method(
            "sac",
            "SAC on r_o alone (Discrete actions: MRF with n = 0, the paper's MRF_0)",
            Recipe("sac", "sac_original.yml"),
            single_reward_mrf(lambda env_id, setup: []),
        ),
        Method(
            "sac_rs",
            "SAC on r_o + sum_i f_i, summed shaping, over every term of mrf.yml's entry (its novelty term included)",
            Recipe("sac", "sac_shaping.yml", lambda env_id, setup: {"env_wrapper": summed_shaping(env_id)}),
            single_reward_mrf(lambda env_id, setup: summed_shaping(env_id)),
        ),
        Method(
            "sac_pbrs",
            "SAC on r_o plus potential-based shaping (Ng et al. 1999)",
            Recipe("sac", "sac_potential.yml"),
            single_reward_mrf(potential_shaping),
        ),
        Method(
            "sac_novelty",
            "SAC on r_o plus the novelty term of mrf.yml's entry: its exploration bonus without MRF",
            Recipe("sac", "sac_original.yml", lambda env_id, setup: {"env_wrapper": novelty_bonus_wrappers(env_id)}),
            single_reward_mrf(lambda env_id, setup: novelty_bonus_wrappers(env_id)),
        ),
        Method("mrf", "the paper's basic MRF: reg_coef 0, raw-Q fusion", papers_mrf("q", reg_coef=0.0)),
        Method("mrf_reg", "the paper's MRF with mrf.yml's reg_coef, raw-Q fusion", papers_mrf("q")),
        Method(
            "mrf_reg_adv",
            "mrf_reg with advantage fusion (docs/mrf.md, 'A known weakness'); Hungry-Thirsty's MRF_7",
            papers_mrf("advantage"),
        ),
        Method(
            "mrf_reg_kl1",
            "mrf_reg with kl_coef 1, the paper's Eq. 8 as written, where the env's paper form tunes another",
            papers_mrf("q", kl_coef=1.0),
        ),
        Method("mrf_paper", "mrf.yml's entry in the paper's form (transfer: paper, kl_coef 1)", paper_form_with()),
        Method(
            "mrf_guided",
            "mrf_paper plus the critic-guided pull towards the auxiliary that Q_o rates best",
            paper_form_with(guide_coef=10.0),
        ),
        Method(
            "mrf_scheduled",
            "mrf_paper with scheduled behaviour: auxiliaries act segments of 100 steps",
            paper_form_with(behaviour="scheduled", auxiliary_segment_length=100),
        ),
        Method("mrf_default", "mrf.yml's entry as it is: MRF's default (docs/mrf.md, 'Transfer')", mrf_entry()),
        # Hopper's entry trains EDAC's 5 critics per component with EDAC's diversity term (An et al. 2021), at 17-24x
        # SAC's wall time per step: what the ensemble buys, the entry's net otherwise
        Method(
            "mrf_default_2q",
            "Hopper's ensemble ablation: mrf_default with SAC's 2 critics and no EDAC diversity term",
            mrf_entry(fixed(critic_diversity_coef=0.0, policy_kwargs={"net_arch": [256, 256], "n_critics": 2})),
            envs=("HopperShaped-v5",),
        ),
        Method(
            "mrf_5",
            "Hungry-Thirsty's MRF_5 (Sec. 4.2): mrf_reg_adv on r1..r3 and the f = 0 auxiliary",
            papers_mrf("advantage", env_kwargs={"distance_shaping": False}),
            envs=("HungryThirsty-v0",),
        ),
        Method("dqn", "SB3's DQN on r_o", Recipe("dqn", "dqn_original.yml"), actions="Discrete"),
        Method("sac_gsde", "the zoo's tuned SAC with gSDE on r_o (Mountain Car)", Recipe("sac", "sac_gsde.yml")),
        # MRF's Lunar Lander entry learns at [64, 64], the zoo's SAC at [256, 256]: both sizes are a baseline
        Method(
            "sac_mrf_nets",
            "SAC on r_o at the network sizes of mrf.yml's entry, where they differ from the zoo's (Lunar Lander)",
            Recipe("sac", "sac_original.yml", lambda env_id, setup: {"policy_kwargs": entry_policy_kwargs(env_id)}),
            actions="Box",
            envs=("LunarLanderContinuousSparse-v3",),
        ),
        Method(
            "tqc",
            "sb3-contrib's TQC on r_o with the zoo's tuned entry of the underlying task",
            Recipe("tqc", "tqc_original.yml"),
            actions="Box",
        ),
        Method(
            "orso",
            "ORSO-style online selection: UCB1 shares the steps among SAC learners on r_o + f_i, one per term",
            Recipe("orso", "orso.yml"),
            actions="Box",
        ),
    )
}

BASELINES = ("sac", "sac_rs", "sac_pbrs")
# The paper's three MRF variants, on every env
PAPER_METHODS = ("mrf", "mrf_reg", "mrf_reg_adv")
# Transfer beyond Eq. 8 (docs/mrf.md, "Transfer"): the paper's form, each mechanism added alone, and MRF's default
TRANSFER_METHODS = ("mrf_paper", "mrf_guided", "mrf_scheduled", "mrf_default")
# +100 at the goal minus 0.1 a^2: 90 or more is a goal reached at a small energy cost (MRF's target in 20k steps).
MOUNTAIN_CAR = EnvSetup(
    budgets={"small": 20_000, "full": 50_000},
    eval_freq={"small": 2_000, "full": 5_000},
    eval_episodes=5,
    solve_threshold=90.0,
    discrete=False,
    shaping_terms=("speed", "approach"),  # the zoo's id; the paper's task has its own
    methods=(*BASELINES, *PAPER_METHODS, "mrf_reg_kl1", *TRANSFER_METHODS, "sac_gsde", "tqc"),
    # Under Eq. 8 (kl_coef 1) pi_o did not follow the speed policy, which scored 93-98 while pi_o stayed at 0; the
    # mrf.yml entries set 100 until MRF's default, which has no KL term, replaced the paper's form there
    paper_form_hyperparams={"kl_coef": 100.0},
)


def with_reward_selection(setup: EnvSetup) -> EnvSetup:
    """``setup`` with the oracle single term's runs, one per term of its entry, and, on Box actions, ORSO."""
    terms = tuple(term_method(term) for term in range(len(setup.shaping_terms)))
    return replace(setup, methods=(*setup.methods, *(() if setup.discrete else ("orso",)), *terms))


ENVS: dict[str, EnvSetup] = {
    # Goal: +100 at S_G, -0.1 per step, so any return above 90 reached the goal (the best is 99.8).
    "RandomWalk-v0": EnvSetup(
        budgets={"small": 5_000, "full": 10_000},
        eval_freq={"small": 250, "full": 500},
        eval_episodes=2,
        solve_threshold=90.0,
        discrete=True,
        shaping_terms=("approach", "leave_left", "away"),
        potential="sb3_mrf.shaping_sets.random_walk_potential",
        methods=(*BASELINES, *PAPER_METHODS, *TRANSFER_METHODS, "dqn"),
    ),
    # r_o: 1 per step when not hungry, 200 steps. No accepted "solved" level: none is claimed.
    # Sec. 4.2 compares MRF_0 (sac: discrete SAC, no shaping), MRF_5 (mrf_5) and MRF_7 (mrf_reg_adv).
    "HungryThirsty-v0": EnvSetup(
        budgets={"small": 20_000, "full": 200_000},
        eval_freq={"small": 2_000, "full": 10_000},
        eval_episodes=5,
        solve_threshold=None,
        discrete=True,
        shaping_terms=("consume", "count_norm", "singh_optimal", "food_distance", "water_distance", "novelty"),
        methods=("sac", "sac_rs", "sac_novelty", *PAPER_METHODS, "mrf_5", *TRANSFER_METHODS, "dqn"),
        paper_form_hyperparams={"env_wrapper": None},
    ),
    # The paper's task and shaping (approach and the adverse away) and the zoo's standard id with the speed and
    # approach shaping of sb3_mrf.shaping_sets (the speed term's own policy reaches the goal without exploration
    # noise; the paper's approach and away do not): one setup.
    # mrf.yml's entry of the paper's task adds a novelty term, as Hungry-Thirsty's does
    "MountainCarContinuousShaped-v1": replace(
        MOUNTAIN_CAR,
        shaping_terms=("approach", "away", "novelty"),
        methods=(*MOUNTAIN_CAR.methods, "sac_novelty"),
        paper_form_hyperparams={**MOUNTAIN_CAR.paper_form_hyperparams, "env_wrapper": None},
    ),
    "MountainCarContinuous-v0": MOUNTAIN_CAR,
    # Sparse r_o: the terminal +-100 and the fuel costs. 50 or more: landed (provisional threshold).
    "LunarLanderContinuousSparse-v3": EnvSetup(
        budgets={"small": 20_000, "full": 500_000},
        eval_freq={"small": 5_000, "full": 10_000},
        eval_episodes=5,
        solve_threshold=50.0,
        discrete=False,
        shaping_terms=("summed",),
        methods=(*BASELINES, *PAPER_METHODS, *TRANSFER_METHODS, "tqc", "sac_mrf_nets"),
        dense_return=True,
        small_hyperparams={"learning_starts": 2_000},
        # the paper's four terms, where mrf.yml's entry ships their sum as the only term
        paper_form_hyperparams={"env_wrapper": None},
    ),
    # gymnasium's Hopper reward; 2500 as the usual "hops well" level (provisional threshold).
    "HopperShaped-v5": EnvSetup(
        budgets={"small": 10_000, "full": 1_000_000},
        eval_freq={"small": 2_500, "full": 10_000},
        eval_episodes=5,
        solve_threshold=2500.0,
        discrete=False,
        shaping_terms=("forward", "healthy", "ctrl"),
        methods=(*BASELINES, *PAPER_METHODS, *TRANSFER_METHODS, "mrf_default_2q", "tqc"),
        small_hyperparams={"learning_starts": 2_000},
    ),
}
# Every env's oracle single term runs, one per term of its entry, and ORSO on Box actions
ENVS = {env_id: with_reward_selection(setup) for env_id, setup in ENVS.items()}
# The oracle single term's runs, as many as the entry with the most terms has (Hungry-Thirsty's 6)
METHODS |= {
    method.name: method
    for method in map(single_term_method, range(max(len(setup.shaping_terms) for setup in ENVS.values())))
}
ALL_METHODS = tuple(METHODS)
# The tables' and figures' order: the methods, then the oracle single term's row
ROW_ORDER = (*ALL_METHODS, ORACLE_TERM)
# What answers "does transfer beat the baselines": the SAC baselines, the paper's form and MRF's default, with the
# tuned single-reward learner of the env's action space, DQN (Discrete) or TQC (Box)
TRANSFER_SUITE_METHODS = (*BASELINES, "mrf_paper", "mrf_default", "dqn", "tqc")
SUITES: dict[str, dict[str, tuple[str, ...]]] = {
    "paper": {env_id: setup.methods for env_id, setup in ENVS.items()},
    # Sec. 4.1 alone
    "random_walk": {"RandomWalk-v0": ENVS["RandomWalk-v0"].methods},
    # Sec. 4.2 alone: MRF_0, MRF_5, MRF_7
    "hungry_thirsty": {"HungryThirsty-v0": ("sac", "mrf_5", "mrf_reg_adv")},
    # on every env, those of its methods (Hungry-Thirsty has no potential: no sac_pbrs)
    "transfer": {
        env_id: tuple(method for method in TRANSFER_SUITE_METHODS if method in setup.methods)
        for env_id, setup in ENVS.items()
    },
}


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
    The zoo run of one method of ``METHODS`` on one env: its recipe there, the benchmark's callbacks (MRF's
    diagnostics, and the dense return where the env has one) and the budget's overrides.

    A ValueError says why the method is not defined on the env: its action space, an env of its own, a term or
    potential the env lacks, or no entry of the env in its conf.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}, expected one of {ALL_METHODS}")
    setup = ENVS[env_id]
    recipe = METHODS[method].recipe_on(env_id, setup)
    folder = os.path.join(out, "runs", env_id, method, f"seed{seed}")
    spec = RunSpec(
        env_id=env_id,
        method=method,
        seed=seed,
        algo=recipe.algo,
        conf=config_path(recipe.conf),
        n_timesteps=setup.budgets[budget],
        eval_freq=setup.eval_freq[budget],
        eval_episodes=setup.eval_episodes,
        folder=folder,
        # a copy: the runner and the callers change a spec's hyperparams in place
        hyperparams=copy.deepcopy(recipe.hyperparams(env_id, setup)),
    )
    if env_id not in read_zoo_config(spec.conf):
        raise ValueError(f"{recipe.conf} has no entry for {env_id}: {method} is absent there")
    logs = {"sb3_mrf.callbacks.BenchmarkDiagnosticsCallback": "diagnostics.npz"} if recipe.algo == "mrf" else {}
    if setup.dense_return:
        logs["sb3_mrf.callbacks.DenseReturnCallback"] = "dense.npz"
    if logs:
        spec.hyperparams["callback"] = [
            {
                callback: {
                    "log_path": os.path.join(folder, name),
                    "eval_freq": spec.eval_freq,
                    "n_eval_episodes": spec.eval_episodes,
                }
            }
            for callback, name in logs.items()
        ]
    if budget == "small":
        spec.hyperparams.update(setup.small_hyperparams)
    return spec


def read_zoo_config(path: str) -> dict[str, Any]:
    """A zoo yml file, with its ``!!float`` tags."""
    import yaml

    with open(path) as f:
        return yaml.load(f, Loader=yaml.UnsafeLoader) or {}


def entry_wrappers(env_id: str) -> list[Any]:
    """The ``env_wrapper`` list of the env's ``mrf.yml`` entry (the zoo takes one wrapper or a list; none: empty)."""
    wrappers = read_zoo_entry(config_path(MRF_CONF), env_id).get("env_wrapper") or []
    return [wrappers] if isinstance(wrappers, str | dict) else list(wrappers)


def entry_policy_kwargs(env_id: str) -> str:
    """The ``policy_kwargs`` of the env's ``mrf.yml`` entry, as the zoo reads them (a string of a dict)."""
    return read_zoo_entry(config_path(MRF_CONF), env_id)["policy_kwargs"]


def wrapper_name(wrapper: str | dict[str, Any]) -> str:
    """The dotted path of one ``env_wrapper`` item: a path, or a one-key dict of a path and its kwargs."""
    return wrapper if isinstance(wrapper, str) else next(iter(wrapper))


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
