"""benchmarks/throughput.py runs end to end and prints a row per model, so the speed figures stay reproducible."""

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "throughput.py"


def test_throughput_benchmark_prints_every_model_with_its_ratio_to_sac():
    command = [sys.executable, str(SCRIPT), "--steps", "1", "--repeats", "1", "--transitions", "300"]
    command += ["--batch-size", "32", "--n-shaping", "0", "2", "--advantage", "--shared-trunk"]
    result = subprocess.run(
        command, capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    rows = {
        line.split("  ")[0].strip(): line.split()
        for line in result.stdout.splitlines()
        if line.startswith(("SAC", "MRF"))
    }
    assert set(rows) == {"SAC", "MRF n=0", "MRF n=2", "MRF n=3 advantage", "MRF n=3 shared Q", "MRF n=3 shared Q+pi"}
    assert rows["SAC"][2] == "1.00"  # SAC's own ratio
    assert all(float(row[-1]) > 0 for row in rows.values())  # every FLOP rate was measured
