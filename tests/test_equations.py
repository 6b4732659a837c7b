"""The paper's equations as MRF computes them, on hand-built batches: Eq. 6 (critic targets), Eq. 7 (auxiliary
policies), Eq. 8 (the target policy's bound, with alpha_o), Eq. 9 (temperatures), n = 0 as SB3's SAC, and
lambda_weights as the lambda the losses use.

Each expected value is computed here, step by step, from the networks' outputs (docs/mrf.md, "Where each
equation lives"), not by the function under test.
"""

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import torch.distributions.normal
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBufferSamples
from stable_baselines3.common.logger import configure

from sb3_mrf import MRF, ShapingRewardWrapper
from sb3_mrf.buffers import MultiRewardReplayBufferSamples
from sb3_mrf.mrf.mrf import CategoricalOutputs

TINY = dict(learning_starts=64, batch_size=32, seed=0, policy_kwargs=dict(net_arch=[32]))
BATCH_SIZE = 6
# Pendulum-v1 observations are (cos theta, sin theta, theta dot).
PENDULUM_SHAPING = {
    "upright": lambda obs, action, next_obs, info: float(next_obs[0]),
    "slow": lambda obs, action, next_obs, info: -abs(float(next_obs[2])),
}


def make_model(env: Any, **kwargs: Any) -> MRF:
    """The paper's form, whose equations these tests check by hand (``transfer`` in ``kwargs`` overrides it)."""
    policy_kwargs = {**TINY["policy_kwargs"], **kwargs.pop("policy_kwargs", {})}
    model = MRF("MlpPolicy", env, **{**TINY, "transfer": "paper", **kwargs, "policy_kwargs": policy_kwargs})
    model.set_logger(configure(folder=None, format_strings=[]))
    return model


def set_temperatures(model: MRF, temperatures: list[float]) -> th.Tensor:
    """A different learned ``alpha_c`` per component, so that a test sees which one each equation reads."""
    with th.no_grad():
        model.log_ent_coef.copy_(th.log(th.tensor(temperatures)))
    return model._ent_coefs()


def hand_built_batch(model: MRF, seed: int = 0) -> MultiRewardReplayBufferSamples:
    """Random transitions of the model's spaces, one of them terminal, with a distinct value for every reward."""
    generator = np.random.default_rng(seed)
    model.observation_space.seed(seed)
    model.action_space.seed(seed)

    def stack(space: gym.Space) -> th.Tensor:
        return th.as_tensor(np.stack([space.sample() for _ in range(BATCH_SIZE)]), dtype=th.float32)

    actions = stack(model.action_space)
    n_shaping = len(model.shaping_names)
    return MultiRewardReplayBufferSamples(
        observations=stack(model.observation_space),
        actions=actions.view(BATCH_SIZE, -1),
        next_observations=stack(model.observation_space),
        dones=th.tensor([[0.0], [1.0], [0.0], [0.0], [1.0], [0.0]]),
        rewards=th.as_tensor(generator.normal(size=(BATCH_SIZE, 1)), dtype=th.float32),
        shaping_rewards=th.as_tensor(generator.normal(size=(BATCH_SIZE, n_shaping)) * 3, dtype=th.float32),
    )


def move_target_critics(model: MRF) -> None:
    """Target critics unlike the critics (at construction they are copies), so a test sees which Eq. 6 reads."""
    generator = th.Generator().manual_seed(1)
    with th.no_grad():
        for parameter in model.critic_target.parameters():
            parameter.add_(0.3 * th.randn(parameter.shape, generator=generator))


def shaping_of(model: MRF, data: MultiRewardReplayBufferSamples) -> list[th.Tensor]:
    """``f_c`` for every component, by name: its shaping reward, 0 for ``original`` and ``target`` (Eq. 6)."""
    columns = dict(zip(model.shaping_names, data.shaping_rewards.T, strict=True))
    return [columns.get(name, th.zeros(BATCH_SIZE)) for name in model.component_names]


def fixed_normal_noise(shape: tuple[int, ...]) -> th.Tensor:
    """Standard-normal stand-in that depends only on the trailing ``[B, A]``: every sampler gets the same noise."""
    batch_size, action_dim = shape[-2:]
    noise = 1.3 * th.sin(1.7 * th.arange(batch_size * action_dim, dtype=th.float32) + 0.5)
    return noise.view(batch_size, action_dim).expand(shape)


@pytest.fixture
def fixed_noise(monkeypatch):
    """MRF's (``th.randn_like``) and SB3's (``Normal.rsample``) Gaussian samples both draw ``fixed_normal_noise``."""
    monkeypatch.setattr(th, "randn_like", lambda tensor: fixed_normal_noise(tensor.shape).to(tensor))
    monkeypatch.setattr(
        torch.distributions.normal,
        "_standard_normal",
        lambda shape, dtype, device: fixed_normal_noise(tuple(shape)).to(dtype=dtype, device=device),
    )


def squashed_sample(mean: th.Tensor, log_std: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """
    A tanh-squashed Gaussian sample ``tanh(u)`` at the fixed noise, its log-probability with torch's Normal, in
    float64 (the naive ``log(1 - tanh(u)^2)`` loses digits in float32), and ``u``.
    """
    mean, log_std = mean.double(), log_std.double()
    pre_tanh = mean + log_std.exp() * fixed_normal_noise(mean.shape).double()
    log_prob = th.distributions.Normal(mean, log_std.exp()).log_prob(pre_tanh) - th.log(1 - th.tanh(pre_tanh) ** 2)
    return th.tanh(pre_tanh).float(), log_prob.sum(dim=-1), pre_tanh


# --- Eq. 6: every component's critic target -------------------------------------------------------------------


def test_discrete_critic_targets_are_r_o_plus_each_components_shaping_and_its_own_soft_bootstrap():
    model = make_model(gym.make("RandomWalk-v0"), original_reward_auxiliary=True, gamma=0.9)
    ent_coef = set_temperatures(model, [0.5, 1.0, 2.0, 0.3, 0.7])
    move_target_critics(model)
    data = hand_built_batch(model)
    features = model.policy.features(data.observations)
    next_features = model.policy.features(data.next_observations, critic=model.critic_target)
    loss, logged = model._critic_loss(data, features.critic, next_features, ent_coef)
    assert logged == {}

    with th.no_grad():
        next_log_probs = model.policy.actor(next_features.actor)  # [C, B, n]
        next_q = model.critic_target(next_features.critic).min(dim=1).values  # [C, B, n]
        current_q = model.critic(features.critic)  # [C, K, B, n]
    expected = 0.0
    for c, shaping in enumerate(shaping_of(model, data)):
        probs = next_log_probs[c].exp()
        soft_value = (probs * (next_q[c] - ent_coef[c] * next_log_probs[c])).sum(dim=-1)  # exact over a'
        target = data.rewards[:, 0] + shaping + 0.9 * (1 - data.dones[:, 0]) * soft_value
        for k in range(model.policy.n_critics):
            taken = current_q[c, k].gather(-1, data.actions.long()).squeeze(-1)
            expected += 0.5 * (taken - target).pow(2).mean()
    assert loss.item() == pytest.approx(float(expected), rel=1e-6)


def test_box_critic_targets_are_r_o_plus_each_components_shaping_and_its_own_soft_bootstrap(fixed_noise):
    model = make_model(ShapingRewardWrapper(gym.make("Pendulum-v1"), PENDULUM_SHAPING), original_reward_auxiliary=True)
    ent_coef = set_temperatures(model, [0.5, 2.0, 0.3, 0.7])
    move_target_critics(model)
    data = hand_built_batch(model)
    features = model.policy.features(data.observations)
    next_features = model.policy.features(data.next_observations, critic=model.critic_target)
    loss, _ = model._critic_loss(data, features.critic, next_features, ent_coef)

    with th.no_grad():
        next_mean, next_log_std = model.policy.actor(next_features.actor)  # [C, B, A]
        current_q = model.critic(features.critic, data.actions)  # [C, K, B]
        expected = 0.0
        for c, shaping in enumerate(shaping_of(model, data)):
            next_action, next_log_prob, _ = squashed_sample(next_mean[c], next_log_std[c])  # a' ~ pi_c(.|s')
            next_q = model.critic_target(next_features.critic, next_action).min(dim=1).values[c]  # [B]
            target = (
                data.rewards[:, 0]
                + shaping
                + model.gamma * (1 - data.dones[:, 0]) * (next_q - ent_coef[c] * next_log_prob)
            )
            expected += 0.5 * (current_q[c] - target).pow(2).mean(dim=1).sum()
    assert loss.item() == pytest.approx(float(expected), rel=1e-5)


def test_the_edac_term_enters_the_critic_loss_scaled_by_its_coefficient():
    env = ShapingRewardWrapper(gym.make("Pendulum-v1"), PENDULUM_SHAPING)
    data = hand_built_batch(make_model(env))

    def critic_loss(coefficient: float) -> tuple[float, float | None]:
        model = make_model(env, critic_diversity_coef=coefficient, policy_kwargs=dict(n_critics=3))
        features = model.policy.features(data.observations)
        th.manual_seed(0)  # the bootstrap's samples
        loss, logged = model._critic_loss(
            data, features.critic, model.policy.features(data.next_observations, critic=model.critic_target), th.ones(3)
        )
        return loss.item(), logged["critic_diversity"].item() if "critic_diversity" in logged else None

    plain, _ = critic_loss(0.0)
    with_edac, diversity = critic_loss(0.25)
    assert with_edac == pytest.approx(plain + 0.25 * diversity, rel=1e-6)
    assert diversity != pytest.approx(0.0)


# --- Eq. 7: the auxiliary policies ----------------------------------------------------------------------------


@pytest.mark.parametrize("original_reward_auxiliary", [False, True])
def test_discrete_auxiliary_policy_loss_is_sac_per_auxiliary_and_leaves_pi_o_out(original_reward_auxiliary: bool):
    model = make_model(gym.make("RandomWalk-v0"), original_reward_auxiliary=original_reward_auxiliary)
    ent_coef = set_temperatures(model, [0.5, 1.0, 2.0, 0.3, 0.7][-len(model.component_names) :])
    features = model.policy.features(hand_built_batch(model).observations)
    soft_values, _, _ = model._soft_state_values(features, model.critic, ent_coef)
    loss = model._auxiliary_policy_loss(soft_values)

    with th.no_grad():
        log_probs = model.policy.actor(features.actor)  # [C, B, n]
        q_values = model.critic(features.critic).min(dim=1).values  # [C, B, n]
    # E_s E_{a ~ pi_i}[alpha_i log pi_i(a|s) - min_k Q_i(s, a)], exact over a, for the auxiliaries only
    expected = sum(
        (log_probs[i].exp() * (ent_coef[i] * log_probs[i] - q_values[i])).sum(dim=-1).mean()
        for i in range(model.n_auxiliary)
    )
    assert loss.item() == pytest.approx(float(expected), rel=1e-6)


def test_box_auxiliary_policy_loss_is_sac_per_auxiliary(fixed_noise):
    model = make_model(ShapingRewardWrapper(gym.make("Pendulum-v1"), PENDULUM_SHAPING))
    ent_coef = set_temperatures(model, [0.5, 2.0, 0.7])
    features = model.policy.features(hand_built_batch(model).observations)
    loss = model._auxiliary_policy_loss(model._soft_state_values(features, model.critic, ent_coef)[0])

    with th.no_grad():
        mean, log_std = model.policy.actor(features.actor)  # [C, B, A]
        expected = 0.0
        for i in range(model.n_auxiliary):
            action, log_prob, _ = squashed_sample(mean[i], log_std[i])  # a ~ pi_i(.|s), reparameterised
            q_value = model.critic(features.critic, action).min(dim=1).values[i]
            expected += (ent_coef[i] * log_prob - q_value).mean()
    assert loss.item() == pytest.approx(float(expected), rel=1e-5)


def test_without_auxiliary_components_pi_o_takes_sacs_policy_loss():
    model = make_model(ShapingRewardWrapper(gym.make("CartPole-v1"), {}))
    features = model.policy.features(hand_built_batch(model).observations)
    soft_values, _, _ = model._soft_state_values(features, model.critic, model._ent_coefs())
    assert model._auxiliary_policy_loss(soft_values).item() == pytest.approx(-soft_values[0].mean().item())


# --- Eq. 9: the temperatures ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make_env", "target_entropy"),
    [
        (lambda: gym.make("RandomWalk-v0"), 0.5 * math.log(2)),  # a fraction of log |A|
        (lambda: ShapingRewardWrapper(gym.make("Pendulum-v1"), PENDULUM_SHAPING), -1.0),  # -dim(A)
    ],
)
def test_each_temperature_follows_sacs_rule_on_its_own_policys_log_probabilities(make_env, target_entropy, fixed_noise):
    model = make_model(make_env())
    assert model.target_entropy == pytest.approx(target_entropy)
    ent_coef = set_temperatures(model, [0.5, 1.0, 2.0, 0.7][-len(model.component_names) :])
    features = model.policy.features(hand_built_batch(model).observations)
    _, expected_log_prob, _ = model._soft_state_values(features, model.critic, ent_coef)
    model._temperature_loss(expected_log_prob).backward()

    with th.no_grad():
        if model.policy.discrete:
            log_probs = model.policy.actor(features.actor)  # [C, B, n]
            own_log_prob = (log_probs.exp() * log_probs).sum(dim=-1)  # E_{a ~ pi_c} log pi_c(a|s) [C, B]
        else:
            mean, log_std = model.policy.actor(features.actor)
            own_log_prob = th.stack([squashed_sample(mean[c], log_std[c])[1] for c in range(len(mean))])  # [C, B]
    # d/d log alpha_c of -log alpha_c (log pi_c(a|s) + H_target), a ~ pi_c
    expected_grad = -(own_log_prob + target_entropy).mean(dim=1).float()  # [C]
    th.testing.assert_close(model.log_ent_coef.grad, expected_grad, rtol=1e-5, atol=1e-6)


# --- Eq. 8: the target policy's bound, and lambda -------------------------------------------------------------


def hand_fusion(aux_q: np.ndarray, target_q: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Eq. 1-4 and 2 at one point, in float64: pivot ``p = argmax |Q_i|``, ``w_j = z`` in order off the pivot,
    ``w_p`` from ``sum_i w_i Q_i = Q_o``; ``lambda_i = |w_i| / sum |w|``, ``q_i = Q_i sign(w_i) sum |w|``.
    """
    pivot = int(np.argmax(np.abs(aux_q)))
    others = [j for j in range(len(aux_q)) if j != pivot]
    weights = np.zeros(len(aux_q))
    weights[others] = z
    weights[pivot] = (target_q - np.dot(z, aux_q[others])) / aux_q[pivot]
    assert np.dot(weights, aux_q) == pytest.approx(target_q)
    total = np.abs(weights).sum()
    return np.abs(weights) / total, aux_q * np.sign(weights) * total


@pytest.mark.parametrize("kl_coef", [1.0, 3.0])
def test_discrete_distillation_bound_by_hand_divides_every_q_i_by_alpha_o(kl_coef: float):
    model = make_model(gym.make("RandomWalk-v0"), kl_coef=kl_coef)
    # alpha_o differs from every auxiliary temperature, so dividing by any alpha_i would change the bound
    ent_coef = set_temperatures(model, [0.5, 1.0, 2.0, 0.3])
    features = model.policy.features(hand_built_batch(model).observations)
    log_probs = model.policy.actor(features.actor)  # [C, B, n]
    bound, _, diagnostics = model.distillation.terms(features, CategoricalOutputs(log_probs), ent_coef)

    with th.no_grad():
        log_pi = model.policy.actor(features.actor).double().numpy()  # [C, B, n]
        q_values = model.critic(features.critic).min(dim=1).values.double().numpy()  # [C, B, n]
        z = model.lambda_net(features.critic).double().numpy()  # [m - 1, B, n]

    def expected_bound(alpha: float) -> tuple[float, np.ndarray]:
        per_state, mode_lambdas = [], []
        for b in range(BATCH_SIZE):
            pi_o = np.exp(log_pi[-1, b])  # [n]
            fused = [hand_fusion(q_values[:-1, b, a], q_values[-1, b, a], z[:, b, a]) for a in range(len(pi_o))]
            lambdas = np.stack([lam for lam, _ in fused], axis=1)  # [m, n]
            scaled = np.stack([q for _, q in fused], axis=1)  # [m, n]
            mode_lambda = lambdas @ pi_o  # lambda at a_bar: weighted by pi_o(a|s) [m]
            kl = (pi_o * (log_pi[-1, b] - log_pi[:-1, b])).sum(axis=1)  # KL(pi_o || pi_i) [m]
            mixture = np.log((lambdas * np.exp(log_pi[:-1, b] - scaled / alpha)).sum(axis=0))  # [n]
            per_state.append(kl_coef * mode_lambda @ kl + pi_o @ mixture)
            mode_lambdas.append(mode_lambda)
        return float(np.mean(per_state)), np.mean(mode_lambdas, axis=0)

    expected, expected_lambda = expected_bound(float(ent_coef[-1]))
    assert bound.item() == pytest.approx(expected, rel=1e-5)
    np.testing.assert_allclose(diagnostics["lambda"].numpy(), expected_lambda, rtol=1e-5)
    for alpha in ent_coef[:-1]:
        assert expected_bound(float(alpha))[0] != pytest.approx(expected, rel=1e-3)


def test_box_distillation_bound_with_one_auxiliary_is_sacs_objective_on_q_o_at_alpha_o(fixed_noise):
    # m = 1: lambda = 1 and q_1 = Q_o, so Eq. 8 is KL(pi_o || pi_1) + E_{a ~ pi_o}[log pi_1(a|s) - Q_o(s, a) / alpha_o]
    model = make_model(ShapingRewardWrapper(gym.make("Pendulum-v1"), {"upright": PENDULUM_SHAPING["upright"]}))
    ent_coef = set_temperatures(model, [0.4, 1.5])
    features = model.policy.features(hand_built_batch(model).observations)
    _, _, outputs = model._soft_state_values(features, model.critic, ent_coef)
    bound, _, diagnostics = model.distillation.terms(features, outputs, ent_coef)

    with th.no_grad():
        mean, log_std = model.policy.actor(features.actor)  # [C, B, A]
        action, _, pre_tanh = squashed_sample(mean[-1], log_std[-1])  # a ~ pi_o(.|s)
        aux = th.distributions.Normal(mean[0].double(), log_std[0].double().exp())
        target = th.distributions.Normal(mean[-1].double(), log_std[-1].double().exp())
        kl = th.distributions.kl_divergence(target, aux).sum(dim=-1)  # the tanh cancels in a KL
        aux_log_prob = (aux.log_prob(pre_tanh) - th.log(1 - th.tanh(pre_tanh) ** 2)).sum(dim=-1)
        target_q = model.critic(features.critic, action).min(dim=1).values[-1]
    expected = (kl + aux_log_prob - target_q / ent_coef[-1]).mean()
    assert bound.item() == pytest.approx(expected.item(), rel=1e-5)
    np.testing.assert_allclose(diagnostics["lambda"].numpy(), [1.0])


@pytest.mark.parametrize("fusion", ["q", "advantage"])
@pytest.mark.parametrize("make_env", [lambda: gym.make("RandomWalk-v0"), lambda: ShapingRewardWrapper(
    gym.make("Pendulum-v1"), {**PENDULUM_SHAPING, "third": lambda obs, action, next_obs, info: float(next_obs[1])}
)], ids=["discrete", "box"])  # fmt: skip
def test_lambda_weights_are_the_lambda_the_distillation_loss_uses(make_env, fusion: str):
    model = make_model(make_env(), fusion=fusion)
    model.learn(TINY["learning_starts"] + 20)  # trained a little, and the advantage scale set
    observations = hand_built_batch(model).observations
    for observation in observations:
        features = model.policy.features(observation.unsqueeze(0))
        ent_coef = model._ent_coefs()
        _, _, outputs = model._soft_state_values(features, model.critic, ent_coef)
        # The loss moves the advantage scale before it fuses; lambda_weights reads the scale it left
        _, _, diagnostics = model.distillation.terms(features, outputs, ent_coef)
        np.testing.assert_allclose(model.lambda_weights(observation.numpy())[0], diagnostics["lambda"], rtol=1e-5)


# --- n = 0 is SAC ---------------------------------------------------------------------------------------------


def copy_sac_into_mrf(sac: SAC, mrf: MRF) -> None:
    """SAC's actor and critics, layer by layer, into MRF's one-component batched networks (``x @ W + b``)."""
    with th.no_grad():
        hidden, _, head = mrf.policy.actor.net
        hidden.weight[0].copy_(sac.actor.latent_pi[0].weight.T)
        hidden.bias[0, 0].copy_(sac.actor.latent_pi[0].bias)
        head.weight[0].copy_(th.cat([sac.actor.mu.weight, sac.actor.log_std.weight]).T)  # [mean, log std]
        head.bias[0, 0].copy_(th.cat([sac.actor.mu.bias, sac.actor.log_std.bias]))
        for mrf_critic, sac_critic in ((mrf.critic, sac.critic), (mrf.critic_target, sac.critic_target)):
            for member, q_network in enumerate(sac_critic.q_networks):
                for mrf_layer, sac_layer in zip(mrf_critic.q_net[::2], q_network[::2], strict=True):
                    mrf_layer.weight[member].copy_(sac_layer.weight.T)
                    mrf_layer.bias[member, 0].copy_(sac_layer.bias)


def test_without_shaping_one_gradient_step_is_sb3_sacs_from_the_same_weights(fixed_noise):
    settings = dict(learning_starts=0, batch_size=BATCH_SIZE, seed=0, policy_kwargs=dict(net_arch=[32]))
    mrf = make_model(ShapingRewardWrapper(gym.make("Pendulum-v1"), {}), **settings)
    sac = SAC("MlpPolicy", gym.make("Pendulum-v1"), **settings)
    sac.set_logger(configure(folder=None, format_strings=[]))
    copy_sac_into_mrf(sac, mrf)
    data = hand_built_batch(mrf)
    mrf.replay_buffer.sample = lambda *args, **kwargs: data
    sac_data = ReplayBufferSamples(data.observations, data.actions, data.next_observations, data.dones, data.rewards)
    sac.replay_buffer.sample = lambda *args, **kwargs: sac_data

    mrf.train(gradient_steps=1, batch_size=BATCH_SIZE)
    sac.train(gradient_steps=1, batch_size=BATCH_SIZE)

    # SB3's tanh correction adds 1e-6 inside its log; MRF's is exact. That is all that differs.
    for key in ("critic_loss", "actor_loss", "ent_coef_loss"):
        assert mrf.logger.name_to_value[f"train/{key}"] == pytest.approx(
            sac.logger.name_to_value[f"train/{key}"], rel=1e-4, abs=1e-6
        ), key
    hidden, _, head = mrf.policy.actor.net
    th.testing.assert_close(hidden.weight.grad[0], sac.actor.latent_pi[0].weight.grad.T, rtol=1e-5, atol=1e-6)
    sac_head_grad = th.cat([sac.actor.mu.weight.grad, sac.actor.log_std.weight.grad]).T
    th.testing.assert_close(head.weight.grad[0], sac_head_grad, rtol=1e-5, atol=1e-6)
    th.testing.assert_close(mrf.log_ent_coef.grad, sac.log_ent_coef.grad, rtol=1e-4, atol=1e-7)
    th.testing.assert_close(mrf.log_ent_coef, sac.log_ent_coef, rtol=1e-5, atol=1e-7)
    # The critics' step and the Polyak update: the same weights after it
    for mrf_critic, sac_critic in ((mrf.critic, sac.critic), (mrf.critic_target, sac.critic_target)):
        for member, q_network in enumerate(sac_critic.q_networks):
            for mrf_layer, sac_layer in zip(mrf_critic.q_net[::2], q_network[::2], strict=True):
                th.testing.assert_close(mrf_layer.weight[member], sac_layer.weight.T, rtol=1e-5, atol=1e-7)
                th.testing.assert_close(mrf_layer.bias[member, 0], sac_layer.bias, rtol=1e-5, atol=1e-7)
