"""Build hooks of sb3-mrf; the metadata is in setup.cfg.

``build_py`` also ships what setup.cfg cannot say (see docs/zoo.md):

- ``sb3_mrf_zoo_hook.pth`` and ``.start`` at the wheel root: the start-up hook that registers MRF with
  the RL Zoo. In an editable install they go into the editable wheel itself (``install_lib``), as
  setuptools throws ``build_lib`` away there.
- the top-level ``hyperparams/*.yml`` inside the package, as ``sb3_mrf/hyperparams/``, where
  ``sb3_mrf.zoo.config_path`` finds them in a wheel (the zoo's default config, the benchmark's methods).
  An editable install reads the checkout's.

MANIFEST.in lists the same files, so that a wheel built from the sdist has them too.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
# Named to sort after setuptools' "__editable__.*.pth", which puts sb3_mrf_zoo_hook on sys.path
STARTUP_FILES = ("sb3_mrf_zoo_hook.pth", "sb3_mrf_zoo_hook.start")
HYPERPARAMS_DIR = "hyperparams"


class BuildPyWithZooHook(build_py):
    """``build_py`` that adds the RL Zoo start-up files and the packaged hyperparameters."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            target = Path(self.get_finalized_command("install").install_lib)
        else:
            target = Path(self.build_lib)
            for yml in sorted((ROOT / HYPERPARAMS_DIR).glob("*.yml")):
                self.mkpath(str(target / "sb3_mrf" / HYPERPARAMS_DIR))
                self.copy_file(str(yml), str(target / "sb3_mrf" / HYPERPARAMS_DIR / yml.name))
        self.mkpath(str(target))
        for name in STARTUP_FILES:
            self.copy_file(str(ROOT / name), str(target / name))


setup(cmdclass={"build_py": BuildPyWithZooHook})
