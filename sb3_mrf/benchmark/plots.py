"""Figures of the benchmark (matplotlib, Agg, PNG), one file per env and kind.

- ``curves_<env>.png``: IQM of the evaluation return on ``r_o`` over seeds, with its 95% bootstrap band
- ``lambda_<env>.png``: lambda per auxiliary component over training, one panel per MRF method (Fig. 4/6)
- ``similarity_<env>.png``: mean cosine gradient similarity per component (Eq. 5), the same layout
- ``components_<env>.png``: every component's own deterministic return on ``r_o`` beside pi_o's ("target")

Diagnostics are drawn as the mean over seeds with a min-max band.
"""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sb3_mrf.benchmark.methods import ENVS, ROW_ORDER
from sb3_mrf.benchmark.records import MethodResult, iqm_curve_with_ci


def plot_curves(env_id: str, results: list[MethodResult], path: str) -> None:
    """Learning curves with CI bands, one line per method."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for result in results:
        iqm, ci = iqm_curve_with_ci(result.curves)
        line = ax.plot(result.timesteps, iqm, label=f"{result.method} ({len(result.seeds)})")[0]
        ax.fill_between(result.timesteps, ci[0], ci[1], color=line.get_color(), alpha=0.2)
    threshold = ENVS[env_id].solve_threshold
    if threshold is not None:
        ax.axhline(threshold, color="grey", linestyle=":", linewidth=1, label="solved")
    ax.set(title=f"{env_id}: return on r_o (IQM, 95% CI)", xlabel="steps", ylabel="evaluation return")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_per_component(env_id: str, results: list[MethodResult], key: str, ylabel: str, path: str) -> bool:
    """One panel per MRF method, one line per component of ``diagnostics[key]`` ``[T, n]``."""
    if key == "eval_returns":
        x_key, names_key = "eval_timesteps", "component_names"
    else:
        x_key, names_key = "train_timesteps", "auxiliary_names"
    panels = [r for r in results if r.diagnostics and r.diagnostics[0][key].size > 0]
    if not panels:
        return False
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.6), squeeze=False, sharey=True)
    for ax, result in zip(axes[0], panels, strict=True):
        length = min(len(d[x_key]) for d in result.diagnostics)
        x = result.diagnostics[0][x_key][:length]
        values = np.stack([d[key][:length] for d in result.diagnostics])  # [seeds, T, n]
        for i, name in enumerate(result.diagnostics[0][names_key]):
            mean = np.nanmean(values[:, :, i], axis=0)
            line = ax.plot(x, mean, label=str(name))[0]
            ax.fill_between(
                x,
                np.nanmin(values[:, :, i], axis=0),
                np.nanmax(values[:, :, i], axis=0),
                color=line.get_color(),
                alpha=0.15,
            )
        ax.set(title=f"{result.method} ({len(result.diagnostics)} seeds)", xlabel="steps")
        ax.legend(fontsize=8)
    axes[0][0].set_ylabel(ylabel)
    fig.suptitle(env_id)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def plot_all(results: dict[tuple[str, str], MethodResult], out: str) -> list[str]:
    """Every figure of every env in ``results``, into ``out``; returns the paths written."""
    order = {m: i for i, m in enumerate(ROW_ORDER)}
    paths = []
    for env_id in sorted({env for env, _ in results}):
        env_results = sorted((r for (e, _), r in results.items() if e == env_id), key=lambda r: order[r.method])
        path = os.path.join(out, f"curves_{env_id}.png")
        plot_curves(env_id, env_results, path)
        paths.append(path)
        for key, ylabel, name in (
            ("lambda_", "lambda (at pi_o's mode)", "lambda"),
            ("similarity", "mean cosine similarity to Q_o", "similarity"),
            ("eval_returns", "own evaluation return on r_o", "components"),
        ):
            path = os.path.join(out, f"{name}_{env_id}.png")
            # MRF n = 0 (the discrete SAC baselines) has no components: only the fusing methods are drawn
            fusing = [r for r in env_results if r.method.startswith("mrf")]
            if _plot_per_component(env_id, fusing, key, ylabel, path):
                paths.append(path)
    return paths
