"""MRF's batched networks compute what separate networks would, and ``model.actor`` is ``pi_o`` as SAC's is."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from torch import nn

from sb3_mrf import MRF, ShapingRewardWrapper
from sb3_mrf.mrf.policies import BatchedLinear, ComponentActors, ComponentCritics, squashed_gaussian_log_prob

N_COMPONENTS, N_CRITICS, BATCH, FEATURES, ACTIONS = 4, 2, 5, 3, 2


def test_batched_linear_is_one_linear_layer_per_member():
    layer = BatchedLinear(FEATURES, 7, n_members=3)
    inputs = th.randn(3, BATCH, FEATURES)
    expected = th.stack([inputs[k] @ layer.weight[k] + layer.bias[k] for k in range(3)])
    th.testing.assert_close(layer(inputs), expected)


@pytest.mark.parametrize("shared_trunk", [False, True])
def test_critics_give_a_shared_action_the_same_value_as_that_action_per_component(shared_trunk):
    critics = ComponentCritics(FEATURES, ACTIONS, 1, [8], N_COMPONENTS, N_CRITICS, nn.ReLU, shared_trunk=shared_trunk)
    features, actions = th.randn(BATCH, FEATURES), th.randn(BATCH, ACTIONS)
    shared = critics(features, actions)  # [C, K, B]
    assert shared.shape == (N_COMPONENTS, N_CRITICS, BATCH)
    th.testing.assert_close(shared, critics(features, actions.expand(N_COMPONENTS, BATCH, ACTIONS)))


@pytest.mark.parametrize("shared_trunk", [False, True])
def test_critics_read_each_component_at_its_own_action(shared_trunk):
    critics = ComponentCritics(FEATURES, ACTIONS, 1, [8], N_COMPONENTS, N_CRITICS, nn.ReLU, shared_trunk=shared_trunk)
    features, actions = th.randn(BATCH, FEATURES), th.randn(N_COMPONENTS, BATCH, ACTIONS)
    expected = th.stack([critics(features, actions[c])[c] for c in range(N_COMPONENTS)])
    th.testing.assert_close(critics(features, actions), expected)


def test_shared_trunk_is_one_state_torso_with_a_head_per_component_and_member():
    th.manual_seed(0)
    separate = ComponentCritics(FEATURES, ACTIONS, 1, [8], N_COMPONENTS, N_CRITICS, nn.ReLU)
    shared = ComponentCritics(FEATURES, ACTIONS, 1, [8], N_COMPONENTS, N_CRITICS, nn.ReLU, shared_trunk=True)
    assert separate.q_net[0].weight.shape == (N_COMPONENTS * N_CRITICS, FEATURES + ACTIONS, 8)
    assert shared.trunk[0].weight.shape == (1, FEATURES, 8)  # one torso, over the state alone
    assert shared.head_action_weight.shape == (N_COMPONENTS * N_CRITICS, ACTIONS, 32)
    features, actions = th.randn(BATCH, FEATURES), th.randn(BATCH, ACTIONS)
    before = shared(features, actions)
    with th.no_grad():
        shared.q_net[-1].bias[0].add_(1.0)  # component 0, member 0's head
    after = shared(features, actions)
    th.testing.assert_close(after[0, 0], before[0, 0] + 1.0)
    th.testing.assert_close(after.flatten()[BATCH:], before.flatten()[BATCH:])
    with th.no_grad():
        shared.trunk[0].bias.add_(1.0)  # the torso moves every head
    assert (shared(features, actions) != after).all()


@pytest.mark.parametrize("shared_trunk", [False, True])
def test_frozen_critics_give_the_values_they_give_unfrozen(shared_trunk):
    critics = ComponentCritics(FEATURES, ACTIONS, 1, [8], N_COMPONENTS, N_CRITICS, nn.ReLU, shared_trunk=shared_trunk)
    features, actions = th.randn(BATCH, FEATURES), th.randn(N_COMPONENTS, BATCH, ACTIONS)
    expected_own, expected_shared = critics(features, actions), critics(features, actions[0])
    with critics.frozen_at(features):
        th.testing.assert_close(critics(features, actions), expected_own)
        th.testing.assert_close(critics(features, actions[0]), expected_shared)
        other = th.randn(BATCH, FEATURES)
        th.testing.assert_close(critics(other, actions), critics.forward(other.clone(), actions))


def test_shared_actor_trunk_is_one_torso_with_a_head_per_component():
    actors = ComponentActors(FEATURES, ACTIONS, [8], N_COMPONENTS, nn.ReLU, shared_trunk=True)
    assert actors.trunk[0].weight.shape == (1, FEATURES, 8)
    assert actors.net[0].weight.shape == (N_COMPONENTS, 8, 2 * ACTIONS)
    mean, log_std = actors(th.randn(BATCH, FEATURES))
    assert mean.shape == log_std.shape == (N_COMPONENTS, BATCH, ACTIONS)


@pytest.mark.parametrize("shared_trunk", [False, True])
def test_discrete_critics_output_every_action_of_every_component(shared_trunk):
    critics = ComponentCritics(FEATURES, 0, 6, [8], N_COMPONENTS, N_CRITICS, nn.ReLU, shared_trunk=shared_trunk)
    assert critics(th.randn(BATCH, FEATURES)).shape == (N_COMPONENTS, N_CRITICS, BATCH, 6)


@pytest.mark.parametrize(
    "make_env, extra",
    [
        (lambda: ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": lambda o, a, no, i: float(no[0])}), {}),
        (lambda: gym.make("RandomWalk-v0"), {}),
        (
            lambda: ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": lambda o, a, no, i: float(no[0])}),
            dict(critic_diversity_coef=0.5),
        ),
    ],
    ids=["box", "discrete", "box-edac"],
)
def test_shared_trunks_learn_and_round_trip(make_env, extra, tmp_path):
    policy_kwargs = dict(net_arch=[32], share_critic_trunk=True, share_actor_trunk=True, n_critics=3)
    model = MRF(
        "MlpPolicy", make_env(), learning_starts=50, batch_size=32, policy_kwargs=policy_kwargs, seed=0, **extra
    )
    model.learn(120)
    assert th.isfinite(th.cat([p.flatten() for p in model.policy.parameters()])).all()
    model.save(tmp_path / "model")
    loaded = MRF.load(tmp_path / "model", env=make_env())
    assert loaded.critic.shared_trunk and loaded.policy.actor.trunk is not None
    obs = loaded.observation_space.sample()
    assert (loaded.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]).all()


@pytest.mark.parametrize("shared_trunk", [False, True])
def test_target_min_q_at_several_actions_is_the_target_rows_min_q(shared_trunk):
    from sb3_mrf.mrf.policies import ComponentCritics

    critics = ComponentCritics(5, 2, 1, [16, 16], n_components=4, n_critics=3, activation_fn=th.nn.ReLU,
                               shared_trunk=shared_trunk)  # fmt: skip
    features, actions = th.randn(7, 5), th.rand(4, 7, 2) * 2 - 1  # [B, F], [N, B, A]
    expected = th.stack([critics.min_q(features, actions[n])[-1] for n in range(4)])  # [N, B]
    th.testing.assert_close(critics.target_min_q_at(features, actions), expected)


# --- model.actor: pi_o with SAC's Actor surface ----------------------------------------------------------------


def actor_model(env_id: str) -> MRF:
    env = gym.make(env_id)
    if env_id == "Pendulum-v1":
        env = ShapingRewardWrapper(env, {"upright": lambda obs, action, next_obs, info: float(next_obs[0])})
    return MRF("MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), learning_starts=20, batch_size=16, seed=0)


def observations_of(model: MRF) -> np.ndarray:
    return np.stack([model.observation_space.sample() for _ in range(6)])


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "RandomWalk-v0"])
def test_model_actor_is_pi_o_as_sacs_actor_reads_it(env_id):
    model = actor_model(env_id).learn(60)
    observations = observations_of(model)
    obs_tensor, _ = model.policy.obs_to_tensor(observations)
    with th.no_grad():
        th.testing.assert_close(
            model.actor(obs_tensor, deterministic=True), model.policy.component_action(obs_tensor, -1, True)
        )
        th.manual_seed(1)
        action, log_prob = model.actor.action_log_prob(obs_tensor)
        outputs = model.policy.actor(model.policy.actor_features(obs_tensor))
    assert log_prob.shape == (len(observations),)
    if model.policy.discrete:
        expected = outputs[-1].gather(-1, action.unsqueeze(-1)).squeeze(-1)  # log pi_o(a|s) of the drawn actions
    else:
        pre_tanh = th.atanh(action.clamp(-1 + 1e-6, 1 - 1e-6))
        expected = squashed_gaussian_log_prob(pre_tanh, outputs[0][-1], outputs[1][-1])
    th.testing.assert_close(log_prob, expected, rtol=1e-3, atol=1e-3)
    np.testing.assert_array_equal(
        model.actor.predict(observations, deterministic=True)[0], model.predict(observations, deterministic=True)[0]
    )
    assert model.actor.features_extractor is model.policy.actor.features_extractor
    assert model.actor.optimizer is model.policy.actor.optimizer


def test_model_actor_is_a_view_that_training_moves_not_a_copy():
    model = actor_model("Pendulum-v1").learn(30)
    actor = model.actor
    observations = observations_of(model)
    before = actor.predict(observations, deterministic=True)[0]
    model.learn(60, reset_num_timesteps=False)
    after = actor.predict(observations, deterministic=True)[0]
    assert not np.allclose(before, after)
    np.testing.assert_array_equal(after, model.predict(observations, deterministic=True)[0])


def test_model_actor_predicts_pi_o_while_an_auxiliary_is_acting():
    model = actor_model("Pendulum-v1").learn(60)
    observations = observations_of(model)
    with model.policy.acting_as(0):
        auxiliary = model.predict(observations, deterministic=True)[0]
        target = model.actor.predict(observations, deterministic=True)[0]
    np.testing.assert_array_equal(target, model.predict(observations, deterministic=True)[0])
    assert not np.allclose(auxiliary, target)


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "RandomWalk-v0"])
def test_model_actor_saves_and_loads_as_sacs_actor_does(tmp_path, env_id):
    model = actor_model(env_id).learn(60)
    observations = observations_of(model)
    expected = model.actor.predict(observations, deterministic=True)[0]
    model.actor.save(tmp_path / "actor.pkl")
    loaded = type(model.actor).load(tmp_path / "actor.pkl", device="cpu")
    np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], expected)
    assert loaded.device == th.device("cpu")


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "RandomWalk-v0"])
def test_scheduled_components_act_at_their_mode_where_asked_and_sample_elsewhere(env_id):
    # Scheduled behaviour under auxiliary_at_mode: the auxiliaries' sub-envs act at the mode, pi_o's sample.
    model = actor_model(env_id).learn(60)
    observations = np.repeat(observations_of(model)[:1], 64, axis=0)  # one state, so samples can only differ by noise
    components = th.as_tensor(np.arange(64) % model.policy.n_components)
    at_mode = components != model.n_auxiliary
    with model.policy.acting_as(components, at_mode):
        first, second = (model.predict(observations)[0] for _ in range(2))  # predict samples: deterministic=False
    with model.policy.acting_as(components):
        modes = model.predict(observations, deterministic=True)[0]
        sampled = model.predict(observations)[0]
    mask = at_mode.numpy()
    np.testing.assert_array_equal(first[mask], modes[mask])
    np.testing.assert_array_equal(second[mask], modes[mask])
    assert not np.array_equal(first[~mask], second[~mask])  # pi_o still explores
    assert not np.array_equal(sampled, modes)  # without at_mode, every component samples
