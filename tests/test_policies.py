"""MRF's batched networks compute what separate networks would."""

import gymnasium as gym
import pytest
import torch as th
from torch import nn

from sb3_mrf import MRF, ShapingRewardWrapper
from sb3_mrf.mrf.policies import BatchedLinear, ComponentActors, ComponentCritics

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
    assert loaded.critic.shared_trunk and loaded.actor.trunk is not None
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
