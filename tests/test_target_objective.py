"""``TransferConfig(objective="sac")``: pi_o learns SAC's loss on Q_o; lambda, Eq. 5 and the fusion are diagnostics."""

import copy
import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_mrf import MRF, ShapingRewardWrapper, TransferConfig
from sb3_mrf.mrf.transfer import critic_guidance, guided_distillation_loss

# A fixed temperature: no Eq. 9 step, so that one update's gradients depend on the policies and critics alone.
TINY = dict(policy_kwargs=dict(net_arch=[16]), learning_starts=20, batch_size=32, buffer_size=2_000, ent_coef=0.2)


def _small_action(obs: Any, action: Any, next_obs: Any, info: Any) -> float:
    return -float(np.square(action).sum())


def _upright(obs: Any, action: Any, next_obs: Any, info: Any) -> float:
    return float(next_obs[0])


def make_env(env_id: str) -> gym.Env:
    env = gym.make(env_id)
    if env_id == "Pendulum-v1":
        env = ShapingRewardWrapper(env, {"small_action": _small_action, "upright": _upright})
    return env


def pi_o_gradients_of_one_update(model: MRF) -> list[th.Tensor]:
    """pi_o's slice of every actor parameter's gradient in one ``train`` step, from a fixed batch and noise."""
    np.random.seed(0)  # the replay buffer's draw
    th.manual_seed(0)  # the policies' samples
    model.train(gradient_steps=1, batch_size=32)
    # components on the leading axis
    return [parameter.grad[-1].clone() for parameter in model.policy.actor.parameters()]


def lambda_parameters(model: MRF) -> list[th.Tensor]:
    return [parameter.detach().clone() for parameter in model.lambda_net.parameters()]


class Snapshot:
    """Everything one ``train`` step changes, to run the same step twice."""

    def __init__(self, model: MRF):
        self.model = model
        self.policy = copy.deepcopy(model.policy.state_dict())
        self.optimizers = [copy.deepcopy(optimizer.state_dict()) for optimizer in self._optimizers()]
        self.n_updates = model._n_updates

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [self.model.actor.optimizer, self.model.critic.optimizer, self.model.lambda_net.optimizer]

    def restore(self) -> None:
        self.model.policy.load_state_dict(self.policy)
        for optimizer, state in zip(self._optimizers(), self.optimizers, strict=True):
            optimizer.load_state_dict(copy.deepcopy(state))
        self.model._n_updates = self.n_updates


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
@pytest.mark.parametrize("diagnostic_step", [True, False])
def test_under_sac_the_lambda_calculator_does_not_move_pi_o(env_id, diagnostic_step):
    def pi_o_gradient_shift_when_lambda_moves(objective: str) -> float:
        model = MRF("MlpPolicy", make_env(env_id), transfer=dict(objective=objective), seed=0, **TINY).learn(60)
        # learn(60) has made 40 updates: update 40 is a diagnostic step at interval 8, and not at 7.
        model.transfer = dataclasses.replace(model.transfer, diagnostic_interval=8 if diagnostic_step else 7)
        snapshot = Snapshot(model)
        gradients = pi_o_gradients_of_one_update(model)
        snapshot.restore()
        with th.no_grad():
            for parameter in model.lambda_net.parameters():
                parameter.add_(0.5 * th.randn_like(parameter))
        moved = pi_o_gradients_of_one_update(model)
        return max((a - b).abs().max().item() for a, b in zip(gradients, moved, strict=True))

    assert pi_o_gradient_shift_when_lambda_moves("sac") == 0.0
    # The check can fail: under Eq. 8, lambda weighs pi_o's loss at every step.
    assert pi_o_gradient_shift_when_lambda_moves("bound") > 1e-6


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
def test_under_sac_pi_o_takes_sacs_loss_on_q_o(env_id):
    model = MRF("MlpPolicy", make_env(env_id), seed=0, **TINY).learn(60)
    features = model.policy.features(model.replay_buffer.sample(32).observations)
    soft_values, _, _ = model._soft_state_values(features, model.critic, model._ent_coefs())  # [C, B]
    sac_loss = model._auxiliary_policy_loss(soft_values)
    model.transfer = dataclasses.replace(model.transfer, objective="bound")
    auxiliaries_only = model._auxiliary_policy_loss(soft_values)
    # E_s E_{a ~ pi_o}[alpha_o log pi_o(a|s) - min_k Q_o(s, a)] on top of Eq. 7
    assert (sac_loss - auxiliaries_only).item() == pytest.approx(-soft_values[-1].mean().item(), rel=1e-6)


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
@pytest.mark.parametrize("guide_preferred", [True, False])
def test_under_sac_and_guided_the_loss_is_sacs_plus_exactly_the_guides_pull(env_id, guide_preferred):
    model = MRF("MlpPolicy", make_env(env_id), transfer="guided", seed=0, **TINY).learn(60)
    if not guide_preferred:
        # Every auxiliary policy a copy of pi_o: Q_o rates their actions as pi_o's, so no state is guided.
        with th.no_grad():
            for parameter in model.policy.actor.parameters():
                parameter[:-1] = parameter[-1:]
    data = model.replay_buffer.sample(32)
    features = model.policy.features(data.observations)
    ent_coef = model._ent_coefs()
    _, _, outputs = model._soft_state_values(features, model.critic, ent_coef)
    off_diagnostic_step = 1
    assert not model._distils_at(off_diagnostic_step)  # so that the pull is all that SAC's loss gets
    diagnostics: dict[str, th.Tensor] = {}
    ratings = model.rate_component_actions(features, outputs)
    pull = model._transfer_losses(data, outputs, ratings, diagnostics)["guidance_loss"]
    assert "lambda" not in diagnostics and "guided_fraction" in diagnostics

    with th.no_grad():
        if env_id == "Pendulum-v1":
            std = outputs.log_std.exp()
            target = th.distributions.Normal(outputs.mean[-1], std[-1])
            auxiliaries = [th.distributions.Normal(outputs.mean[i], std[i]) for i in range(model.n_auxiliary)]
            kl = th.stack([th.distributions.kl_divergence(target, aux).sum(dim=-1) for aux in auxiliaries])  # [m, B]
        else:
            log_probs = outputs.log_probs
            kl = (log_probs[-1].exp() * (log_probs[-1] - log_probs[:-1])).sum(dim=-1)  # [m, B]
        guidance = critic_guidance(model.rate_component_actions(features, outputs), model.transfer.guide_coef)
    assert pull.item() == pytest.approx(guided_distillation_loss(kl, guidance).item(), rel=1e-5, abs=1e-7)
    if guide_preferred:
        assert pull.item() > 0.0
    else:
        assert pull.item() == 0.0  # the loss is exactly SAC's


def test_the_lambda_calculator_learns_on_diagnostic_steps_only():
    # learning_starts=40 with 40 steps: learn sets up the logger and buffer, and makes no update.
    kwargs = {**TINY, "learning_starts": 40}
    transfer = TransferConfig.paper(objective="sac", diagnostic_interval=5)
    model = MRF("MlpPolicy", "RandomWalk-v0", transfer=transfer, seed=0, **kwargs)
    model.learn(40)
    assert model._n_updates == 0
    changed_at = []
    for step in range(12):
        before = lambda_parameters(model)
        model.train(gradient_steps=1, batch_size=32)
        if any(not th.equal(a, b) for a, b in zip(before, lambda_parameters(model), strict=True)):
            changed_at.append(step)
    assert changed_at == [0, 5, 10]
    assert {"lambda", "similarity"} <= set(model.fusion_stats)
    assert "guided_fraction" not in model.fusion_stats  # the paper's form: no guide


def test_under_sac_and_guided_lambda_stays_in_the_diagnostics_between_diagnostic_steps():
    kwargs = {**TINY, "learning_starts": 40}
    model = MRF("MlpPolicy", "RandomWalk-v0", transfer="guided", seed=0, **kwargs)
    model.learn(40)
    model.train(gradient_steps=1, batch_size=32)  # update 0: a diagnostic step
    lambda_at_diagnostic_step = model.fusion_stats["lambda"].copy()
    model.train(gradient_steps=3, batch_size=32)
    np.testing.assert_array_equal(model.fusion_stats["lambda"], lambda_at_diagnostic_step)
    assert np.isfinite(model.fusion_stats["guided_fraction"])
    assert len(model.lambda_weights(np.eye(7, dtype=np.float32)[1:3])) == 2


def test_the_objective_and_diagnostic_interval_survive_save_and_load(tmp_path):
    transfer = TransferConfig.paper(objective="sac", diagnostic_interval=17)  # the paper's form has "bound"
    model = MRF("MlpPolicy", "RandomWalk-v0", transfer=transfer, seed=0, **TINY)
    model.save(tmp_path / "model")
    loaded = MRF.load(tmp_path / "model", env=gym.make("RandomWalk-v0"))
    assert (loaded.transfer.objective, loaded.transfer.diagnostic_interval) == ("sac", 17)


@pytest.mark.parametrize("env_id", ["RandomWalk-v0", "Pendulum-v1"])
@pytest.mark.parametrize("transfer", ["paper", "guided"])
def test_learning_under_the_sac_objective(env_id, transfer):
    config = TransferConfig.from_argument(transfer)
    config = dataclasses.replace(config, objective="sac", diagnostic_interval=50)
    model = MRF("MlpPolicy", make_env(env_id), transfer=config, seed=0, **TINY)
    model.learn(300)
    assert model._n_updates == 280
    report = model.shaping_report()
    assert all(np.isfinite(row.mean_lambda) for row in report.rows)
    assert all(th.isfinite(parameter).all() for parameter in model.policy.parameters())
