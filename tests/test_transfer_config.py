"""``TransferConfig``: MRF's ``transfer`` argument, its presets, its validation, and models saved before it."""

import dataclasses
import pickle
import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sb3_mrf import MRF, ShapingRewardWrapper, TransferConfig
from sb3_mrf.mrf.transfer import transfer_from_saved_options

DATA = Path(__file__).parent / "data"
# The quick start's terms, as the models in tests/data were saved with (tests/data/README.md)
PENDULUM_TERMS = {
    "upright": lambda obs, action, next_obs, info: float(next_obs[0]),
    "slow": lambda obs, action, next_obs, info: -abs(float(next_obs[2])),
}


def make_pendulum() -> gym.Env:
    return ShapingRewardWrapper(gym.make("Pendulum-v1"), PENDULUM_TERMS)


def test_the_presets_and_their_names_are_one_config_each():
    assert TransferConfig.from_argument("guided") == TransferConfig.guided() == TransferConfig()
    assert TransferConfig.from_argument("paper") == TransferConfig.paper()

    def mechanisms(config: TransferConfig) -> tuple:
        return (
            config.objective,
            config.guided_pull,
            config.scheduled,
            config.episode_return_bound,
            config.self_imitates,
            config.auxiliary_at_mode,
            config.target_mode_share,
        )

    assert mechanisms(TransferConfig.paper()) == ("bound", False, False, False, False, False, 0.0)
    assert mechanisms(TransferConfig.guided()) == ("sac", True, True, True, True, True, 0.25)
    assert TransferConfig.paper(behaviour="scheduled").scheduled  # a preset with one field changed


def test_mrf_takes_a_preset_a_config_or_a_dict_of_fields():
    assert MRF("MlpPolicy", "RandomWalk-v0").transfer == TransferConfig.guided()
    assert MRF("MlpPolicy", "RandomWalk-v0", transfer="paper").transfer == TransferConfig.paper()
    config = TransferConfig(segment_length=20, auxiliary_segment_length=20)
    assert MRF("MlpPolicy", "RandomWalk-v0", transfer=config).transfer == config
    assert (
        MRF("MlpPolicy", "RandomWalk-v0", transfer={"segment_length": 20, "auxiliary_segment_length": 20}).transfer
        == config
    )


@pytest.mark.parametrize(
    "transfer, message",
    [
        (
            "cup",
            "transfer must be one of ('guided', 'paper') ('guided' is the default, 'paper' the paper's form), a "
            "TransferConfig, or a dict of its fields; got 'cup'",
        ),
        (
            {"guide_margin": 0.1},
            "transfer has no field(s) ['guide_margin']: a dict passed as transfer holds TransferConfig fields",
        ),
        (
            {"objective": "kl"},
            "objective must be one of ('sac', 'bound') ('sac' is SAC's own loss on Q_o, 'bound' "
            "the paper's Eq. 8), got 'kl'",
        ),
        (
            {"behaviour": "mixed"},
            "behaviour must be one of ('scheduled', 'target') ('target': pi_o acts alone), got 'mixed'",
        ),
        ({"guide_coef": -1.0}, "guide_coef must be a finite number >= 0 (0: no guided pull), got -1.0"),
        ({"guide_coef": float("nan")}, "guide_coef must be a finite number >= 0 (0: no guided pull), got nan"),
        ({"episode_return_bound": "yes"}, "episode_return_bound must be True or False, got 'yes'"),
        ({"auxiliary_at_mode": 1}, "auxiliary_at_mode must be True or False, got 1"),
        ({"target_mode_share": 1.5}, "target_mode_share must lie in [0, 1] (0: pi_o always samples), got 1.5"),
        (
            {"self_imitation_coef": -0.5},
            "self_imitation_coef must be a finite number >= 0 (0: no self-imitation), got -0.5",
        ),
        (
            {"episode_return_bound": False},
            "self_imitation_coef > 0 needs episode_return_bound=True: self-imitation reads the stored episodes' "
            "returns, which the bound records. Set episode_return_bound=True, or self_imitation_coef=0.",
        ),
        ({"segment_length": 0}, "segment_length must be a whole number of steps >= 1, got 0"),
        ({"segment_length": None}, "segment_length must be a whole number of steps >= 1, got None"),
        ({"auxiliary_segment_length": 2.5}, "auxiliary_segment_length must be a whole number of steps >= 1, got 2.5"),
        ({"initial_share": 1.0}, "initial_share must lie in [0, 1), so that pi_o keeps a share of the acting; got 1.0"),
        ({"initial_share": 0.2, "final_share": 0.3}, "final_share (0.3) must not exceed initial_share (0.2)"),
        ({"anneal_fraction": 0.0}, "anneal_fraction must lie in (0, 1], got 0.0"),
        ({"greedy_fraction": 1.5}, "greedy_fraction must lie in [0, 1], got 1.5"),
        ({"diagnostic_interval": 0}, "diagnostic_interval must be a whole number of gradient steps >= 1, got 0"),
        ({"diagnostic_interval": 2.5}, "diagnostic_interval must be a whole number of gradient steps >= 1, got 2.5"),
    ],
)
def test_bad_transfer_settings_are_refused_with_the_field_and_the_fix(transfer, message):
    with pytest.raises(ValueError) as error:
        MRF("MlpPolicy", "RandomWalk-v0", transfer=transfer)
    assert str(error.value).startswith(message)


def test_kl_coef_needs_the_papers_objective():
    expected = (
        "kl_coef=100.0 weights Eq. 8's KL term, and the default transfer trains pi_o with SAC's loss "
        "(objective='sac'), without Eq. 8: drop kl_coef, or use the paper's form, transfer='paper'."
    )
    with pytest.raises(ValueError, match=re.escape(expected)):
        MRF("MlpPolicy", "RandomWalk-v0", kl_coef=100.0)
    assert MRF("MlpPolicy", "RandomWalk-v0", transfer="paper", kl_coef=100.0).kl_coef == 100.0


def test_a_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TransferConfig().guide_coef = 0.0  # type: ignore[misc]


# --- models saved before TransferConfig (e3d1702) ---------------------------------------------------------------


@pytest.mark.parametrize(
    "file, expected, action",
    [
        ("mrf_e3d1702_guided.zip", TransferConfig.guided(), -0.30132604),
        ("mrf_e3d1702_paper.zip", TransferConfig.paper(segment_length=50), -0.377028),
    ],
)
def test_a_model_saved_at_e3d1702_loads_its_options_as_a_config_and_predicts_as_saved(file, expected, action):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither its retired guide nor its options warn: they were neutral
        model = MRF.load(DATA / file, env=make_pendulum())
    assert model.transfer == expected
    assert not any(name.startswith(("guide_", "target_objective", "behaviour_kwargs")) for name in vars(model))
    predicted, _ = model.predict(np.zeros(3, dtype=np.float32), deterministic=True)
    np.testing.assert_allclose(predicted, [action], rtol=1e-6)
    model.learn(60, reset_num_timesteps=False)  # and it goes on learning under the config


def test_a_retired_option_of_an_old_model_is_named_in_a_warning():
    saved = {
        "transfer": "guided",
        "target_objective": "sac",
        "behaviour": "scheduled",
        "episode_return_bound": True,
        "diagnostic_interval": 250,
        "guide_coef": 5.0,
        "guide_margin": 0.01,
        "guide_eval_freq": 1000,
        "guide_eval_episodes": 2,
        "target_gamma": 0.999,
        "behaviour_kwargs": {"auxiliary_segment_length": 20, "preferred_share": 0.5},
        "seed": 0,
    }
    with pytest.warns(UserWarning, match="no longer has: target_gamma=0.999, guide_eval_freq=1000") as record:
        config = transfer_from_saved_options(saved)
    assert "behaviour_kwargs['preferred_share']=0.5" in str(record[0].message)
    assert "commit e3d1702" in str(record[0].message)
    assert config == TransferConfig.guided(guide_coef=5.0, auxiliary_segment_length=20)
    assert saved == {"seed": 0}  # every transfer option left the model's attributes


def test_an_old_paper_form_was_never_guided_whatever_its_guide_coef():
    saved = {"transfer": "paper", "target_objective": "bound", "behaviour": "target", "guide_coef": 10.0}
    assert transfer_from_saved_options(saved) == TransferConfig.paper()


def test_a_config_saved_before_a_field_existed_reads_its_default():
    # A TransferConfig pickled at c0edf50 had neither self_imitation_coef nor auxiliary_at_mode.
    saved = TransferConfig(segment_length=20)
    state = {
        name: value for name, value in vars(saved).items() if name not in ("self_imitation_coef", "auxiliary_at_mode")
    }
    old = pickle.loads(pickle.dumps(saved))
    old.__dict__.clear()
    old.__dict__.update(state)
    assert old == TransferConfig(segment_length=20)  # today's defaults, as SB3 gives a parameter newer than the save
    assert old.self_imitates and old.auxiliary_at_mode
