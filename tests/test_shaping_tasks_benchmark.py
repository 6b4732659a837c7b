"""benchmarks/shaping_tasks.py runs end to end, and re-judges its stored runs under the current verdict rule."""

import json
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "shaping_tasks.py"


def run_script(*arguments: str) -> str:
    command = [sys.executable, str(SCRIPT), *arguments]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(command, capture_output=True, text=True, check=True, env=env).stdout


def test_the_benchmark_stores_each_run_and_re_judges_them_without_training(tmp_path):
    out = tmp_path / "tasks"
    # Task seed 2 (Box): a helpful and an adverse term. 100 steps past learning_starts: a run, not a result.
    common = ("--task-seeds", "2", "--actions", "box", "--steps", "1100", "--eval-freq", "550", "--jobs", "1")
    printed = run_script(*common, "--methods", "mrf", "sac", "--out", str(out))
    assert sorted(os.listdir(out / "runs")) == ["mrf_box_2.json", "sac_box_2.json"]
    mrf = json.loads((out / "runs" / "mrf_box_2.json").read_text())
    assert mrf["kinds"] == ["helpful", "adverse"] and [e["step"] for e in mrf["evaluations"]] == [550, 1100]
    assert (out / "summary.md").read_text() == printed.rstrip("\n") + "\n"
    assert "Right: " in printed and "| box 2 | helpful, adverse |" in printed
    versions = (out / "versions.txt").read_text()
    assert versions.count("command: ") == 1 and "--methods mrf sac" in versions
    # Evidence that the current rule calls adverse: never at the goal while a goal was reached, and paid by its term
    for row in mrf["report"]:
        row |= {"similarity": 0.5, "goals_before_target": 0, "goal_share": 0.0, "own_term_lead_t": 9.0}
    (out / "runs" / "mrf_box_2.json").write_text(json.dumps(mrf))
    rejudged = run_script("--summarise-only", "--out", str(out))
    assert "| box 2 | helpful, adverse | adverse, adverse |" in rejudged
    assert "adverse or decoy terms called helpful or absorbed: 0" in rejudged
    assert (out / "versions.txt").read_text() == versions  # it added no run
