"""
The settings frozen for the confirmation runs (issue 47; docs/results.md, "Frozen for confirmation").

The confirmation seeds (100 and up, and the held-out generated task seeds 50-99) measure the default as it was frozen:
the shipped ``hyperparams/*.yml`` entries, the shaping report's verdict thresholds, ``TransferConfig``'s defaults and
``MRF``'s constructor defaults. A change to any of them is a new default, chosen on what those seeds showed: it is
confirmed again on new seeds (110-119, task seeds 100-149), and this test is updated in the same commit as the docs.
"""

import hashlib
import inspect
import json
from dataclasses import asdict
from pathlib import Path

import pytest
import yaml

from sb3_mrf import MRF
from sb3_mrf.mrf import report
from sb3_mrf.mrf.transfer import TransferConfig

HYPERPARAMS_DIR = Path(__file__).resolve().parent.parent / "hyperparams"

# sha256 of each file's parsed content (comments and layout may change; the values may not), first 16 hex digits.
FROZEN_HYPERPARAMS = {
    "dqn_original.yml": "b8d0339e4d15f347",
    "mrf.yml": "e4d166b9de03c6be",
    "orso.yml": "838178b852699190",
    "sac_gsde.yml": "22d255229d07fa7a",
    "sac_original.yml": "ad2c321361602352",
    "sac_potential.yml": "26180310c874dae9",
    "sac_shaping.yml": "8ab4f6c87ac03d4f",
    "tqc_original.yml": "b4964f9427a147a9",
}
FROZEN_THRESHOLDS = {
    "ADVERSE_SIMILARITY": -0.2,
    "RETURN_TOLERANCE": 0.1,
    "TEACHING_GOALS": 1,
    "OWN_TERM_LEAD_T": 1.645,
    "HELPFUL_LEAD_T": 1.645,
}
FROZEN_TRANSFER = {
    "objective": "sac",
    "guide_coef": 10.0,
    "behaviour": "scheduled",
    "episode_return_bound": True,
    "self_imitation_coef": 1.0,
    "auxiliary_at_mode": True,
    "target_mode_share": 0.25,
    "segment_length": 100,
    "auxiliary_segment_length": None,
    "initial_share": 0.5,
    "final_share": 0.1,
    "anneal_fraction": 0.5,
    "greedy_fraction": 0.5,
    "diagnostic_interval": 250,
}
FROZEN_MRF_DEFAULTS = {
    "learning_rate": 3e-4,
    "buffer_size": 1_000_000,
    "learning_starts": 100,
    "batch_size": 256,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
    "ent_coef": "auto",
    "target_update_interval": 1,
    "target_entropy": "auto",
    "use_sde": False,
    "reg_coef": 1.0,
    "kl_coef": 1.0,
    "fusion": "q",
    "transfer": "guided",
    "original_reward_auxiliary": False,
    "critic_diversity_coef": 0.0,
}
CHANGED = "changed since the freeze for the confirmation runs: see this module's docstring"


def parsed_digest(path: Path) -> str:
    content = yaml.safe_load(path.read_text())
    return hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode()).hexdigest()[:16]


@pytest.mark.parametrize("name", sorted(FROZEN_HYPERPARAMS))
def test_hyperparams_are_frozen(name):
    assert parsed_digest(HYPERPARAMS_DIR / name) == FROZEN_HYPERPARAMS[name], f"hyperparams/{name} {CHANGED}"


def test_no_hyperparams_file_outside_the_freeze():
    assert sorted(path.name for path in HYPERPARAMS_DIR.glob("*.yml")) == sorted(FROZEN_HYPERPARAMS)


def test_report_thresholds_are_frozen():
    assert {name: getattr(report, name) for name in FROZEN_THRESHOLDS} == FROZEN_THRESHOLDS, CHANGED


def test_transfer_defaults_are_frozen():
    assert asdict(TransferConfig()) == FROZEN_TRANSFER, CHANGED


def test_mrf_constructor_defaults_are_frozen():
    parameters = inspect.signature(MRF.__init__).parameters
    assert {name: parameters[name].default for name in FROZEN_MRF_DEFAULTS} == FROZEN_MRF_DEFAULTS, CHANGED
