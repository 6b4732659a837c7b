"""The benchmark's tables, archive and figures from the finished runs of an ``--out`` folder.

``aggregate`` writes ``summary.md``/``summary.csv`` (final and area-under-curve IQM with 95% stratified-bootstrap
CIs from ``rliable``, and the fraction of solved seeds; with the oracle single term's row, ``with_oracle_term``),
``lambda.md``/``lambda.csv``, ``report.csv`` and ``verdicts.md`` (each MRF run's final shaping report, and its
verdicts counted over seeds), ``comparison.md``/``comparison.csv`` (MRF's default against every other method:
"ahead", "level" or "behind" by one-sided rank tests), the ``raw.npz`` archive and the figures of
``sb3_mrf.benchmark.plots``.
"""

import csv
import os
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_mrf.benchmark.methods import ENVS, ORACLE_TERM, ROW_ORDER, RunKey, RunSpec, is_finished, term_method
from sb3_mrf.benchmark.plots import plot_all
from sb3_mrf.benchmark.records import (
    MethodResult,
    RunRecord,
    area_under_curve,
    final_window,
    iqm_with_ci,
    solve_fraction,
    standing,
)
from sb3_mrf.mrf.report import REPORT_COLUMNS, VERDICTS, verdict_of_evidence

# The final shaping report in diagnostics.npz (BenchmarkDiagnosticsCallback): one value per auxiliary component
# for each column, and pi_o's own return
REPORT_TARGET = "report_target_return"
REPORT_TARGET_FIRST_GOAL = "report_target_first_goal"
REPORT_KEYS = (*(f"report_{column}" for column in REPORT_COLUMNS), REPORT_TARGET, REPORT_TARGET_FIRST_GOAL)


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


def with_oracle_term(
    results: dict[tuple[str, str], MethodResult],
) -> tuple[dict[tuple[str, str], MethodResult], list[str]]:
    """
    ``results`` with the oracle single term's row, ``oracle_term``, on each env where every ``sac_term<i>`` of its
    entry has finished runs, and a line per env with any such run: the term chosen, or why there is no row.

    The rule: every ``sac_term<i>`` of the env is judged on the seeds that all of them finished, and the one with the
    highest mean final return on ``r_o`` (the last evaluation's) over those seeds is chosen, ties broken by the higher
    mean AUC, then by the lower ``i``. The row is the chosen term's runs on those seeds: one term for every seed,
    picked on the very runs it reports, so it is the best a user who knew beforehand which single term helps could do
    (an optimistic baseline). It has no diagnostics of its own: they are its ``sac_term<i>``'s.
    """
    results = dict(results)
    notes = []
    for env_id in sorted({env for env, _ in results}):
        terms = ENVS[env_id].shaping_terms
        found = [results.get((env_id, term_method(i))) for i in range(len(terms))]
        missing = [term_method(i) for i, result in enumerate(found) if result is None]
        if len(missing) == len(terms):
            continue
        seeds = sorted(set.intersection(*(set(result.seeds) for result in found if result is not None)))
        if missing or not seeds:
            why = f"no finished run of {', '.join(missing)}" if missing else "no seed that every term's run has"
            notes.append(f"{env_id}: no {ORACLE_TERM} ({why})")
            continue
        curves = [result.curves[[result.seeds.index(seed) for seed in seeds]] for result in found]
        finals = [float(c[:, -1].mean()) for c in curves]
        aucs = [float(area_under_curve(c).mean()) for c in curves]
        best = max(range(len(terms)), key=lambda i: (finals[i], aucs[i], -i))
        chosen = found[best]
        dense = chosen.dense_final
        results[(env_id, ORACLE_TERM)] = MethodResult(
            env_id=env_id,
            method=ORACLE_TERM,
            seeds=seeds,
            timesteps=chosen.timesteps,
            curves=curves[best],
            diagnostics=[],
            dense_final=None if dense is None else dense[[chosen.seeds.index(seed) for seed in seeds]],
        )
        judged = ", ".join(
            f"{term} {final:.1f} ({auc:.1f})" for term, final, auc in zip(terms, finals, aucs, strict=True)
        )
        notes.append(
            f"{env_id}: {ORACLE_TERM} is {term_method(best)} ({terms[best]}); mean final (AUC) over {len(seeds)} "
            f"seeds: {judged}"
        )
    return results, notes


def in_row_order(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` by env, then by method in ``ROW_ORDER`` (methods it lacks last)."""
    order = {m: i for i, m in enumerate(ROW_ORDER)}
    return sorted(rows, key=lambda row: (row["env"], order.get(row["method"], len(order))))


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
    return in_row_order(rows)


# The method every other one is set beside in comparison.md
CONTENDER = "mrf_default"


def comparison_rows(results: dict[tuple[str, str], MethodResult], contender: str = CONTENDER) -> list[dict[str, Any]]:
    """
    Per env with runs of ``contender``: its final return and AUC against each other method's, as ``standing`` words
    them (one-sided Mann-Whitney U, "ahead" or "behind" only at p < 0.05), over each method's own seeds.

    A method whose runs end at another step than the contender's is not compared: sample efficiency is only
    comparable at equal counted steps.
    """
    rows = []
    for (env_id, method), other in results.items():
        mine = results.get((env_id, contender))
        if mine is None or method == contender:
            continue
        steps = int(other.timesteps[-1])
        row: dict[str, Any] = {"env": env_id, "method": method, "seeds": len(other.seeds), "steps": steps}
        equal_steps = steps == mine.timesteps[-1]
        for name, scores in (("final", lambda c: c[:, -1]), ("auc", area_under_curve)):
            if equal_steps:
                word, p_higher, p_lower = standing(scores(mine.curves), scores(other.curves))
            else:
                word, p_higher, p_lower = "not compared (unequal steps)", float("nan"), float("nan")
            row |= {name: word, f"{name}_p_ahead": p_higher, f"{name}_p_behind": p_lower}
        rows.append(row)
    return in_row_order(rows)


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


def report_rows(runs: dict[RunKey, RunRecord]) -> list[dict[str, Any]]:
    """
    One row per MRF run and auxiliary component: the run's final shaping report, beside ``pi_o``'s return.

    ``verdict`` is the library's current rule (``sb3_mrf.mrf.report.verdict``) applied to the recorded columns, and
    ``recorded_verdict`` the one the run printed; they differ where the rule changed since. Runs recorded before
    ``pi_o``'s return was kept cannot be re-judged and keep the recorded one.
    """
    rows = []
    for (env_id, method, seed), run in sorted(runs.items()):
        diagnostics = run.diagnostics or {}
        if "report_verdict" not in diagnostics:  # not MRF, or recorded before runs kept their report
            continue
        target_return = float(diagnostics.get(REPORT_TARGET, np.nan))
        for i, term in enumerate(diagnostics["auxiliary_names"]):
            # Runs recorded before a column existed read NaN there: no evidence either way
            row = {
                column: diagnostics[f"report_{column}"][i].item() if f"report_{column}" in diagnostics else np.nan
                for column in REPORT_COLUMNS
            }
            recorded = row["verdict"]
            if not np.isnan(target_return):
                reached = bool(np.isfinite(diagnostics.get(REPORT_TARGET_FIRST_GOAL, np.nan)))
                row["verdict"] = verdict_of_evidence(row, target_return, reached)
            rows.append(
                {"env": env_id, "method": method, "seed": seed, "term": str(term), **row}
                | {"recorded_verdict": recorded, "target_return": target_return}
            )
    return rows


def verdict_counts(report: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per env, method and term: how many seeds' reports gave each verdict, in the report's row order."""
    counts: dict[tuple[str, str, str], Counter] = {}
    for row in report:
        counts.setdefault((row["env"], row["method"], row["term"]), Counter())[row["verdict"]] += 1
    return [
        {"env": env_id, "method": method, "term": term, "seeds": sum(count.values()), **{v: count[v] for v in VERDICTS}}
        for (env_id, method, term), count in counts.items()
    ]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "n/a" if np.isnan(value) else f"{value:.2f}"
    return "n/a" if value is None else str(value)


def write_tables(
    rows: list[dict[str, Any]],
    lambdas: list[dict[str, Any]],
    out: str,
    report: Sequence[dict[str, Any]] = (),
    oracle: Sequence[str] = (),
    comparison: Sequence[dict[str, Any]] = (),
) -> None:
    """
    ``summary.csv``/``summary.md``, ``lambda.csv``/``lambda.md``, ``report.csv``, ``verdicts.md`` and
    ``comparison.csv``/``comparison.md`` in ``out``.

    :param oracle: ``with_oracle_term``'s lines, listed under the summary table
    :param comparison: ``comparison_rows``
    """
    os.makedirs(out, exist_ok=True)
    tables = (("summary", rows), ("lambda", lambdas), ("report", report), ("comparison", comparison))
    for name, table in tables:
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
    if oracle:
        lines += ["", f"{ORACLE_TERM}: the sac_term<i> of the best mean final return on r_o (ties: mean AUC):", ""]
        lines += [f"- {line}" for line in oracle]
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    for name, table in (("lambda", lambdas), ("verdicts", verdict_counts(list(report))), ("comparison", comparison)):
        if not table:
            continue
        columns = list(table[0])
        lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
        lines += ["| " + " | ".join(_fmt(row[c]) for c in columns) + " |" for row in table]
        with open(os.path.join(out, f"{name}.md"), "w") as f:
            f.write("\n".join(lines) + "\n")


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
            for key in (key for key in REPORT_KEYS if all(key in d for d in runs)):
                arrays[prefix + key] = np.stack([d[key] for d in runs])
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
                    diagnostics |= {key: fields[key][i] for key in REPORT_KEYS if key in fields}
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
    archive = read_archive(out)
    runs = collect(specs, archive)
    results, oracle = with_oracle_term(group_runs(runs))
    rows, lambdas = summarise(results), lambda_rows(results)
    write_tables(rows, lambdas, out, report_rows(runs), oracle, comparison_rows(results))
    write_raw(group_runs(archive | runs), out)
    plot_all(results, out)
    return rows, lambdas
