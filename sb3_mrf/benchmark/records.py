"""What the aggregation and the plots share: a finished run, a method's runs on one env, and their statistics.

The statistics are rliable's: the interquartile mean (IQM) over seeds with its 95% stratified-bootstrap CI.
"""

from dataclasses import dataclass

import numpy as np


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


# "Ahead" and "behind" need a one-sided p below this; otherwise the two are level
SIGNIFICANCE = 0.05


def standing(these: np.ndarray, others: np.ndarray, alpha: float = SIGNIFICANCE) -> tuple[str, float, float]:
    """
    Where ``these`` scores ``[seeds]`` stand against ``others`` (independent runs): one-sided Mann-Whitney U tests.

    :return: ("ahead", "behind" or "level", p that these are higher, p that they are lower)
    """
    from scipy.stats import mannwhitneyu

    higher = float(mannwhitneyu(these, others, alternative="greater").pvalue)
    lower = float(mannwhitneyu(these, others, alternative="less").pvalue)
    word = "ahead" if higher < alpha else "behind" if lower < alpha else "level"
    return word, higher, lower


def final_window(values: np.ndarray, fraction: float = 0.1) -> np.ndarray:
    """Mean over the last ``fraction`` of the records ``[T, n]`` (at least one): a final value less noisy than
    the last record, which is one batch's mean."""
    tail = max(1, round(len(values) * fraction))
    return values[-tail:].mean(axis=0)
