"""How the target policy inherits the auxiliary policies' skills, beyond the paper (docs/mrf.md, "Transfer").

Eq. 8 alone cannot transfer: with ``sum_i lambda_i q_i = Q_o`` its bound is SAC's objective on ``Q_o`` plus a gap
``E_{a ~ pi_o} KL(lambda || rho) >= 0`` that the lambda calculator drives to zero, and only ``pi_o`` acts. Three
mechanisms under which ``r_o``'s optimum stays the optimum fix this, each a field of ``TransferConfig``:

- critic-guided distillation (CUP, Zhang et al. 2022; the Q-filter of Nair et al. 2018): ``pi_o`` is pulled
  towards an auxiliary policy only where the target critic ``Q_o``, learned on ``r_o`` alone, rates that policy's
  action above ``pi_o``'s own, and the pull fades as the preference does (``guide_coef``);
- scheduled behaviour (SAC-X, Riedmiller et al. 2018): segments of each episode are acted by an auxiliary
  policy, so that what it can reach enters the shared replay buffer and ``Q_o`` learns its value (``behaviour``);
- the episode-return bound (self-imitation, Oh et al. 2018): ``Q_o``'s target is at least the return on ``r_o``
  that a stored episode collected from that step, so a goal that an auxiliary reached is valued at once
  (``episode_return_bound``);
- self-imitation's policy term (Oh et al. 2018): ``pi_o`` imitates the stored actions of episodes whose return on
  ``r_o`` from that step beats what ``Q_o`` expects of ``pi_o`` there, whichever policy acted them
  (``self_imitation_coef``).

Every one of them acts on the training stream alone: none plays an episode outside ``num_timesteps``.
"""

import dataclasses
import warnings
from typing import ClassVar, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.utils import LinearSchedule

# The relative preference of Q_o below which a state is not guided, nor an auxiliary "preferred" (critic_guidance):
# near-identical actions are not "better". A 10% margin did worse on 3 of 4 Lunar Lander seeds (docs/experiments.md).
GUIDE_MARGIN = 0.01


@dataclasses.dataclass(frozen=True)
class TransferConfig:
    """
    How ``pi_o`` learns from the auxiliary policies: MRF's ``transfer`` argument (docs/mrf.md, "Transfer").

    ``TransferConfig()`` is MRF's default, the same as ``TransferConfig.guided()`` and ``transfer="guided"``;
    ``TransferConfig.paper()`` (``transfer="paper"``) is the paper's Algorithm 1 with Eq. 8 as it is. A dict passed as
    ``transfer`` is ``TransferConfig(**dict)``, which is how a zoo yml entry sets it. With no auxiliary component
    (``n = 0``) nothing is transferred, whatever the config: MRF is then SAC.

    :param objective: what trains ``pi_o``: ``"sac"``, SAC's own loss on ``Q_o`` (Eq. 8 equals it up to a gap that
        lambda drives to zero; lambda, Eq. 5 and the fusion are then computed every ``diagnostic_interval`` gradient
        steps for the diagnostics and the shaping report alone), or ``"bound"``, Eq. 8 (the paper)
    :param guide_coef: the largest weight ``beta`` of the critic-guided pull ``beta(s) KL(pi_o || pi_g)`` towards the
        auxiliary policy ``g`` whose action ``Q_o`` rates highest, where it rates it above ``pi_o``'s own
        (``critic_guidance``); 0: no pull
    :param behaviour: which policies act during training: ``"scheduled"``, segments acted by an auxiliary policy
        (``BehaviourSchedule``), or ``"target"``, ``pi_o`` alone (the paper). ``predict`` always acts with ``pi_o``
    :param episode_return_bound: raise ``Q_o``'s Eq. 6 target to the discounted return on ``r_o`` that the stored
        episode collected from that step, where the episode ended at a terminal state (``MRF._episode_return_bound``)
    :param self_imitation_coef: the largest weight of self-imitation's pull of ``pi_o`` towards a stored action whose
        episode's return beats ``Q_o``'s value of ``pi_o``'s own action there (``self_imitation_weight``); 0: none.
        It reads the stored episodes' returns, so it needs ``episode_return_bound``
    :param auxiliary_at_mode: an auxiliary acts its segments at its policy's mode, not by sampling it, so that the
        replay holds what its policy can do (``pi_o`` explores, and every learner learns off-policy from the one
        buffer); False: it samples, as SAC-X's scheduled intentions do
    :param target_mode_share: under whole episodes, the share of ``pi_o``'s episodes that it acts at its mode, as
        ``predict`` does, instead of sampling: the replay then holds the states that ``predict``'s actions lead to,
        and ``Q_o`` learns what they are worth (``BehaviourSchedule``); 0: ``pi_o`` always samples
    :param segment_length: steps per segment that ``pi_o`` acts, under ``behaviour="scheduled"``
    :param auxiliary_segment_length: steps per segment that an auxiliary acts, from any segment's start; None: an
        auxiliary acts whole episodes from the env's reset, the auxiliaries taking turns (``BehaviourSchedule``)
    :param initial_share: the auxiliaries' share of the episodes (of the segments, where ``auxiliary_segment_length``
        is set) at the start of training
    :param final_share: their share after annealing
    :param anneal_fraction: the fraction of training over which the share anneals linearly
    :param greedy_fraction: where ``auxiliary_segment_length`` is set, the part of the auxiliaries' share given to
        the one that ``Q_o`` rates best
    :param diagnostic_interval: under ``objective="sac"``, the gradient steps between two computations of lambda,
        Eq. 5 and the fusion, which feed ``MRF.fusion_stats`` and the shaping report
    """

    objective: str = "sac"
    guide_coef: float = 10.0
    behaviour: str = "scheduled"
    episode_return_bound: bool = True
    self_imitation_coef: float = 1.0
    auxiliary_at_mode: bool = True
    target_mode_share: float = 0.25
    segment_length: int = 100
    auxiliary_segment_length: int | None = None
    initial_share: float = 0.5
    final_share: float = 0.1
    anneal_fraction: float = 0.5
    greedy_fraction: float = 0.5
    diagnostic_interval: int = 250

    OBJECTIVES: ClassVar[tuple[str, ...]] = ("sac", "bound")
    BEHAVIOURS: ClassVar[tuple[str, ...]] = ("scheduled", "target")
    PRESETS: ClassVar[tuple[str, ...]] = ("guided", "paper")

    def __post_init__(self) -> None:
        if self.objective not in self.OBJECTIVES:
            raise ValueError(
                f"objective must be one of {self.OBJECTIVES} ('sac' is SAC's own loss on Q_o, 'bound' the paper's "
                f"Eq. 8), got {self.objective!r}"
            )
        if self.behaviour not in self.BEHAVIOURS:
            raise ValueError(
                f"behaviour must be one of {self.BEHAVIOURS} ('target': pi_o acts alone), got {self.behaviour!r}"
            )
        if not (isinstance(self.guide_coef, int | float) and np.isfinite(self.guide_coef) and self.guide_coef >= 0):
            raise ValueError(f"guide_coef must be a finite number >= 0 (0: no guided pull), got {self.guide_coef!r}")
        for name in ("episode_return_bound", "auxiliary_at_mode"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        coef = self.self_imitation_coef
        if not (isinstance(coef, int | float) and np.isfinite(coef) and coef >= 0):
            raise ValueError(f"self_imitation_coef must be a finite number >= 0 (0: no self-imitation), got {coef!r}")
        if coef > 0 and not self.episode_return_bound:
            raise ValueError(
                "self_imitation_coef > 0 needs episode_return_bound=True: self-imitation reads the stored episodes' "
                "returns, which the bound records. Set episode_return_bound=True, or self_imitation_coef=0."
            )
        lengths = {"segment_length": self.segment_length, "auxiliary_segment_length": self.auxiliary_segment_length}
        for name, length in lengths.items():
            optional = name == "auxiliary_segment_length" and length is None  # None: to the episode's end
            if not (optional or (isinstance(length, int | np.integer) and length >= 1)):
                raise ValueError(f"{name} must be a whole number of steps >= 1, got {length!r}")
        for name in ("initial_share", "final_share"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(
                    f"{name} must lie in [0, 1), so that pi_o keeps a share of the acting; got {getattr(self, name)}"
                )
        if self.final_share > self.initial_share:
            raise ValueError(f"final_share ({self.final_share}) must not exceed initial_share ({self.initial_share})")
        if not 0.0 <= self.target_mode_share <= 1.0:
            share = self.target_mode_share
            raise ValueError(f"target_mode_share must lie in [0, 1] (0: pi_o always samples), got {share}")
        if not 0.0 < self.anneal_fraction <= 1.0:
            raise ValueError(f"anneal_fraction must lie in (0, 1], got {self.anneal_fraction}")
        if not 0.0 <= self.greedy_fraction <= 1.0:
            raise ValueError(f"greedy_fraction must lie in [0, 1], got {self.greedy_fraction}")
        if not (isinstance(self.diagnostic_interval, int | np.integer) and self.diagnostic_interval >= 1):
            raise ValueError(
                f"diagnostic_interval must be a whole number of gradient steps >= 1, got {self.diagnostic_interval!r}"
            )

    @classmethod
    def guided(cls, **overrides) -> "TransferConfig":
        """MRF's default: SAC's loss on ``Q_o``, the critic-guided pull, scheduled behaviour and the return bound."""
        return cls(**overrides)

    @classmethod
    def paper(cls, **overrides) -> "TransferConfig":
        """The paper's form: Eq. 8 trains ``pi_o``, which acts alone; nothing beyond the paper."""
        return cls(
            **{
                "objective": "bound",
                "guide_coef": 0.0,
                "behaviour": "target",
                "episode_return_bound": False,
                "self_imitation_coef": 0.0,
                "auxiliary_at_mode": False,
                "target_mode_share": 0.0,
                **overrides,
            }
        )

    @classmethod
    def from_argument(cls, transfer: "str | TransferConfig | dict") -> "TransferConfig":
        """MRF's ``transfer`` argument as a config: a preset's name, a config, or a dict of its fields."""
        if isinstance(transfer, cls):
            return transfer
        if isinstance(transfer, dict):
            unknown = sorted(set(transfer) - {field.name for field in dataclasses.fields(cls)})
            if unknown:
                raise ValueError(
                    f"transfer has no field(s) {unknown}: a dict passed as transfer holds TransferConfig fields, "
                    f"{[field.name for field in dataclasses.fields(cls)]}"
                )
            return cls(**transfer)
        if transfer in cls.PRESETS:
            return getattr(cls, transfer)()
        raise ValueError(
            f"transfer must be one of {cls.PRESETS} ('guided' is the default, 'paper' the paper's form), a "
            f"TransferConfig, or a dict of its fields; got {transfer!r}"
        )

    @property
    def guided_pull(self) -> bool:
        """Whether ``pi_o`` is pulled towards the auxiliary that ``Q_o`` rates best."""
        return self.guide_coef > 0

    @property
    def self_imitates(self) -> bool:
        """Whether ``pi_o`` imitates stored actions whose episodes did better than ``Q_o`` expects of it."""
        return self.self_imitation_coef > 0

    @property
    def scheduled(self) -> bool:
        """Whether auxiliary policies act segments of the training episodes."""
        return self.behaviour == "scheduled"


# Options that models saved before TransferConfig stored one by one, and that measurement retired (docs/experiments.md
# names the commit, e3d1702, that still has them), each with the value under which it changed nothing.
RETIRED_OPTIONS = {
    "target_bootstrap": "own",
    "target_gamma": None,
    "reg_norm": "squared",
    "guide_margin": GUIDE_MARGIN,
    "guide_eval_freq": 0,
    "guide_eval_memory": 0.0,
}
# Saved attributes of those models that belong to no option any more.
RETIRED_ATTRIBUTES = ("guide_eval_by_default", "guide_eval_episodes", "guide_eval_env", "evaluated_guide")


def transfer_from_saved_options(attributes: dict) -> TransferConfig:
    """
    The ``TransferConfig`` of a model saved before it existed (sb3-mrf at e3d1702 and earlier), whose ``transfer``
    was ``"guided"`` or ``"paper"`` and whose transfer options were attributes of their own. Those attributes are
    removed from ``attributes`` (a loaded model's ``__dict__``); a retired option that was set away from its neutral
    value is named in a warning, since the loaded model now trains without it.
    """
    preset = attributes.pop("transfer")
    fields = {
        "objective": attributes.pop("target_objective", None),
        "behaviour": attributes.pop("behaviour", None),
        "episode_return_bound": attributes.pop("episode_return_bound", None),
        "diagnostic_interval": attributes.pop("diagnostic_interval", None),
        "guide_coef": attributes.pop("guide_coef", None),
    }
    if preset == "paper":  # under the old "paper" preset nothing was guided, whatever guide_coef said
        fields["guide_coef"] = 0.0
    schedule = dict(attributes.pop("behaviour_kwargs", None) or {})
    preferred_share = schedule.pop("preferred_share", 0.0)
    for name in ("preference_margin", "discount"):  # set by MRF from guide_margin and gamma, not by the user
        schedule.pop(name, None)
    retired = {name: attributes.pop(name, neutral) for name, neutral in RETIRED_OPTIONS.items()}
    for name in RETIRED_ATTRIBUTES:
        attributes.pop(name, None)
    dropped = [f"{name}={value!r}" for name, value in retired.items() if value != RETIRED_OPTIONS[name]]
    if preferred_share:
        dropped.append(f"behaviour_kwargs['preferred_share']={preferred_share!r}")
    if dropped:
        warnings.warn(
            f"This model was saved with options that sb3-mrf no longer has: {', '.join(dropped)}. Its policies load "
            "as saved and predict as before; further training goes on without those options. To reproduce the "
            "original run, use sb3-mrf at commit e3d1702 (docs/experiments.md).",
            stacklevel=4,
        )
    chosen = {name: value for name, value in {**fields, **schedule}.items() if value is not None}
    return dataclasses.replace(TransferConfig.from_argument(preset), **chosen)


class Guidance(NamedTuple):
    """Per state: the guide's index among the auxiliaries, its weight ``beta(s)``, and which are preferred."""

    guide: th.Tensor  # [B], long
    weight: th.Tensor  # [B], 0 where pi_o is not guided
    preferred: th.Tensor  # [m, B], float: Q_o prefers auxiliary i's action to pi_o's by more than the margin


def relative_preference(ratings: th.Tensor) -> th.Tensor:
    """
    ``p_i(s) = (Q_o(s, a_i) - Q_o(s, a_o)) / mean |Q_o(s, a_o)|``: how much ``Q_o`` prefers each auxiliary's action to
    ``pi_o``'s, relative to the batch's mean ``|Q_o|``, so that one margin and one ``coef`` serve any reward scale.

    :param ratings: ``Q_o(s, a_c)`` for every component ``c``, auxiliaries first and ``pi_o`` last ``[C, B]``; detached
    :return: ``[m, B]``
    """
    own = ratings[-1]  # [B]
    return (ratings[:-1] - own) / own.abs().mean().clamp(min=1e-6)


def preferred_auxiliaries(ratings: th.Tensor, margin: float = GUIDE_MARGIN) -> th.Tensor:
    """Where ``Q_o`` prefers each auxiliary's action to ``pi_o``'s by more than ``margin``, relative ``[m, B]``."""
    return relative_preference(ratings) > margin


def critic_guidance(ratings: th.Tensor, coef: float, margin: float = GUIDE_MARGIN) -> Guidance:
    """
    The guide and its weight, from the target critic's rating of every component's action.

    The guide is ``g(s) = argmax_i Q_o(s, a_i)`` over the auxiliaries, and with ``p(s)`` its ``relative_preference``
    over ``pi_o``, ``beta(s) = coef * clip((p(s) - margin) / margin, 0, 1)``. ``beta`` is 0 up to the margin
    (near-identical actions are not "better"), grows with the preference to ``coef`` at twice the margin, and falls
    back to 0 as ``pi_o`` catches up: at ``Q_o``'s optimum nothing pulls. (A first design,
    ``coef * clip(p - margin, 0, 1)``, reached ``coef`` only at a preference of the whole mean ``|Q_o|``, so it
    barely pulled: on Mountain Car, with a goal worth +100, ``pi_o`` stayed below 0 at 20k steps on the two seeds
    tried.)

    :param ratings: ``Q_o(s, a_c)`` for every component ``c`` at ``pi_c``'s mode, auxiliaries first and ``pi_o``
        last ``[C, B]``; detached
    :param coef: the largest weight ``beta``
    :param margin: the relative preference below which a state is not guided
    """
    preference = relative_preference(ratings)  # [m, B]
    best_preference, guide = preference.max(dim=0)  # [B], [B]
    return Guidance(guide, guide_weight(best_preference, coef, margin), (preference > margin).to(ratings.dtype))


def guidance_diagnostics(guidance: Guidance, n_auxiliary: int) -> dict[str, th.Tensor]:
    """
    What the guide did over a batch: ``guided_fraction``, the share of states pulled towards a guide;
    ``guide_share`` ``[m]``, each auxiliary's share of those; ``preferred`` ``[m]``, the share of states where
    ``Q_o`` prefers each auxiliary's action to ``pi_o``'s.
    """
    guided = (guidance.weight > 0).to(guidance.weight.dtype)  # [B]
    guided_per_aux = th.zeros(n_auxiliary, device=guided.device).index_add_(0, guidance.guide, guided)  # [m]
    return {
        "guided_fraction": guided.mean(),
        "guide_share": guided_per_aux / guided.sum().clamp(min=1.0),
        "preferred": guidance.preferred.mean(dim=1),
    }


def guide_weight(preference: th.Tensor, coef: float, margin: float) -> th.Tensor:
    """``beta = coef * clip((p - margin) / margin, 0, 1)``: 0 up to the margin, ``coef`` from twice the margin."""
    return coef * ((preference - margin) / max(margin, 1e-6)).clamp(0.0, 1.0)


def self_imitation_weight(
    episode_returns: th.Tensor, own_values: th.Tensor, coef: float, margin: float = GUIDE_MARGIN
) -> th.Tensor:
    """
    Self-imitation's weight of each stored action (Oh et al. 2018, their ``(R - V(s))_+``), on the guide's scale:
    with ``p(s) = (G - Q_o(s, a_o)) / mean |Q_o(s, a_o)|``, ``beta(s) = guide_weight(p(s), coef, margin)``, and 0
    where the episode's return ``G`` is not known (NaN: still running, or truncated).

    ``G`` is what the stored episode collected on ``r_o`` from ``(s, a)`` on, whichever policy acted it; where it
    beats ``Q_o``'s value of ``pi_o``'s own action, the stored action did better than ``pi_o`` is expected to. That
    needs no preference of ``Q_o`` for an auxiliary's action, which the guide waits for: on the generated tasks the
    guide almost never pulled (docs/mrf.md, "Transfer").

    :param episode_returns: ``G`` ``[B]``
    :param own_values: ``Q_o(s, a_o)`` at ``pi_o``'s mode ``[B]``, detached
    """
    preference = (episode_returns - own_values) / own_values.abs().mean().clamp(min=1e-6)
    return th.where(th.isnan(episode_returns), 0.0, guide_weight(th.nan_to_num(preference, nan=0.0), coef, margin))


def self_imitation_loss(stored_log_likelihood: th.Tensor, weight: th.Tensor) -> th.Tensor:
    """
    ``-sum_s beta(s) log pi_o(a|s) / #{s: beta(s) > 0}`` over the stored actions ``a`` (``self_imitation_weight``):
    the mean over the states imitated, not over the batch. Early on the steps of episodes that reached the goal are
    a few percent of the replay, and a mean over the batch shrinks their pull by that share; SIL (Oh et al. 2018)
    samples them from a buffer of their own for the same reason. On the generated tasks' Box family the mean over the
    batch changed no first goal of ``pi_o`` on the 4 tasks tried (docs/mrf.md, "Transfer").
    """
    return -(weight * stored_log_likelihood).sum() / (weight > 0).sum().clamp(min=1)


def guided_distillation_loss(kl_to_aux: th.Tensor, guidance: Guidance) -> th.Tensor:
    """
    The guide's pull on ``pi_o``: ``E_s [beta(s) KL(pi_o(.|s) || pi_g(.|s))]``, added to Eq. 8.

    :param kl_to_aux: ``KL(pi_o || pi_i)`` for every auxiliary ``[m, B]``, differentiable in ``pi_o``
    """
    kl_to_guide = kl_to_aux.gather(0, guidance.guide.unsqueeze(0)).squeeze(0)  # [B]
    return (guidance.weight * kl_to_guide).mean()


class BehaviourSchedule:
    """
    Which policy acts in each sub-env: ``pi_o`` or an auxiliary policy, chosen afresh every segment.

    A segment is ``segment_length`` steps when ``pi_o`` acts it. The auxiliaries' segments take one of two forms
    (``TransferConfig.auxiliary_segment_length``):

    - **Whole episodes** (None, the default). At an episode's start the auxiliaries together get the share
      ``auxiliary_share(progress)``, annealed linearly from ``initial_share`` to ``final_share`` over the first
      ``anneal_fraction`` of training, and take turns in it; the auxiliary whose turn it is acts from the env's
      reset to the episode's end, and ``pi_o`` acts the other episodes. An auxiliary that reaches the goal when
      evaluated from the start state then stores that path in the replay. Where auxiliaries took over mid-episode,
      and the one that ``Q_o`` rated best at the takeover state got half their share, 8 of 40 generated tasks' runs
      had an auxiliary reach the goal in evaluation while it stored no goal in training, having acted 0.5-6.3% of
      the steps; ``pi_o`` never followed on those (docs/results.md).
    - **Segments of ``auxiliary_segment_length`` steps**, or the rest of the episode if it ends first, from any
      segment's start. Where the task's reward needs two skills in turn, short segments compose them: on
      Hungry-Thirsty (drink, then walk to the food and eat) 20 steps, for ``pi_o`` too. At a segment's start the
      auxiliaries get the annealed share, of which ``greedy_fraction`` goes to the auxiliary whose action the target
      critic rates highest at the segment's start state and the rest is uniform over the auxiliaries. ``pi_o`` is
      left out of the rating: while ``Q_o`` cannot tell the policies apart its argmax is noise, and giving that noise
      to ``pi_o`` starves the auxiliaries.

    Under whole episodes, ``pi_o`` acts ``target_mode_share`` of its episodes at its mode, drawn at each episode's
    start. Its sampled acting can reach a goal tens of times while its mode, which ``predict`` acts, ends at the loss:
    on a generated task ``Q_o`` rated standing at a wall beside the goal above the step into it, on states that only
    the mode visited and the replay never held (docs/mrf.md, "Where the transfer still misses").

    In a sparse task a goal needs one policy's steps in a row: on Mountain Car, with auxiliary segments of 100
    steps, one seed failed with both auxiliary policies at 93 on ``r_o``.

    :param n_envs: sub-envs
    :param n_auxiliary: ``m``
    :param config: the segments' lengths and shares
    :param discount: the discount of the segments' returns in ``advantages`` (MRF passes its ``gamma``)
    :param seed: seed of the schedule's own random generator
    """

    def __init__(
        self, n_envs: int, n_auxiliary: int, config: TransferConfig, discount: float = 0.99, seed: int | None = None
    ):
        if not 0.0 <= discount <= 1.0:
            raise ValueError(f"discount must lie in [0, 1], got {discount}")
        self.n_auxiliary = n_auxiliary
        self.segment_length, self.auxiliary_segment_length = config.segment_length, config.auxiliary_segment_length
        self.initial_share, self.final_share = config.initial_share, config.final_share
        self.anneal_fraction, self.greedy_fraction = config.anneal_fraction, config.greedy_fraction
        self.target_mode_share = config.target_mode_share
        self.next_turn = 0  # under whole episodes: the auxiliary whose turn is next
        self.rng = np.random.default_rng(seed)
        self.advantages = SegmentAdvantages(n_auxiliary + 1, discount)
        self.term_rates = SegmentTermRates(n_auxiliary + 1)
        self.successes = Successes(n_auxiliary + 1)
        self.start_segments(n_envs)
        self.acting_steps = np.zeros(n_auxiliary + 1, dtype=np.int64)  # per component, since training started
        self._acting_steps_at_last_pop = np.zeros(n_auxiliary + 1, dtype=np.int64)

    @property
    def n_envs(self) -> int:
        return len(self.acting)

    @property
    def whole_episodes(self) -> bool:
        """Whether auxiliaries act whole episodes from the reset, in turns (``auxiliary_segment_length=None``)."""
        return self.auxiliary_segment_length is None

    def start_segments(self, n_envs: int) -> None:
        """Every sub-env (of ``n_envs``) starts a new segment at its next step, acted by ``pi_o`` until chosen."""
        self.acting = np.full(n_envs, self.n_auxiliary)  # the component acting in each sub-env; pi_o is index m
        self.target_at_mode = np.zeros(n_envs, dtype=bool)  # whether pi_o acts the running episode at its mode
        self.steps_left = np.zeros(n_envs, dtype=np.int64)  # 0: a new segment starts at the next step
        self.at_episode_start = np.ones(n_envs, dtype=bool)  # the env was just reset
        self.advantages.start_envs(n_envs)
        self.term_rates.start_envs(n_envs)

    def auxiliary_share(self, progress_remaining: float) -> float:
        """The auxiliaries' share of the segments that start now (SB3's ``progress_remaining``: 1 to 0)."""
        return float(LinearSchedule(self.initial_share, self.final_share, self.anneal_fraction)(progress_remaining))

    def choice_probabilities(self, ratings: np.ndarray, progress_remaining: float) -> np.ndarray:
        """
        Each component's probability of acting the next segment.

        :param ratings: the target critic's rating of every component's action at each start state, ``pi_o`` last
            ``[C, E]``
        :return: ``[E, C]``, ``pi_o`` last, rows summing to 1
        """
        n_starts = ratings.shape[1]
        best_auxiliary = ratings[:-1].argmax(axis=0)  # [E]
        share = self.auxiliary_share(progress_remaining)
        probabilities = np.zeros((n_starts, self.n_auxiliary + 1))
        probabilities[:, -1] = 1.0 - share
        probabilities[:, :-1] += share * (1.0 - self.greedy_fraction) / self.n_auxiliary
        probabilities[np.arange(n_starts), best_auxiliary] += share * self.greedy_fraction
        return probabilities

    def segment_starts(self) -> np.ndarray:
        """The sub-envs whose next step starts a segment."""
        return np.flatnonzero(self.steps_left == 0)

    def choose(self, envs: np.ndarray, ratings: np.ndarray, progress_remaining: float) -> None:
        """Draw the acting component of each sub-env in ``envs`` from ``choice_probabilities``."""
        self.advantages.close(envs, self.acting[envs], end_values=ratings[-1])
        self.advantages.open(envs, start_values=ratings[-1])
        self.term_rates.close(envs, self.acting[envs])
        self.term_rates.open(envs)
        if self.whole_episodes:
            self.acting[envs] = self.take_turns(envs, progress_remaining)
        else:
            probabilities = self.choice_probabilities(ratings, progress_remaining)  # [E, C]
            draws = self.rng.random((len(envs), 1))
            self.acting[envs] = (draws > probabilities.cumsum(axis=1)).sum(axis=1).clip(max=self.n_auxiliary)
        chosen = self.acting[envs]
        # An auxiliary acting to the episode's end gets more steps than any episode has: `record_step` ends it.
        auxiliary_steps = self.auxiliary_segment_length or np.iinfo(np.int64).max
        self.steps_left[envs] = np.where(chosen == self.n_auxiliary, self.segment_length, auxiliary_steps)

    def take_turns(self, envs: np.ndarray, progress_remaining: float) -> np.ndarray:
        """
        Under whole episodes, the component that acts the segment starting in each sub-env of ``envs``: at an
        episode's start the next auxiliary in turn with probability ``auxiliary_share``, ``pi_o`` otherwise, which
        then acts the episode at its mode with probability ``target_mode_share``.
        """
        chosen = np.full(len(envs), self.n_auxiliary)
        starting = self.at_episode_start[envs]
        to_auxiliary = starting & (self.rng.random(len(envs)) < self.auxiliary_share(progress_remaining))
        if self.target_mode_share > 0:  # no draw at 0: the schedule's draws are then those of the runs before it
            self.target_at_mode[envs[starting]] = self.rng.random(starting.sum()) < self.target_mode_share
        turns = self.next_turn + np.arange(to_auxiliary.sum())
        chosen[to_auxiliary] = turns % self.n_auxiliary
        self.next_turn = int((self.next_turn + len(turns)) % self.n_auxiliary)
        return chosen

    def acting_at_mode(self, auxiliary_at_mode: bool) -> np.ndarray:
        """
        Whether the component acting in each sub-env acts at its mode: an auxiliary where ``auxiliary_at_mode``
        (``TransferConfig``), ``pi_o`` in the episodes drawn for it.
        """
        is_target = self.acting == self.n_auxiliary
        return np.where(is_target, self.target_at_mode, auxiliary_at_mode)

    def observe_episode_ends(self, dones: np.ndarray) -> None:
        """Which sub-envs' episodes ended at this step, so that their next step is an episode's start."""
        self.at_episode_start = np.array(dones, dtype=bool)

    def __setstate__(self, state: dict) -> None:
        # A schedule pickled before it counted successes (e3d1702 and earlier), or the terms' rates (410560e and
        # earlier), starts counting them on load; one pickled before whole episodes (58429f9 and earlier) takes
        # them up where it had auxiliaries act to the episode's end, from the next episode's start.
        state.setdefault("next_turn", 0)
        # pickled before pi_o acted episodes at its mode (the model's config reads the field's default: so does this)
        state.setdefault("target_mode_share", TransferConfig.target_mode_share)
        state.setdefault("target_at_mode", np.zeros(len(state["acting"]), dtype=bool))
        state.setdefault("at_episode_start", np.zeros(len(state["acting"]), dtype=bool))
        state.setdefault("successes", Successes(len(state["acting_steps"])))
        if "term_rates" not in state:
            state["term_rates"] = SegmentTermRates(len(state["acting_steps"]))
            state["term_rates"].start_envs(len(state["acting"]))  # no segment open: the running ones count not
        self.__dict__.update(state)

    def record_step(
        self,
        rewards: np.ndarray,
        dones: np.ndarray,
        succeeded: np.ndarray | None = None,
        num_timesteps: int = 0,
        shaping_rewards: np.ndarray | None = None,
    ) -> None:
        """
        Count one step of every sub-env, with its reward ``r_o``; an episode's end also ends its segment.

        :param succeeded: which sub-envs' episodes ended at a terminal state with ``r_o > 0`` at this step
        :param num_timesteps: the step count at this step, for each component's first success
        :param shaping_rewards: the step's shaping rewards ``[n_envs, n]``, for ``term_rates`` (None: not recorded)
        """
        if succeeded is not None:
            self.successes.record(self.acting[succeeded], num_timesteps)
        np.add.at(self.acting_steps, self.acting, 1)
        self.advantages.add_rewards(rewards)
        if shaping_rewards is not None:
            self.term_rates.add(shaping_rewards)
        ended = np.flatnonzero(dones)
        self.advantages.close(ended, self.acting[ended], end_values=np.zeros(len(ended)))
        self.term_rates.close(ended, self.acting[ended])
        self.steps_left = np.where(dones, 0, self.steps_left - 1)

    def acting_shares(self) -> np.ndarray:
        """Each component's share of all acting steps so far ``[C]`` (zeros before the first)."""
        return shares_of(self.acting_steps)

    def pop_recent_shares(self) -> np.ndarray:
        """Each component's share of the acting steps since the last call ``[C]`` (zeros if none)."""
        recent = self.acting_steps - self._acting_steps_at_last_pop
        self._acting_steps_at_last_pop = self.acting_steps.copy()
        return shares_of(recent)


class SegmentAdvantages:
    """
    What each component's acting earned on ``r_o`` beyond what ``Q_o`` expected of ``pi_o``, segment by segment.

    A segment's advantage is its discounted return of ``r_o`` minus ``Q_o(s_0, a_o)`` at its first state, where the
    return runs to the episode's end, or to the next segment's first state ``s'`` and adds
    ``gamma^k Q_o(s', a_o)`` there. Measured on real returns, with the critic's value of that time, it shows what
    a policy's acting taught: an auxiliary whose segments reach a goal that ``pi_o`` does not yet reach earns far
    more than ``Q_o`` expected then, even after ``pi_o`` has learnt it and no state prefers that auxiliary any more.
    ``pi_o``'s own segments are the control for the critic's bias (a truncated episode counts as ended).

    :param n_components: ``C``, ``pi_o`` last
    :param discount: ``gamma``
    """

    def __init__(self, n_components: int, discount: float):
        self.discount = discount
        # Per component, over every closed segment: count, sum and sum of squares of the advantages.
        self.count = np.zeros(n_components, dtype=np.int64)
        self.total = np.zeros(n_components)
        self.total_squares = np.zeros(n_components)
        self.start_envs(0)

    def start_envs(self, n_envs: int) -> None:
        """No segment is open in any of ``n_envs`` sub-envs: the running ones are dropped, their ends unknown."""
        self.start_value = np.full(n_envs, np.nan)  # Q_o(s_0, a_o) of each open segment; NaN: none open
        self.running_return = np.zeros(n_envs)
        self.running_discount = np.ones(n_envs)

    def open(self, envs: np.ndarray, start_values: np.ndarray) -> None:
        """A segment starts in each sub-env of ``envs``, where ``Q_o(s_0, a_o)`` is ``start_values``."""
        self.start_value[envs] = start_values
        self.running_return[envs] = 0.0
        self.running_discount[envs] = 1.0

    def add_rewards(self, rewards: np.ndarray) -> None:
        """One step's ``r_o`` in every sub-env ``[n_envs]``."""
        self.running_return += self.running_discount * rewards
        self.running_discount *= self.discount

    def close(self, envs: np.ndarray, components: np.ndarray, end_values: np.ndarray) -> None:
        """End the open segments in ``envs``, acted by ``components``, with ``Q_o(s', a_o)`` (0 at an episode's end)."""
        is_open = ~np.isnan(self.start_value[envs])
        envs, components, end_values = envs[is_open], components[is_open], end_values[is_open]
        advantage = self.running_return[envs] + self.running_discount[envs] * end_values - self.start_value[envs]
        np.add.at(self.count, components, 1)
        np.add.at(self.total, components, advantage)
        np.add.at(self.total_squares, components, advantage**2)
        self.start_value[envs] = np.nan

    def lead_over_target(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Each auxiliary's mean segment advantage minus ``pi_o``'s, and Welch's t statistic of that difference
        ``([m], [m])``: NaN where a component has fewer than 2 segments.
        """
        return lead_over_last(self.count, self.total, self.total_squares)


def lead_over_last(count: np.ndarray, total: np.ndarray, total_squares: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Each component's mean minus the last component's (``pi_o``'s), and Welch's t statistic of that difference, from
    per-component sample counts ``[C]`` and sums and sums of squares ``[C, ...]``: ``([C - 1, ...], [C - 1, ...])``,
    NaN where either side has fewer than 2 samples.
    """
    count = count.reshape(count.shape + (1,) * (total.ndim - 1))  # broadcast over the statistics' trailing axes
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
        # Clipped at 0: the sums' rounding can leave a constant component's variance a hair below it.
        variance = np.maximum((total_squares - count * mean**2) / (count - 1), 0.0)
        lead = mean[:-1] - mean[-1]
        standard_error = np.sqrt(variance[:-1] / count[:-1] + variance[-1] / count[-1])
        t_statistic = lead / standard_error
    enough = (count[:-1] >= 2) & (count[-1] >= 2)
    return np.where(enough, lead, np.nan), np.where(enough, t_statistic, np.nan)


class SegmentTermRates:
    """
    How much of each shaping term each component's acting earned per step, segment by segment: a segment's rate of
    term ``j`` is the mean of ``f_j`` over its steps, and its segments are ``SegmentAdvantages``'s.

    It tells an adverse term from noise where both policies fail on ``r_o``: an adverse or decoy term pays for a
    state that is not the goal, so its policy earns far more of it per step than ``pi_o``'s acting does, while a
    potential-based term pays along a path only what it takes back, and no policy can earn much more of it.

    :param n_components: ``C``, ``pi_o`` last; the statistics are sized by the first ``add`` (``n`` terms)
    """

    def __init__(self, n_components: int):
        self.count = np.zeros(n_components, dtype=np.int64)  # closed segments per component
        self.total: np.ndarray | None = None  # [C, n] sums of the segments' rates, and of their squares
        self.total_squares: np.ndarray | None = None
        self.start_envs(0)

    def start_envs(self, n_envs: int) -> None:
        """No segment is open in any of ``n_envs`` sub-envs: the running ones are dropped, their ends unknown."""
        self.is_open = np.zeros(n_envs, dtype=bool)
        self.running_total: np.ndarray | None = None  # [n_envs, n] of each open segment, sized by `add`
        self.running_steps = np.zeros(n_envs, dtype=np.int64)

    def open(self, envs: np.ndarray) -> None:
        """A segment starts in each sub-env of ``envs``."""
        self.is_open[envs] = True
        self.running_steps[envs] = 0
        if self.running_total is not None:
            self.running_total[envs] = 0.0

    def add(self, shaping_rewards: np.ndarray) -> None:
        """One step's shaping rewards ``f`` in every sub-env ``[n_envs, n]``."""
        if self.total is None:
            self.total = np.zeros((len(self.count), shaping_rewards.shape[1]))
            self.total_squares = np.zeros_like(self.total)
        if self.running_total is None:
            self.running_total = np.zeros((len(self.is_open), shaping_rewards.shape[1]))
        self.running_total += shaping_rewards
        self.running_steps += 1

    def close(self, envs: np.ndarray, components: np.ndarray) -> None:
        """End the open segments in ``envs``, acted by ``components``; a segment with no recorded step counts not."""
        counted = self.is_open[envs] & (self.running_steps[envs] > 0)
        if counted.any():
            rates = self.running_total[envs[counted]] / self.running_steps[envs[counted], None]  # [k, n]
            np.add.at(self.count, components[counted], 1)
            np.add.at(self.total, components[counted], rates)
            np.add.at(self.total_squares, components[counted], rates**2)
        self.is_open[envs] = False

    def own_term_lead(self) -> tuple[np.ndarray, np.ndarray]:
        """
        How much more of its own term ``f_i`` each auxiliary ``i``'s segments earned per step than ``pi_o``'s did, and
        Welch's t statistic of that difference ``([m], [m])``: NaN for an auxiliary without a term of its own (the
        extra ``f = 0`` learner), before any step, or under 2 segments on either side.
        """
        n_auxiliary = len(self.count) - 1
        lead, t_statistic = np.full(n_auxiliary, np.nan), np.full(n_auxiliary, np.nan)
        if self.total is not None:
            all_lead, all_t = lead_over_last(self.count, self.total, self.total_squares)  # [m, n]
            own = np.arange(min(n_auxiliary, self.total.shape[1]))  # auxiliary i learns r_o + f_i
            lead[own], t_statistic[own] = all_lead[own, own], all_t[own, own]
        return lead, t_statistic


class Successes:
    """
    Which component's acting ended episodes at the goal: terminal steps with ``r_o > 0``, counted per component.

    A term whose policy reached the goal before ``pi_o`` did put those transitions into the replay that ``pi_o``
    learns from: what the shaping report credits as teaching, even after ``pi_o`` has learnt it (``absorbed``).

    :param n_components: ``C``, ``pi_o`` last
    """

    def __init__(self, n_components: int):
        self.count = np.zeros(n_components, dtype=np.int64)  # since training started
        self.before_target = np.zeros(n_components, dtype=np.int64)  # up to the step of pi_o's first success
        self.first_step = np.full(n_components, np.nan)  # num_timesteps of each component's first success

    def record(self, components: np.ndarray, num_timesteps: int) -> None:
        """The components that acted the steps that just succeeded, one entry per success."""
        if np.isnan(self.first_step[-1]):
            np.add.at(self.before_target, components, 1)
        np.add.at(self.count, components, 1)
        first = np.isnan(self.first_step[components])
        self.first_step[components[first]] = num_timesteps

    def shares(self) -> np.ndarray:
        """Each component's share of all successes ``[C]``; NaN before the first (no evidence either way)."""
        total = self.count.sum()
        return self.count / total if total > 0 else np.full(len(self.count), np.nan)


def shares_of(counts: np.ndarray) -> np.ndarray:
    """``counts`` as fractions of their sum (zeros when the sum is 0)."""
    total = counts.sum()
    return counts / total if total > 0 else np.zeros(len(counts))
