"""benchmarks/throughput.py runs end to end and prints a row per model, so the speed figures stay reproducible."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "throughput.py"
COLUMNS = ("ms/step", "x SAC", "MFLOP/step", "GFLOP/s", "of peak", "rate x SAC")


def test_throughput_benchmark_prints_every_model_with_its_ratio_to_sac():
    command = [sys.executable, str(SCRIPT), "--steps", "1", "--repeats", "1", "--transitions", "300"]
    command += ["--batch-size", "32", "--n-shaping", "0", "2", "3", "--advantage", "--transfer", "--shared-trunk"]
    result = subprocess.run(
        command, capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    # A row is the name in 30 characters, then the columns
    rows = {
        line[:30].strip(): dict(zip(COLUMNS, (float(value.rstrip("%")) for value in line[30:].split()), strict=True))
        for line in result.stdout.splitlines()
        if line.startswith(("SAC", "MRF"))
    }
    assert set(rows) == {
        "SAC", "MRF n=0", "MRF n=2", "MRF n=3", "MRF n=3 advantage", "MRF n=3 guided, Eq. 8", "MRF n=3 default",
        "MRF n=3 shared Q",
        "MRF n=3 shared Q+pi",
    }  # fmt: skip
    sac = rows["SAC"]
    for name, row in rows.items():
        # Both ratios are to SAC's row, within the printed rounding
        assert row["x SAC"] == pytest.approx(row["ms/step"] / sac["ms/step"], abs=0.01), name
        rate_ratio = (row["MFLOP/step"] / row["ms/step"]) / (sac["MFLOP/step"] / sac["ms/step"])
        assert row["rate x SAC"] == pytest.approx(rate_ratio, rel=0.03, abs=0.01), name
        assert row["GFLOP/s"] > 0 and row["of peak"] > 0, name
    # FLOPs per step do not depend on the machine: one critic and actor set per component, n + 1 components
    flops = {name: row["MFLOP/step"] for name, row in rows.items()}
    assert flops["MRF n=0"] < flops["MRF n=2"] < flops["MRF n=3"] < flops["MRF n=3 advantage"]
    assert flops["MRF n=3"] < flops["MRF n=3 guided, Eq. 8"]  # the guide's ratings
    # Under SAC's objective the bound, Eq. 5 and the fusion are off this step: with the guide it costs less than
    # the bound alone
    assert flops["MRF n=3 default"] < flops["MRF n=3"]
    assert flops["MRF n=3 shared Q+pi"] < flops["MRF n=3 shared Q"] < flops["MRF n=3"]
