"""Train the planned runs on local processes or on Ray, record the provenance, then aggregate: the CLI.

python -m sb3_mrf.benchmark --suite paper --seeds 5 --budget small [--envs ...] [--methods ...]
    [--jobs 2] [--backend ray [--address HOST:PORT]] [--out results/paper_small]
"""

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_mrf import benchmark
from sb3_mrf.benchmark.methods import ALL_METHODS, ENVS, METHODS, SUITES, RunSpec, is_finished, plan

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


def methods_help() -> str:
    """The epilog of ``--help``: every method of ``METHODS`` with its description, one a line."""
    width = max(map(len, METHODS))
    return "methods:\n" + "\n".join(f"  {name:<{width}}  {method.description}" for name, method in METHODS.items())


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="python -m sb3_mrf.benchmark",
        description=benchmark.__doc__.split("\n")[0],
        epilog=methods_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--suite", choices=sorted(SUITES), default="paper")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds")
    parser.add_argument("--first-seed", type=int, default=0, help="seeds are first-seed .. first-seed + seeds - 1")
    parser.add_argument("--budget", choices=("small", "full"), default="small")
    parser.add_argument("--envs", nargs="+", choices=sorted(ENVS), help="only these envs")
    parser.add_argument(
        "--methods", nargs="+", choices=ALL_METHODS, metavar="METHOD", help="only these methods (below)"
    )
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
    # imported after parsing, so that --help does not wait for the figures' matplotlib
    from sb3_mrf.benchmark.aggregation import aggregate, read_archive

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
