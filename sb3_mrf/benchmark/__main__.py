"""``python -m sb3_mrf.benchmark``: the runner's CLI (``sb3_mrf.benchmark.runner.main``)."""

import sys

from sb3_mrf.benchmark.runner import main

# The runner is imported, not run as __main__, so Ray pickles its tasks by reference to sb3_mrf.benchmark.runner
sys.exit(main())
