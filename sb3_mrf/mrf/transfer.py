"""How the target policy inherits the auxiliary policies' skills, beyond the paper (docs/mrf.md, "Transfer").

Eq. 8 alone cannot transfer: with ``sum_i lambda_i q_i = Q_o`` its bound is SAC's objective on ``Q_o`` plus a gap
``E_{a ~ pi_o} KL(lambda || rho) >= 0`` that the lambda calculator drives to zero, and only ``pi_o`` acts. Two
mechanisms under which ``r_o``'s optimum stays the optimum fix this:

- critic-guided distillation (CUP, Zhang et al. 2022; the Q-filter of Nair et al. 2018): ``pi_o`` is pulled
  towards an auxiliary policy only where the target critic ``Q_o``, learned on ``r_o`` alone, rates that policy's
  action above ``pi_o``'s own, and the pull fades as the preference does; with ``EvaluatedGuide``, also on every
  state towards an auxiliary policy whose evaluated return on ``r_o`` beats ``pi_o``'s;
- scheduled behaviour (SAC-X, Riedmiller et al. 2018): segments of each episode are acted by an auxiliary
  policy, so that what it can reach enters the shared replay buffer and ``Q_o`` learns its value;
- and, in ``MRF._best_policy_bootstrap``, the target critic's bootstrap over the set of policies, so that ``Q_o``
  values what an auxiliary policy reaches, and not only what ``pi_o`` does from the next state on.
"""

from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.utils import LinearSchedule

TRANSFERS = ("paper", "guided")
# What each `transfer` sets where MRF's other transfer options are left at None: under "guided" the recommended set
# (docs/mrf.md, "Transfer"; an auxiliary acts to its episode's end by BehaviourSchedule's default), under "paper" the
# paper's Algorithm 1 with Eq. 8 as it is.
TRANSFER_DEFAULTS = {
    "guided": {
        "behaviour": "scheduled",
        "target_objective": "sac",
        "episode_return_bound": True,
        "guide_eval_freq": 1000,
    },
    "paper": {"behaviour": "target", "target_objective": "bound", "episode_return_bound": False, "guide_eval_freq": 0},
}
BEHAVIOURS = ("target", "scheduled")
TARGET_BOOTSTRAPS = ("own", "best")


class Guidance(NamedTuple):
    """Per state: the guide's index among the auxiliaries, its weight ``beta(s)``, and which are preferred."""

    guide: th.Tensor  # [B], long
    weight: th.Tensor  # [B], 0 where pi_o is not guided
    preferred: th.Tensor  # [m, B], float: Q_o prefers auxiliary i's action to pi_o's by more than the margin


def critic_guidance(ratings: th.Tensor, coef: float, margin: float) -> Guidance:
    """
    The guide and its weight, from the target critic's rating of every component's action.

    The guide is ``g(s) = argmax_i Q_o(s, a_i)`` over the auxiliaries. Its preference over ``pi_o`` is relative to
    the batch's mean ``|Q_o(s, a_o)|``, so that one ``coef`` and ``margin`` serve any reward scale:
    ``p(s) = (Q_o(s, a_g) - Q_o(s, a_o)) / mean |Q_o(s, a_o)|``, and
    ``beta(s) = coef * clip((p(s) - margin) / margin, 0, 1)``. ``beta`` is 0 up to the margin (near-identical actions
    are not "better"), grows with the preference to ``coef`` at twice the margin, and falls back to 0 as ``pi_o``
    catches up: at ``Q_o``'s optimum nothing pulls. (A first design, ``coef * clip(p - margin, 0, 1)``, reached
    ``coef`` only at a preference of the whole mean ``|Q_o|``, so it barely pulled: on Mountain Car, with a goal
    worth +100, ``pi_o`` stayed below 0 at 20k steps on the two seeds tried.)

    :param ratings: ``Q_o(s, a_c)`` for every component ``c``, auxiliaries first and ``pi_o`` last ``[C, B]``
        (Discrete: ``E_{a ~ pi_c} Q_o(s, a)``); detached
    :param coef: the largest weight ``beta``
    :param margin: the relative preference below which a state is not guided
    """
    own = ratings[-1]  # [B]
    scale = own.abs().mean().clamp(min=1e-6)
    preference = (ratings[:-1] - own) / scale  # [m, B]
    best_preference, guide = preference.max(dim=0)  # [B], [B]
    return Guidance(guide, guide_weight(best_preference, coef, margin), (preference > margin).to(ratings.dtype))


def guide_weight(preference: th.Tensor, coef: float, margin: float) -> th.Tensor:
    """``beta = coef * clip((p - margin) / margin, 0, 1)``: 0 up to the margin, ``coef`` from twice the margin."""
    return coef * ((preference - margin) / max(margin, 1e-6)).clamp(0.0, 1.0)


def guided_distillation_loss(kl_to_aux: th.Tensor, guidance: Guidance) -> th.Tensor:
    """
    The guide's pull on ``pi_o``: ``E_s [beta(s) KL(pi_o(.|s) || pi_g(.|s))]``, added to Eq. 8.

    :param kl_to_aux: ``KL(pi_o || pi_i)`` for every auxiliary ``[m, B]``, differentiable in ``pi_o``
    """
    kl_to_guide = kl_to_aux.gather(0, guidance.guide.unsqueeze(0)).squeeze(0)  # [B]
    return (guidance.weight * kl_to_guide).mean()


class EvaluatedGuide:
    """
    A guide for the whole policy, from periodic evaluations on ``r_o``: the auxiliary whose return beats ``pi_o``'s.

    ``critic_guidance`` rates one action at a time. Where one step changes little, ``Q_o`` rates every action of a
    state nearly alike, and cannot see what a whole policy does: on the paper's Mountain Car (``gamma`` 0.9999)
    ``Q_o`` rated both auxiliaries' actions within 0.5% of ``pi_o``'s at every state of their rollouts, under the 1%
    margin, while both auxiliary policies reached the goal (93.5 and 55.1 on ``r_o``) and ``pi_o`` idled at the
    bottom (-14.5). An evaluation compares the policies themselves. Where the best auxiliary's deterministic return
    on ``r_o`` beats ``pi_o``'s by more than ``margin``, relative to the larger of the two magnitudes, ``pi_o`` is
    pulled towards it on every state, with ``guide_weight``'s ramp, until an evaluation finds ``pi_o`` as good. At
    ``r_o``'s optimum no auxiliary's return beats ``pi_o``'s, so nothing pulls.

    With ``memory`` above 0 the lead is taken from each policy's exponential moving average of its evaluations,
    ``R_bar <- memory * R_bar + (1 - memory) * R`` (the first evaluation sets it), instead of the last evaluation
    alone. Where a policy reaches the goal on some episodes only, a few episodes' returns swing by more than the
    lead, and one evaluation that finds no lead halves the pull (docs/mrf.md, "Transfer"). The average also keeps the
    pull on for a few evaluations after ``pi_o`` first matches the guide, while ``Q_o`` learns what ``pi_o`` now does.

    :param n_auxiliary: ``m``
    :param eval_freq: environment steps between evaluations
    :param margin: the relative lead of an auxiliary's return over ``pi_o``'s below which nothing pulls
    :param decay: the factor of the last pull at each evaluation that finds no lead
    :param memory: the weight of the past in each policy's average evaluated return (0: the last evaluation alone)
    """

    def __init__(self, n_auxiliary: int, eval_freq: int, margin: float = 0.1, decay: float = 0.5, memory: float = 0.0):
        if not (isinstance(eval_freq, int | np.integer) and eval_freq >= 1):
            raise ValueError(f"eval_freq must be a whole number of steps >= 1, got {eval_freq!r}")
        if not 0.0 < margin < 1.0:
            raise ValueError(f"margin must lie in (0, 1), got {margin}")
        for name, value in (("decay", decay), ("memory", memory)):
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{name} must lie in [0, 1), got {value}")
        self.eval_freq, self.margin, self.decay, self.memory = int(eval_freq), margin, decay, memory
        self.next_evaluation = self.eval_freq
        self.guide, self.weight = 0, 0.0  # the auxiliary that pulls pi_o on every state, and its weight beta
        self.returns: np.ndarray | None = None  # every component's return at the last evaluation, pi_o last
        self.average_returns: np.ndarray | None = None  # their moving averages, which decide the lead
        self.evaluations = 0
        self.pulls = np.zeros(n_auxiliary, dtype=np.int64)  # per auxiliary, the evaluations that found it ahead

    def due(self, num_timesteps: int) -> bool:
        """Whether an evaluation is due at ``num_timesteps``."""
        return num_timesteps >= self.next_evaluation

    def update(self, returns: np.ndarray, coef: float, num_timesteps: int) -> None:
        """
        Take an evaluation's returns on ``r_o``, every component's, ``pi_o`` last ``[C]``, and schedule the next one.

        :param coef: the largest weight ``beta`` (MRF passes its ``guide_coef``)
        """
        self.returns = np.asarray(returns, dtype=np.float64)
        if self.average_returns is None:
            self.average_returns = self.returns.copy()
        else:
            self.average_returns = self.memory * self.average_returns + (1.0 - self.memory) * self.returns
        averages = self.average_returns
        own, best = averages[-1], int(np.argmax(averages[:-1]))
        preference = (averages[best] - own) / max(abs(averages[best]), abs(own), 1e-6)
        weight = float(guide_weight(th.tensor(preference), coef, self.margin))
        self.evaluations += 1
        if weight >= self.decay * self.weight:
            self.guide, self.weight = best, weight
            self.pulls[best] += weight > 0.0
        else:  # pi_o has caught up: the pull fades, so that Q_o learns what pi_o now does before SAC's loss moves it
            self.weight *= self.decay
        self.next_evaluation = num_timesteps + self.eval_freq

    def pull_shares(self) -> np.ndarray:
        """Each auxiliary's share of the evaluations so far that found it ahead of ``pi_o`` ``[m]`` (0 before any)."""
        return self.pulls / max(self.evaluations, 1)

    def overlay(self, guidance: Guidance) -> Guidance:
        """``guidance`` with this guide and weight on every state where it outweighs the critic's guide."""
        if self.weight == 0.0:
            return guidance
        outweighs = guidance.weight < self.weight  # [B]
        guide = th.where(outweighs, th.full_like(guidance.guide, self.guide), guidance.guide)
        weight = th.where(outweighs, th.full_like(guidance.weight, self.weight), guidance.weight)
        return Guidance(guide, weight, guidance.preferred)


class BehaviourSchedule:
    """
    Which policy acts in each sub-env: ``pi_o`` or an auxiliary policy, chosen afresh every segment.

    A segment is ``segment_length`` steps when ``pi_o`` acts it and ``auxiliary_segment_length`` when an auxiliary
    does, or the rest of an episode, by default an auxiliary's. At a segment's start the auxiliaries
    together get the share ``auxiliary_share(progress)``, annealed linearly from ``initial_share`` to
    ``final_share`` over the first ``anneal_fraction`` of training; ``pi_o`` keeps the rest, at least
    ``1 - initial_share``. Within the auxiliaries' share, ``greedy_fraction`` goes to the auxiliary whose action
    the target critic rates highest at the segment's start state, the rest is uniform over the auxiliaries. The
    rating does not need a policy to have been chosen before, and the uniform part keeps every auxiliary tried
    while ``Q_o`` has not yet seen the task's reward. ``pi_o`` is left out of the rating: while ``Q_o`` cannot
    tell the policies apart its argmax is noise, and giving that noise to ``pi_o`` starves the auxiliaries.

    Where ``Q_o`` does prefer the best-rated auxiliary's action to ``pi_o``'s, by more than ``preference_margin``
    relative to ``|Q_o(s, a_o)|``, the auxiliaries' share is at least ``preferred_share`` whatever the annealing:
    acting by the policy ``Q_o`` rates best is policy improvement on ``r_o``, and the share falls back to the
    annealed one as ``pi_o`` catches up. A skill an auxiliary learns late in the annealing then still reaches the
    buffer while ``pi_o`` lacks it.

    :param n_envs: sub-envs
    :param n_auxiliary: ``m``
    :param segment_length: steps per segment that ``pi_o`` acts
    :param auxiliary_segment_length: steps per segment that an auxiliary acts; None (default): to the episode's end.
        In a sparse task a goal needs one policy's steps in a row, and ``pi_o``'s segments still start every
        episode. On Mountain Car, with segments of 100 steps, one seed failed with both auxiliary policies at 93 on
        ``r_o``. Where the task's reward needs two skills in turn, short segments compose them: on Hungry-Thirsty
        (drink, then walk to the food and eat) 20 steps, for ``pi_o`` too (``docs/mrf.md``, "Transfer")
    :param initial_share: the auxiliaries' share at the start of training
    :param final_share: their share after annealing
    :param anneal_fraction: the fraction of training over which the share anneals
    :param greedy_fraction: the part of the auxiliaries' share given to the best-rated component
    :param preferred_share: the auxiliaries' least share at start states where ``Q_o`` prefers an auxiliary
        (0: the annealed share everywhere)
    :param preference_margin: the relative preference above which an auxiliary is preferred (MRF passes its
        ``guide_margin``)
    :param discount: the discount of the segments' returns in ``advantages`` (MRF passes its ``gamma``)
    :param seed: seed of the schedule's own random generator
    """

    def __init__(
        self,
        n_envs: int,
        n_auxiliary: int,
        segment_length: int = 100,
        auxiliary_segment_length: int | None = None,
        initial_share: float = 0.5,
        final_share: float = 0.1,
        anneal_fraction: float = 0.5,
        greedy_fraction: float = 0.5,
        preferred_share: float = 0.0,
        preference_margin: float = 0.01,
        discount: float = 0.99,
        seed: int | None = None,
    ):
        lengths = {"segment_length": segment_length, "auxiliary_segment_length": auxiliary_segment_length}
        for name, length in lengths.items():
            if length is not None and length < 1:
                raise ValueError(f"{name} must be at least 1 step, got {length}")
        shares = (("initial_share", initial_share), ("final_share", final_share), ("preferred_share", preferred_share))
        for name, value in shares:
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{name} must lie in [0, 1), so that pi_o keeps a share of the acting; got {value}")
        if final_share > initial_share:
            raise ValueError(f"final_share ({final_share}) must not exceed initial_share ({initial_share})")
        if not 0.0 < anneal_fraction <= 1.0:
            raise ValueError(f"anneal_fraction must lie in (0, 1], got {anneal_fraction}")
        if not 0.0 <= greedy_fraction <= 1.0:
            raise ValueError(f"greedy_fraction must lie in [0, 1], got {greedy_fraction}")
        if preference_margin < 0.0:
            raise ValueError(f"preference_margin must be at least 0, got {preference_margin}")
        if not 0.0 <= discount <= 1.0:
            raise ValueError(f"discount must lie in [0, 1], got {discount}")
        self.n_auxiliary = n_auxiliary
        self.segment_length, self.auxiliary_segment_length = segment_length, auxiliary_segment_length
        self.initial_share, self.final_share = initial_share, final_share
        self.anneal_fraction, self.greedy_fraction = anneal_fraction, greedy_fraction
        self.preferred_share, self.preference_margin = preferred_share, preference_margin
        self.rng = np.random.default_rng(seed)
        self.advantages = SegmentAdvantages(n_auxiliary + 1, discount)
        self.start_segments(n_envs)
        self.acting_steps = np.zeros(n_auxiliary + 1, dtype=np.int64)  # per component, since training started
        self._acting_steps_at_last_pop = np.zeros(n_auxiliary + 1, dtype=np.int64)

    @property
    def n_envs(self) -> int:
        return len(self.acting)

    def start_segments(self, n_envs: int) -> None:
        """Every sub-env (of ``n_envs``) starts a new segment at its next step, acted by ``pi_o`` until chosen."""
        self.acting = np.full(n_envs, self.n_auxiliary)  # the component acting in each sub-env; pi_o is index m
        self.steps_left = np.zeros(n_envs, dtype=np.int64)  # 0: a new segment starts at the next step
        self.advantages.start_envs(n_envs)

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
        own = ratings[-1]  # [E]
        best_auxiliary = ratings[:-1].argmax(axis=0)  # [E]
        preference = (ratings[:-1].max(axis=0) - own) / np.maximum(np.abs(own), 1e-6)  # [E]
        annealed = self.auxiliary_share(progress_remaining)
        share = np.where(preference > self.preference_margin, max(annealed, self.preferred_share), annealed)  # [E]
        probabilities = np.zeros((len(own), self.n_auxiliary + 1))
        probabilities[:, -1] = 1.0 - share
        probabilities[:, :-1] += (share * (1.0 - self.greedy_fraction) / self.n_auxiliary)[:, None]
        probabilities[np.arange(len(own)), best_auxiliary] += share * self.greedy_fraction
        return probabilities

    def segment_starts(self) -> np.ndarray:
        """The sub-envs whose next step starts a segment."""
        return np.flatnonzero(self.steps_left == 0)

    def choose(self, envs: np.ndarray, ratings: np.ndarray, progress_remaining: float) -> None:
        """Draw the acting component of each sub-env in ``envs`` from ``choice_probabilities``."""
        self.advantages.close(envs, self.acting[envs], end_values=ratings[-1])
        self.advantages.open(envs, start_values=ratings[-1])
        probabilities = self.choice_probabilities(ratings, progress_remaining)  # [E, C]
        draws = self.rng.random((len(envs), 1))
        self.acting[envs] = (draws > probabilities.cumsum(axis=1)).sum(axis=1).clip(max=self.n_auxiliary)
        chosen = self.acting[envs]
        # An auxiliary acting to the episode's end gets more steps than any episode has: `record_step` ends it.
        auxiliary_steps = self.auxiliary_segment_length or np.iinfo(np.int64).max
        self.steps_left[envs] = np.where(chosen == self.n_auxiliary, self.segment_length, auxiliary_steps)

    def record_step(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        """Count one step of every sub-env, with its reward ``r_o``; an episode's end also ends its segment."""
        np.add.at(self.acting_steps, self.acting, 1)
        self.advantages.add_rewards(rewards)
        ended = np.flatnonzero(dones)
        self.advantages.close(ended, self.acting[ended], end_values=np.zeros(len(ended)))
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
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self.total / self.count
            # Clipped at 0: the sums' rounding can leave a constant component's variance a hair below it.
            variance = np.maximum((self.total_squares - self.count * mean**2) / (self.count - 1), 0.0)
            lead = mean[:-1] - mean[-1]
            standard_error = np.sqrt(variance[:-1] / self.count[:-1] + variance[-1] / self.count[-1])
            t_statistic = lead / standard_error
        enough = (self.count[:-1] >= 2) & (self.count[-1] >= 2)
        return np.where(enough, lead, np.nan), np.where(enough, t_statistic, np.nan)


def shares_of(counts: np.ndarray) -> np.ndarray:
    """``counts`` as fractions of their sum (zeros when the sum is 0)."""
    total = counts.sum()
    return counts / total if total > 0 else np.zeros(len(counts))
