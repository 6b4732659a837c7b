"""What the benchmark runs: the envs and their budgets, the methods, the suites, and one zoo run per key.

A key is (env, method, seed). Imported by the runner, the aggregation and the plots; it imports none of them.
"""

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from sb3_mrf.mrf.transfer import TRANSFER_DEFAULTS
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
    :param potential: dotted path of a state potential for ``sac_pbrs`` on a discrete env (None: absent)
    :param methods: the methods of the ``paper`` suite on this env
    :param dense_return: also evaluate pi_o on ``r_o + sum_i f_i`` (Lunar Lander: gymnasium's own return)
    :param small_hyperparams: zoo overrides of the ``small`` budget for every method (e.g. an earlier
        ``learning_starts`` where the yml's would take most of the small budget)
    :param paper_form_hyperparams: zoo overrides of the paper's methods (``MRF_METHODS``, ``PAPER_BOUND_METHOD``,
        ``component_lists``): the paper's own shaping list, where ``mrf.yml``'s entry adds a term beyond it (the
        novelty terms of Hungry-Thirsty and the paper's Mountain Car) or sums its terms into one (Lunar Lander; the
        transfer methods keep the entry's list), and the paper form's tuned ``kl_coef``, which the entries of the
        default (the recommended set) do not set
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
    paper_form_hyperparams: dict[str, Any] = field(default_factory=dict)
    component_lists: dict[str, dict[str, Any]] = field(default_factory=dict)


MRF_METHODS = ("mrf", "mrf_reg", "mrf_reg_adv")
# mrf_reg under the paper's own Eq. 8 (kl_coef 1), on the envs whose paper form sets another kl_coef
PAPER_BOUND_METHOD = "mrf_reg_kl1"
# Sec. 4.2's shorter list on Hungry-Thirsty: MRF_5 is r1..r3 and the f = 0 auxiliary. Its MRF_7 (r1..r5 and
# the f = 0 auxiliary) is the yml's entry as it is, which mrf_reg_adv runs.
HUNGRY_THIRSTY_LISTS = {"mrf_5": {"distance_shaping": False}}
# Transfer beyond Eq. 8 (docs/mrf.md, "Transfer"): mrf.yml's entry under the paper's bound (kl_coef 1), with
# critic-guided distillation and scheduled behaviour each on or off. mrf_paper is the paper's method as it is;
# mrf_transfer has both; mrf_transfer_best adds the target critic's best-policy bootstrap, mrf_transfer_ret the
# episode-return bound, mrf_transfer_ret_pref that and the schedule's preferred share, and mrf_transfer_hold the
# bound with auxiliaries that act to the episode's end once chosen (1000 steps: no benchmark episode is longer);
# mrf_transfer_hold_sac is that with SAC's own loss on Q_o in Eq. 8's place, lambda a diagnostic only, and
# mrf_transfer_eval that with the evaluated guide: every 1000 steps each policy is evaluated on r_o (2 episodes),
# and pi_o is pulled towards an auxiliary whose return beats its own; its segments are the env entry's.
# Each method spells out every transfer option, whatever MRF's defaults are (the recommended set since it became the
# default; an auxiliary acts to its episode's end by default, and the methods that ran before that set 100 steps).
# Q_o at gamma (target_gamma None) where an entry sets another (Lunar Lander's): Eq. 8 fuses the critics at one discount
PAPER_FORM = {"transfer": "paper", **TRANSFER_DEFAULTS["paper"], "target_bootstrap": "own", "target_gamma": None}
SHORT_SEGMENTS = {"behaviour_kwargs": {"auxiliary_segment_length": 100}}
HELD_SEGMENTS = {"behaviour_kwargs": {"auxiliary_segment_length": 1000}}
TRANSFER_METHODS: dict[str, dict[str, Any]] = {
    "mrf_paper": PAPER_FORM,
    "mrf_guided": {**PAPER_FORM, "transfer": "guided"},
    "mrf_scheduled": {**PAPER_FORM, "behaviour": "scheduled", **SHORT_SEGMENTS},
    "mrf_transfer": {**PAPER_FORM, "transfer": "guided", "behaviour": "scheduled", **SHORT_SEGMENTS},
    "mrf_transfer_best": {
        **PAPER_FORM,
        "transfer": "guided",
        "behaviour": "scheduled",
        "target_bootstrap": "best",
        **SHORT_SEGMENTS,
    },
    "mrf_transfer_ret": {
        **PAPER_FORM,
        "transfer": "guided",
        "behaviour": "scheduled",
        "episode_return_bound": True,
        **SHORT_SEGMENTS,
    },
    "mrf_transfer_ret_pref": {
        **PAPER_FORM,
        "transfer": "guided",
        "behaviour": "scheduled",
        "episode_return_bound": True,
        "behaviour_kwargs": {"auxiliary_segment_length": 100, "preferred_share": 0.5},
    },
    "mrf_transfer_hold": {
        **PAPER_FORM,
        "transfer": "guided",
        "behaviour": "scheduled",
        "episode_return_bound": True,
        **HELD_SEGMENTS,
    },
    "mrf_transfer_hold_sac": {
        **PAPER_FORM,
        "transfer": "guided",
        "behaviour": "scheduled",
        "episode_return_bound": True,
        "target_objective": "sac",
        **HELD_SEGMENTS,
    },
    # MRF's defaults; its segments are the env entry's behaviour_kwargs (none but Hungry-Thirsty's sets any, and
    # without them an auxiliary acts to its episode's end)
    "mrf_transfer_eval": {"transfer": "guided", **TRANSFER_DEFAULTS["guided"], "target_bootstrap": "own"},
}
# MRF's default with a longer horizon for Q_o alone (target_gamma), for a r_o that pays at the episode's end: on Lunar
# Lander (sparse) gamma 0.99 values hovering to the time limit above a crash and about as a landing; 0.999 ranks them
# as the undiscounted return does. Over 10 seeds at 50k it ended at -111.7 (AUC -141.2) where the same set at gamma
# ended at -123.3 (AUC -152.8), so the Lunar entry ships it (results/lunar_50k_long). sac_long is SAC on r_o at that
# discount: whether the horizon alone does it.
LONG_HORIZON_GAMMA = 0.999
LONG_HORIZON_METHOD = "mrf_transfer_eval_long"
TRANSFER_METHODS[LONG_HORIZON_METHOD] = {**TRANSFER_METHODS["mrf_transfer_eval"], "target_gamma": LONG_HORIZON_GAMMA}
SAC_LONG_HORIZON_METHOD = "sac_long"
# That with a guide margin of 10% in place of 1%: the critic's guide pulls pi_o only where Q_o prefers the guide's
# action by a tenth of |Q_o|. The idea: before Q_o has learnt the long horizon, its ratings' noise can pass a 1%
# margin on many states, and every pull goes one way, towards the guide. On Lunar Lander pi_o copied the summed
# policy's early hovering, where SAC on r_o, and MRF without the guide, crash within about 100 steps and score 60
# more (one-seed probes). Over seeds 0-3 it ended below mrf_transfer_eval_long on three, so the 1% margin stays
# (results/lunar_50k_baselines10).
GUIDE_MARGIN_METHOD = "mrf_transfer_eval_long_margin"
TRANSFER_METHODS[GUIDE_MARGIN_METHOD] = {**TRANSFER_METHODS[LONG_HORIZON_METHOD], "guide_margin": 0.1}
# SAC on r_o plus the novelty term of the env's mrf.yml entry, summed in: the exploration bonus without MRF, on the
# envs whose entry adds one
NOVELTY_METHOD = "sac_novelty"
NOVELTY_WRAPPER = "sb3_mrf.shaping_sets.CountNoveltyShaping"
# Hopper's entry trains EDAC's 5 critics per component with EDAC's diversity term (An et al. 2021), at 17-24x SAC's
# wall time per step. This is the recommended set with SAC's 2 critics and no diversity term, the entry's net
# otherwise: what the ensemble buys.
TWO_CRITICS_METHOD = "mrf_transfer_eval_2q"
TWO_CRITICS_HYPERPARAMS = {"critic_diversity_coef": 0.0, "policy_kwargs": {"net_arch": [256, 256], "n_critics": 2}}
# The recommended set with the sum of the entry's terms as one more term (sb3_mrf.wrappers.SummedShapingTerm): summed
# shaping's learner as an auxiliary. Lunar Lander's terms are useful only together, and no single-term policy lands.
SUMMED_TERM_METHOD = "mrf_transfer_eval_summed"
# That with the sum as the only term (keep_terms=False): one auxiliary, summed shaping's learner, which then acts for
# more of the time than one of five.
SUMMED_ONLY_METHOD = "mrf_transfer_eval_summed_only"
# That with the evaluated guide's lead taken from each policy's moving average of its evaluations (guide_eval_memory
# 0.8: about the last 5, 10 episodes): where a policy lands on some episodes only, 2 episodes' returns swing by more
# than the lead, and one evaluation that finds none halves the pull.
SUMMED_ONLY_AVERAGED_METHOD = "mrf_transfer_eval_summed_avg"
# The summed-only method with the auxiliary acting 90% of the segments throughout (no annealing): summed shaping's
# learner acts about as often as in sac_rs, where it shares the acting with pi_o otherwise.
SUMMED_ONLY_ACTING_METHOD = "mrf_transfer_eval_summed_acting"
# The summed-only method with [64, 64] nets: at 50k steps pi_o ended above -100 on 3 of 5 seeds, at [256, 256] on 2 of
# 5 (results/lunar_50k_s5); over 10 seeds level with sac_rs, 4 of 10 each (results/lunar_50k_s10). The Lunar entry
# since 5b462ae, which from b279e81 on adds target_gamma 0.999: there mrf_transfer_eval is this with Q_o's long horizon.
SUMMED_ONLY_SMALL_NETS_METHOD = "mrf_transfer_eval_summed_only_64"
# That with a second copy of the sum: two auxiliaries learn summed shaping's reward from their own initialisations and
# act in turn, filling one buffer. Each seed of summed shaping lands or hovers by 50k steps; two learners are two
# chances, and a landing either finds reaches the other and Q_o through the buffer. Measured worse than one copy
# (results/lunar_50k_twice: each copy acts a quarter of the time, and neither learned to land).
SUMMED_TWICE_METHOD = "mrf_transfer_eval_summed_twice"
# sac_rs as the Discrete envs run it, on any env: MRF with n = 0 on r_o + sum_i f_i, SAC inside MRF's own networks and
# update. Beside sac_rs (SB3's SAC, whose nets it takes on Box envs) it tells whether MRF's SAC learns what SB3's does
# over a whole run (on Lunar Lander, within its spread at 4 seeds: results/lunar_50k_s5).
MRF_SUMMED_SAC_METHOD = "mrf_n0_rs"
SUMMED_TERM_WRAPPER = "sb3_mrf.wrappers.SummedShapingTerm"
SUMMED_METHODS = {
    SUMMED_TERM_METHOD: {"keep_terms": True},
    SUMMED_ONLY_METHOD: {"keep_terms": False},
    SUMMED_ONLY_AVERAGED_METHOD: {"keep_terms": False, "guide_eval_memory": 0.8},
    SUMMED_ONLY_ACTING_METHOD: {"keep_terms": False, "behaviour_kwargs": {"initial_share": 0.9, "final_share": 0.9}},
    SUMMED_ONLY_SMALL_NETS_METHOD: {"keep_terms": False, "policy_kwargs": {"net_arch": [64, 64]}},
    SUMMED_TWICE_METHOD: {"keep_terms": False, "policy_kwargs": {"net_arch": [64, 64]}, "second_copy": True},
}
# What answers "does transfer beat the baselines": the three SAC baselines, the paper, and the candidates for the
# default: both mechanisms with the episode-return bound, with auxiliaries acting to the episode's end, that with
# SAC's objective for pi_o (lambda and Eq. 5 then only diagnostics), and that with the evaluated guide (the
# recommended set, docs/mrf.md).
TRANSFER_SUITE_METHODS = (
    "sac",
    "sac_rs",
    "sac_pbrs",
    "mrf_paper",
    "mrf_transfer_ret",
    "mrf_transfer_hold",
    "mrf_transfer_hold_sac",
    "mrf_transfer_eval",
)
# +100 at the goal minus 0.1 a^2: 90 or more is a goal reached at a small energy cost (MRF's target in 20k steps).
MOUNTAIN_CAR = EnvSetup(
    budgets={"small": 20_000, "full": 50_000},
    eval_freq={"small": 2_000, "full": 5_000},
    eval_episodes=5,
    solve_threshold=90.0,
    discrete=False,
    methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, PAPER_BOUND_METHOD, *TRANSFER_METHODS, "sac_gsde", "tqc"),
    # Under Eq. 8 (kl_coef 1) pi_o did not follow the speed policy, which scored 93-98 while pi_o stayed at 0; the
    # mrf.yml entries set 100 until the recommended set, which has no kl_coef, became MRF's default
    paper_form_hyperparams={"kl_coef": 100.0},
)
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
        methods=("sac", "sac_rs", NOVELTY_METHOD, *MRF_METHODS, *HUNGRY_THIRSTY_LISTS, *TRANSFER_METHODS, "dqn"),
        component_lists=HUNGRY_THIRSTY_LISTS,
        paper_form_hyperparams={"env_wrapper": None},
    ),
    # The paper's task and shaping (approach and the adverse away) and the zoo's standard id with the speed and
    # approach shaping of sb3_mrf.shaping_sets (the speed term's own policy reaches the goal without exploration
    # noise; the paper's approach and away do not): one setup.
    # mrf.yml's entry of the paper's task adds a novelty term, as Hungry-Thirsty's does
    "MountainCarContinuousShaped-v1": replace(
        MOUNTAIN_CAR,
        methods=(*MOUNTAIN_CAR.methods, NOVELTY_METHOD),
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
        methods=(
            "sac",
            "sac_rs",
            "sac_pbrs",
            SAC_LONG_HORIZON_METHOD,
            *MRF_METHODS,
            *TRANSFER_METHODS,
            *SUMMED_METHODS,
            MRF_SUMMED_SAC_METHOD,
            "tqc",
        ),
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
        methods=("sac", "sac_rs", "sac_pbrs", *MRF_METHODS, *TRANSFER_METHODS, TWO_CRITICS_METHOD, "tqc"),
        small_hyperparams={"learning_starts": 2_000},
    ),
}
SUITES: dict[str, dict[str, tuple[str, ...]]] = {
    "paper": {env_id: setup.methods for env_id, setup in ENVS.items()},
    # Sec. 4.1 alone
    "random_walk": {"RandomWalk-v0": ENVS["RandomWalk-v0"].methods},
    # Sec. 4.2 alone: MRF_0, MRF_5, MRF_7
    "hungry_thirsty": {"HungryThirsty-v0": ("sac", "mrf_5", "mrf_reg_adv")},
    # Transfer against the baselines, on every env that has them (Hungry-Thirsty has no potential: no sac_pbrs),
    # with the tuned single-reward learner of the env's action space: DQN (Discrete) or TQC (Box)
    "transfer": {
        env_id: tuple(method for method in (*TRANSFER_SUITE_METHODS, "dqn", "tqc") if method in setup.methods)
        for env_id, setup in ENVS.items()
    },
}
ALL_METHODS = (
    "sac",
    "sac_rs",
    "sac_pbrs",
    NOVELTY_METHOD,
    SAC_LONG_HORIZON_METHOD,
    *MRF_METHODS,
    PAPER_BOUND_METHOD,
    *TRANSFER_METHODS,
    TWO_CRITICS_METHOD,
    *SUMMED_METHODS,
    MRF_SUMMED_SAC_METHOD,
    *HUNGRY_THIRSTY_LISTS,
    "dqn",
    "sac_gsde",
    "tqc",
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
    - ``mrf_n0_rs``: that MRF with n = 0 on the summed reward, on any env (Box too): ``sac_rs`` inside MRF.
    - ``sac_long``: as ``sac`` with ``gamma`` 0.999 (``LONG_HORIZON_GAMMA``), the control of ``mrf_transfer_eval_long``.
    - ``sac_novelty``: as ``sac`` with the novelty term of ``mrf.yml``'s entry summed into the reward
      (``novelty_bonus_wrappers``; Hungry-Thirsty and the paper's Mountain Car).
    - ``mrf``: ``mrf.yml`` with ``reg_coef 0`` (the paper's basic MRF), raw-Q fusion.
    - ``mrf_reg``: ``mrf.yml``'s ``reg_coef`` (MRF's default 1.0 where the entry sets none), raw-Q fusion.
    - ``mrf_reg_adv``: as ``mrf_reg`` with ``fusion: advantage`` (docs/mrf.md, "A known weakness").
    - ``mrf_reg_kl1``: as ``mrf_reg`` with ``kl_coef: 1``, the paper's Eq. 8, where ``paper_form_hyperparams`` sets
      another.
      These four run the paper's form (``PAPER_FORM``) with the env's ``paper_form_hyperparams``.
    - ``mrf_paper``, ``mrf_guided``, ``mrf_scheduled``, ``mrf_transfer``, ...: ``mrf.yml``'s entry with
      ``kl_coef: 1`` and the transfer options of ``TRANSFER_METHODS``; ``mrf_transfer_eval`` is MRF's default, and
      ``mrf_transfer_eval_long`` that with ``target_gamma`` 0.999, ``mrf_transfer_eval_long_margin`` that with
      ``guide_margin`` 0.1.
    - ``mrf_transfer_eval_2q`` (Hopper): ``mrf_transfer_eval`` with SAC's 2 critics per component in place of
      the entry's EDAC ensemble of 5 and its diversity term.
    - ``mrf_transfer_eval_summed`` (Lunar Lander's suite; defined on every env whose entry emits terms):
      ``mrf_transfer_eval`` with ``SummedShapingTerm`` after the entry's wrappers, the sum of its terms as one more;
      ``mrf_transfer_eval_summed_only`` with the sum as the only term, and its variants in ``SUMMED_METHODS`` with
      one option more each (``_avg``, ``_acting``, ``_64``; ``_twice``: that at [64, 64] with a second copy of the sum).
    - ``mrf_5`` (Hungry-Thirsty, Sec. 4.2): ``mrf.yml``'s entry in the paper's form with the paper's MRF_5
      shaping list (``EnvSetup.component_lists``). The paper's MRF_7 is ``mrf_reg_adv``.
    - ``dqn``: SB3's DQN, ``hyperparams/dqn_original.yml`` (discrete envs).
    - ``sac_gsde``: the zoo's tuned SAC with gSDE, ``hyperparams/sac_gsde.yml`` (Mountain Car).
    - ``tqc``: sb3-contrib's TQC on ``r_o`` with the zoo's tuned entry of the underlying task,
      ``hyperparams/tqc_original.yml`` (Box envs).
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
        "sb3_mrf.callbacks.BenchmarkDiagnosticsCallback": {
            "log_path": os.path.join(folder, "diagnostics.npz"),
            "eval_freq": setup.eval_freq[budget],
            "n_eval_episodes": setup.eval_episodes,
        }
    }
    sac_confs = {
        "sac": "sac_original.yml",
        "sac_rs": "sac_shaping.yml",
        "sac_pbrs": "sac_potential.yml",
        NOVELTY_METHOD: "sac_original.yml",
        SAC_LONG_HORIZON_METHOD: "sac_original.yml",
    }
    if method in sac_confs and not setup.discrete:
        spec.algo, spec.conf = "sac", config_path(sac_confs[method])
        if method == NOVELTY_METHOD:
            spec.hyperparams = {"env_wrapper": novelty_bonus_wrappers(env_id)}
    elif method in sac_confs or method == MRF_SUMMED_SAC_METHOD:
        wrappers: list[Any] = []
        if method in ("sac_rs", MRF_SUMMED_SAC_METHOD):
            wrappers.append("sb3_mrf.wrappers.SummedShapingWrapper")
        elif method == NOVELTY_METHOD:
            wrappers += novelty_bonus_wrappers(env_id)
        elif method == "sac_pbrs":
            if setup.potential is None:
                raise ValueError(f"sac_pbrs is not defined on {env_id}: it has no state potential")
            gamma = read_zoo_entry(spec.conf, env_id).get("gamma", 0.99)
            wrappers.append({"sb3_mrf.shaping_sets.PotentialShaping": {"potential": setup.potential, "gamma": gamma}})
        wrappers.append("sb3_mrf.wrappers.EmptyShapingWrapper")
        # n = 0 with nothing added: the yml's f = 0 auxiliary would make it MRF with m = 1, not SAC
        # target_gamma None: with n = 0, Q_o is the one critic, and an entry's target_gamma would be SAC's gamma
        spec.hyperparams = {
            "env_wrapper": wrappers,
            "callback": [diagnostics],
            "original_reward_auxiliary": False,
            "target_gamma": None,
        }
        if method == MRF_SUMMED_SAC_METHOD and not setup.discrete:
            summed_sac = read_zoo_entry(config_path(sac_confs["sac_rs"]), env_id)
            spec.hyperparams["policy_kwargs"] = summed_sac["policy_kwargs"]
    elif method in (*MRF_METHODS, PAPER_BOUND_METHOD):
        entry = read_zoo_entry(spec.conf, env_id)
        reg_coef = 0.0 if method == "mrf" else float(entry.get("reg_coef", 1.0))
        fusion = "advantage" if method == "mrf_reg_adv" else "q"
        spec.hyperparams = {"reg_coef": reg_coef, "fusion": fusion, "callback": [diagnostics]}
        spec.hyperparams.update({**TRANSFER_METHODS["mrf_paper"], **setup.paper_form_hyperparams})
        if method == PAPER_BOUND_METHOD:
            spec.hyperparams["kl_coef"] = 1.0
    elif method in TRANSFER_METHODS:
        spec.hyperparams = {**TRANSFER_METHODS[method], "kl_coef": 1.0, "callback": [diagnostics]}
    elif method == TWO_CRITICS_METHOD:
        if method not in setup.methods:
            raise ValueError(f"{method} is Hopper's ensemble ablation (HopperShaped-v5), not defined on {env_id}")
        recommended = TRANSFER_METHODS["mrf_transfer_eval"]
        spec.hyperparams = {**recommended, **TWO_CRITICS_HYPERPARAMS, "kl_coef": 1.0, "callback": [diagnostics]}
    elif method in SUMMED_METHODS:
        options = dict(SUMMED_METHODS[method])
        summed = [{SUMMED_TERM_WRAPPER: {"keep_terms": options.pop("keep_terms")}}]
        if options.pop("second_copy", False):
            # the sum of the one summed term, appended: the same reward again
            summed.append({SUMMED_TERM_WRAPPER: {"name": "summed_2"}})
        # the sum of the env's own terms, not of a sum the entry ships (Lunar Lander's)
        term_wrappers = [wrapper for wrapper in entry_wrappers(env_id) if wrapper_name(wrapper) != SUMMED_TERM_WRAPPER]
        spec.hyperparams = {
            **TRANSFER_METHODS["mrf_transfer_eval"],
            # measured with Q_o at gamma, before Lunar Lander's entry set target_gamma
            "target_gamma": None,
            **options,
            "kl_coef": 1.0,
            "callback": [diagnostics],
            "env_wrapper": [*term_wrappers, *summed],
        }
    elif method in setup.component_lists:
        spec.hyperparams = {"env_kwargs": setup.component_lists[method], "callback": [diagnostics]}
        spec.hyperparams.update({**TRANSFER_METHODS["mrf_paper"], **setup.paper_form_hyperparams})
    elif method in HUNGRY_THIRSTY_LISTS:
        raise ValueError(f"{method} is one of Hungry-Thirsty's shaping lists (Sec. 4.2), not defined on {env_id}")
    elif method == "dqn":
        if not setup.discrete:
            raise ValueError(f"dqn needs Discrete actions, {env_id} has Box actions")
        spec.algo, spec.conf = "dqn", config_path("dqn_original.yml")
    elif method == "sac_gsde":
        spec.algo, spec.conf = "sac", config_path("sac_gsde.yml")
    elif method == "tqc":
        if setup.discrete:
            raise ValueError(f"tqc needs Box actions, {env_id} has Discrete actions")
        spec.algo, spec.conf = "tqc", config_path("tqc_original.yml")
    else:
        raise ValueError(f"unknown method {method!r}, expected one of {ALL_METHODS}")
    if method == SAC_LONG_HORIZON_METHOD:
        spec.hyperparams["gamma"] = LONG_HORIZON_GAMMA
    if setup.dense_return:
        dense = {
            "sb3_mrf.callbacks.DenseReturnCallback": {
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


def novelty_bonus_wrappers(env_id: str) -> list[Any]:
    """
    The ``env_wrapper`` list of ``sac_novelty``: the env's shaping dropped, then the novelty term of its ``mrf.yml``
    entry added and summed into the reward. The zoo's ``Monitor`` sits below, so evaluations still score ``r_o``.
    """
    novelty = [wrapper for wrapper in entry_wrappers(env_id) if wrapper_name(wrapper) == NOVELTY_WRAPPER]
    if not novelty:
        raise ValueError(f"{NOVELTY_METHOD} adds the novelty term of mrf.yml's entry, and {env_id}'s adds none")
    return ["sb3_mrf.wrappers.EmptyShapingWrapper", *novelty, "sb3_mrf.wrappers.SummedShapingWrapper"]


def entry_wrappers(env_id: str) -> list[Any]:
    """The ``env_wrapper`` list of the env's ``mrf.yml`` entry (the zoo takes one wrapper or a list; none: empty)."""
    wrappers = read_zoo_entry(config_path("mrf.yml"), env_id).get("env_wrapper") or []
    return [wrappers] if isinstance(wrappers, str | dict) else list(wrappers)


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
