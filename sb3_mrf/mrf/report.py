"""The shaping report: what each shaping term did for the target policy, measured, with a verdict."""

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

# The verdict's thresholds. They were chosen on generated tasks whose terms' kinds are known
# (sb3_mrf.envs.shaping_tasks, development task seeds 0-9, both action spaces; docs/results.md, "Generated tasks"), so
# they are calibrated on the runs they were chosen on until the held-out task seeds (50-99) have run. In the order the
# verdict applies them:
#
# A term is "adverse" when its critic's action gradient points against Q_o's: mean cosine at most
# ADVERSE_SIMILARITY, unless pi_o reached the goal and its own policy scores on r_o within RETURN_TOLERANCE
# (relative) of pi_o's: once pi_o solves a task, a local disagreement of critics does not make a term whose policy
# solves it too adverse (Mountain Car's approach: 93.3 beside pi_o's 96.1, at similarity -0.31). It comes first:
# a policy whose critic points away from Q_o's can still stumble onto a goal once (Random Walk's away, at seed 0 of
# the README's run).
ADVERSE_SIMILARITY = -0.2
RETURN_TOLERANCE = 0.1
# A term "taught" when its policy reached the goal (an episode ending at a terminal step with r_o > 0) at least
# TEACHING_GOALS times before pi_o first did: those transitions were in the replay that pi_o learned from. It is
# "absorbed" once pi_o reaches the goal too, and "helpful" while pi_o does not. On those tasks a helpful term's policy
# was first on 13 of the 14 tasks with one, each time with one goal before pi_o followed (2 would miss all 13), and a
# noise term's on one task.
TEACHING_GOALS = 1
# A term is also "adverse" when its acting never ended an episode at the goal while some policy's did, and its acting
# earned more of its own term per step than pi_o's did, with Welch's t at least OWN_TERM_LEAD_T (SegmentTermRates).
# Eq. 6 trains that policy on r_o + f_i from the buffer pi_o learns from: never at the goal, and paid by f_i for where
# it goes instead, f_i moved its optimum off the task's (Mountain Car's away, |x_goal - x'|, pays for staying away). A
# policy that earns no more of its term than pi_o's acting does was not led elsewhere by it: a noise term's, whose
# optimum is the task's, that has not learnt the task yet. The clause asked first for a return on r_o far below
# pi_o's (half of its size) and no own-term lead: on task seeds 0-12, 3 of the 9 terms it called adverse were such
# noise terms. With the own-term lead, that return condition only blocked 3 right verdicts on task seeds 13-29 (where
# pi_o had reached the goal once and ended at the loss), and is gone. Both changes were chosen on those seeds
# (docs/results.md). Where no policy reached the goal (a NaN goal share) the clause does not apply: there a helpful
# term paid per step, as the Quick start's Pendulum `upright`, earns more of it than pi_o too (t +1.6 at 6k steps).
OWN_TERM_LEAD_T = 1.645
# A term is "helpful" when its policy's acting segments earned more r_o beyond Q_o's value of pi_o than pi_o's own
# did, with Welch's t at least HELPFUL_LEAD_T, the one-sided 5% level of "earned more" (SegmentAdvantages): Random
# Walk's approach, whose goal pi_o finds by itself within 300 steps, taught through that. Two clauses are gone: a
# critic whose action gradient agreed with Q_o's (cosine >= 0.2), and Q_o preferring its actions or the guide
# pulling towards it on 5% of states. Once pi_o solves a task nearly every term's critic agrees with Q_o near the
# goal, and the guide pulls towards adverse terms too: on the generated tasks the first called 13 of the 26 adverse
# and decoy terms helpful, the second 3 (docs/results.md).
# Anything else is "unused": it neither pulls against r_o nor adds anything pi_o uses.
HELPFUL_LEAD_T = 1.645
ABSORBED = "absorbed"
# Where no column measured anything (before the first gradient step, or a model saved before the report's evidence
# was), there is no verdict: no data is not evidence of no use.
NOT_MEASURED = "not measured"


@dataclass(frozen=True)
class ShapingTermReport:
    """
    One auxiliary component's row of the shaping report.

    :param name: the shaping term (or ``"original"``, the extra ``f = 0`` learner)
    :param return_on_r_o: its own policy's deterministic return on ``r_o`` (NaN when not evaluated)
    :param preferred: share of the last ``train`` call's states where ``Q_o`` prefers its action to ``pi_o``'s
    :param acting_share: its share of the acting steps (0 unless ``TransferConfig(behaviour="scheduled")``)
    :param acting_lead: the mean advantage on ``r_o`` of its acting segments minus that of ``pi_o``'s, in ``r_o``'s
        units (as ``Q_o`` learns it: normalised under ``VecNormalize``; NaN unless scheduled, or under 2 segments)
    :param acting_lead_t: Welch's t statistic of ``acting_lead``
    :param own_term_lead: how much more of its own term ``f_i`` per step its acting segments earned than ``pi_o``'s
        did, in ``f_i``'s units, raw (NaN unless scheduled, or under 2 segments; ``SegmentTermRates``)
    :param own_term_lead_t: Welch's t statistic of ``own_term_lead``
    :param guide_share: its share of the guided states in the last ``train`` call (0 where
        ``TransferConfig.guide_coef`` is 0)
    :param goal_share: its share of all the goals reached in training, by whichever policy was acting (episodes that
        ended at a terminal step with ``r_o > 0``; NaN before the first, or unless scheduled)
    :param goals_before_target: the goals its policy reached before ``pi_o`` first did (NaN unless scheduled)
    :param mean_lambda: its mean confidence ``lambda_i`` in the last ``train`` call
    :param similarity: the mean cosine of ``dQ_i/da`` and ``dQ_o/da`` in the last ``train`` call
    :param verdict: ``"helpful"``, ``"absorbed"``, ``"unused"``, ``"adverse"`` or ``"not measured"`` (thresholds
        above, and in docs/mrf.md)
    """

    name: str
    return_on_r_o: float
    preferred: float
    acting_share: float
    acting_lead: float
    acting_lead_t: float
    own_term_lead: float
    own_term_lead_t: float
    guide_share: float
    goal_share: float
    goals_before_target: float
    mean_lambda: float
    similarity: float
    verdict: str


# The report's columns per term, in ShapingTermReport's order, and the verdicts a term can get
REPORT_COLUMNS = tuple(field.name for field in fields(ShapingTermReport) if field.name != "name")
VERDICTS = ("helpful", ABSORBED, "unused", "adverse", NOT_MEASURED)


@dataclass(frozen=True)
class ShapingReport:
    """
    The shaping report: one row per auxiliary component, ``pi_o``'s own return on ``r_o``, and the step at which
    ``pi_o``'s own acting first reached the goal (NaN: never, or not scheduled), from which a term is ``absorbed``.
    """

    target_return: float
    rows: tuple[ShapingTermReport, ...]
    target_first_goal: float = math.nan

    def __str__(self) -> str:
        header = (
            "term",
            "return on r_o",
            "Q_o prefers",
            "acting",
            "acting lead (t)",
            "own term lead (t)",
            "guidance",
            "goals (before pi_o)",
            "lambda",
            "similarity",
            "verdict",
        )
        first_goal = (
            "" if math.isnan(self.target_first_goal) else f"; its first goal at step {self.target_first_goal:.0f}"
        )
        lines = [f"Shaping report (pi_o's return on r_o: {self.target_return:.1f}{first_goal})", " | ".join(header)]
        for row in self.rows:
            cells = [
                row.name,
                *(f"{value:.2f}" for value in (row.return_on_r_o, row.preferred, row.acting_share)),
                lead_cell(row.acting_lead, row.acting_lead_t),
                lead_cell(row.own_term_lead, row.own_term_lead_t),
                f"{row.guide_share:.2f}",
                "nan" if math.isnan(row.goal_share) else f"{row.goal_share:.2f} ({row.goals_before_target:.0f})",
                f"{row.mean_lambda:.2f}",
                f"{row.similarity:+.2f}",
                row.verdict,
            ]
            lines.append(" | ".join(cells))
        return "\n".join(lines)


def lead_cell(lead: float, t_statistic: float) -> str:
    """A lead and its t statistic, as the report prints them."""
    return "nan" if math.isnan(lead) else f"{lead:+.2f} ({t_statistic:+.1f})"


def verdict(
    similarity: float,
    return_on_r_o: float = math.nan,
    target_return: float = math.nan,
    acting_lead_t: float = math.nan,
    goals_before_target: float = math.nan,
    goal_share: float = math.nan,
    target_reached_goal: bool = False,
    own_term_lead_t: float = math.nan,
) -> str:
    """
    ``"adverse"``, ``"absorbed"``, ``"helpful"`` or ``"unused"``, by the thresholds above, in their order;
    ``"not measured"`` where training measured nothing of the term: no similarity and no acting lead (before the
    first gradient step, or a model saved without its evidence). The returns on ``r_o`` alone refine a verdict, they
    do not make one: an untrained policy's return says nothing of what its term does.

    NaN similarity is not adverse; NaN returns (not evaluated) make no return clause; a NaN lead (not scheduled) and
    a NaN goal share (no goal reached yet, or not scheduled) and a NaN own-term lead (not scheduled, or a run stored
    before it was measured) are no evidence either way.
    """
    if math.isnan(similarity) and math.isnan(acting_lead_t):
        return NOT_MEASURED
    solves_as_pi_o = target_reached_goal and return_on_r_o >= target_return - RETURN_TOLERANCE * abs(target_return)
    if similarity <= ADVERSE_SIMILARITY and not solves_as_pi_o:
        return "adverse"
    if goals_before_target >= TEACHING_GOALS:  # False on NaN: its policy reached the goal before pi_o did
        return ABSORBED if target_reached_goal else "helpful"
    # goal share 0, not NaN: some policy reached the goal, never this one; a NaN own-term lead is no evidence
    if goal_share == 0 and own_term_lead_t >= OWN_TERM_LEAD_T:
        return "adverse"
    if acting_lead_t >= HELPFUL_LEAD_T:  # False on a NaN lead
        return "helpful"
    return "unused"


def verdict_of_evidence(evidence: Mapping[str, float], target_return: float, target_reached_goal: bool) -> str:
    """
    ``verdict`` of one term's evidence, keyed by ``ShapingTermReport``'s field names: what a report row holds, so
    that the verdicts of a stored row (``benchmarks/shaping_tasks.py``'s runs) can be recomputed under new thresholds.
    """
    return verdict(
        evidence["similarity"],
        evidence["return_on_r_o"],
        target_return,
        evidence["acting_lead_t"],
        evidence["goals_before_target"],
        evidence["goal_share"],
        target_reached_goal,
        evidence.get("own_term_lead_t", math.nan),  # not in runs stored at 410560e or earlier
    )


def shaping_report(model: OffPolicyAlgorithm, component_returns: dict[str, float] | None = None) -> ShapingReport:
    """
    Every auxiliary component of ``model``, from what training measured (``MRF.fusion_stats``, saved with the model)
    and the returns on ``r_o``: see ``ShapingTermReport``. It samples nothing, so it is the same after a load.

    :param component_returns: each component's return on ``r_o``, by name (``LambdaLoggerCallback`` evaluates
        them); NaN where absent
    """
    returns = component_returns or {}
    n_aux = model.n_auxiliary
    if n_aux == 0:  # SAC: no shaping term to report on
        return ShapingReport(float(returns.get("target", math.nan)), ())  # (no schedule either)
    nan = np.full(n_aux, np.nan)
    stats = model.fusion_stats
    schedule = model.behaviour_schedule
    acting = schedule.acting_shares()[:-1] if schedule is not None else np.zeros(n_aux)
    lead, lead_t = schedule.advantages.lead_over_target() if schedule is not None else (nan, nan)
    own_lead, own_lead_t = schedule.term_rates.own_term_lead() if schedule is not None else (nan, nan)
    goals = schedule.successes if schedule is not None else None
    goal_shares = goals.shares()[:-1] if goals is not None else nan
    goals_before = goals.before_target[:-1].astype(float) if goals is not None else nan
    target_first_goal = float(goals.first_step[-1]) if goals is not None else math.nan
    guidance = stats.get("guide_share", nan if model.transfer.guided_pull else np.zeros(n_aux))
    preferred = stats.get("preferred", nan)
    similarity = stats.get("similarity", nan)
    target_return = float(returns.get("target", math.nan))
    rows = []
    for i, name in enumerate(model.auxiliary_names):
        evidence = {
            "return_on_r_o": float(returns.get(name, math.nan)),
            "preferred": float(preferred[i]),
            "acting_share": float(acting[i]),
            "acting_lead": float(lead[i]),
            "acting_lead_t": float(lead_t[i]),
            "own_term_lead": float(own_lead[i]),
            "own_term_lead_t": float(own_lead_t[i]),
            "guide_share": float(guidance[i]),
            "goal_share": float(goal_shares[i]),
            "goals_before_target": float(goals_before[i]),
            "mean_lambda": float(stats.get("lambda", nan)[i]),
            "similarity": float(similarity[i]),
        }
        found = verdict_of_evidence(evidence, target_return, not math.isnan(target_first_goal))
        rows.append(ShapingTermReport(name=name, **evidence, verdict=found))
    return ShapingReport(target_return, tuple(rows), target_first_goal)
