"""Eq. 1-5 and Eq. 8 on MRF's networks: lambda, the fused values, the similarity regulariser and the target policy's
distillation bound (docs/mrf.md, "The equations, as implemented").

``sb3_mrf.mrf.fusion`` holds each equation as a pure function of tensors; ``Distillation`` evaluates them on the
networks of one ``MRFPolicy``: where lambda is read (at ``pi_o``'s mode), at which actions the critics are queried,
and the advantage fusion's baseline and running scale.
"""

import math
from typing import NamedTuple

import torch as th

from sb3_mrf.mrf.fusion import (
    Fusion,
    diagonal_gaussian_kl,
    disagreement_mask,
    distillation_bound,
    fuse,
    gradient_cosine_similarity,
    mean_over_unguarded_states,
    similarity_penalty,
)
from sb3_mrf.mrf.policies import Features, MRFPolicy, squashed_gaussian_log_prob


class GaussianOutputs(NamedTuple):
    """Box: every component's pre-tanh mean and log std ``[C, B, A]``, and ``pi_o``'s reparameterised sample."""

    mean: th.Tensor
    log_std: th.Tensor
    target_action: th.Tensor  # [B, A]
    target_pre_tanh: th.Tensor  # [B, A]


class CategoricalOutputs(NamedTuple):
    """Discrete: every component's action log-probabilities ``[C, B, n_actions]``."""

    log_probs: th.Tensor


PolicyOutputs = GaussianOutputs | CategoricalOutputs

FUSIONS = ("q", "advantage")
# Advantage fusion: each component's scale is a running mean of |A_c| with this update rate.
ADVANTAGE_SCALE_RATE = 0.01


class Distillation:
    """
    The paper's fusion and distillation, on the networks of ``policy``: what trains the lambda calculator (Eq. 5 on
    Eq. 8) and, in the paper's form, ``pi_o`` (Eq. 8). MRF builds one with its policy.

    :param policy: the component networks (their critics, policies, lambda calculator and advantage scale)
    :param fusion: ``"q"``, the paper's fusion of raw critic values, or ``"advantage"``, of advantages
    :param kl_coef: the weight of Eq. 8's KL term (1 is the paper's bound)
    """

    def __init__(self, policy: MRFPolicy, fusion: str, kl_coef: float):
        self.policy, self.fusion, self.kl_coef = policy, fusion, kl_coef

    def gaussian_baseline(self, features: th.Tensor, target_mean: th.Tensor, target_log_std: th.Tensor) -> th.Tensor:
        """
        Box ``b_c(s)``: a few-point estimate of ``E_{a ~ pi_o} Q_c(s, a)``, ``[C, B]``, detached (docs/mrf.md,
        "A known weakness").

        The points are the unscented transform's ``2 dim(A)`` sigma points ``mu +- sqrt(dim(A)) std e_d``
        before the tanh: deterministic (so ``lambda_weights`` is repeatable) and exact for a ``Q`` quadratic
        in the pre-tanh action.
        """
        batch_size, action_dim = target_mean.shape
        with th.no_grad():
            directions = th.eye(action_dim, device=target_mean.device)
            offsets = math.sqrt(action_dim) * th.cat([directions, -directions])  # [2A, A]
            points = th.tanh(target_mean + th.exp(target_log_std) * offsets.unsqueeze(1))  # [2A, B, A]
            n_points = points.shape[0]
            repeated = features.repeat(n_points, 1)  # [2A*B, F]
            q_values = self.policy.critic.min_q(repeated, points.reshape(-1, action_dim))  # [C, 2A*B]
        return q_values.view(-1, n_points, batch_size).mean(dim=1)

    def update_advantage_scale(self, advantages: th.Tensor) -> None:
        """Move each component's running scale towards this batch's mean ``|A_c|`` (``advantages``: ``[C, ...]``)."""
        batch_scale = advantages.detach().abs().flatten(1).mean(dim=1).clamp(min=1e-6)  # [C]
        scale = self.policy.advantage_scale
        moved = scale + ADVANTAGE_SCALE_RATE * (batch_scale - scale)
        scale.copy_(th.where(th.isnan(scale), batch_scale, moved))

    def fuse(
        self, features: th.Tensor, actions: th.Tensor | None, q_values: th.Tensor, baseline: th.Tensor | None
    ) -> Fusion:
        """Eq. 1-4 at ``(s, a)``: ``z = phi(s, a)``, then ``w``, lambda and ``q`` (of Q or advantage values)."""
        if self.policy.lambda_net is not None:
            free_weights = self.policy.lambda_net(features, actions)  # [m - 1, *S]
        else:
            free_weights = q_values.new_zeros(0, *q_values.shape[1:])
        # NaN marks a scale never measured (before the first gradient step); a scale that a bad batch made
        # non-finite is stopped by `_check_finite` in `train`, never replaced here.
        scale = self.policy.advantage_scale
        scale = th.where(th.isnan(scale), th.ones_like(scale), scale)
        return fuse(q_values, free_weights, baseline, scale if baseline is not None else None)

    def fusion_at_mode(
        self,
        features: th.Tensor,
        outputs: PolicyOutputs,
        q_values: th.Tensor | None = None,
        scale_update_values: th.Tensor | None = None,
    ) -> tuple[Fusion, th.Tensor, th.Tensor | None]:
        """
        Eq. 1-4 at ``pi_o``'s mode ``a_bar``, and lambda there, the confidences of Eq. 8's KL term: the one
        computation of lambda that the losses and ``lambda_weights`` share.

        Box: at ``a_bar = tanh(mu_o)``, detached. Discrete: at every action, and lambda at the mode is lambda
        weighted by ``pi_o(a|s)``, detached like ``a_bar``. With ``fusion="advantage"`` the baseline ``b_c(s)``
        estimates ``E_{a ~ pi_o} Q_c(s, a)`` (Box: ``gaussian_baseline``; Discrete: exact).

        :param q_values: ``min_k Q_c`` at the fused actions, when already computed: Box ``[C, B]`` at ``a_bar``,
            Discrete ``[C, B, n_actions]``
        :param scale_update_values: training only: values whose advantages move the running advantage scale
            before the fusion (Box: at ``pi_o``'s sample ``[C, B]``; Discrete: ``q_values``)
        :return: the fusion (Box ``[m, B]``; Discrete ``[m, B, n_actions]``), lambda at the mode ``[m, B]`` and
            the baseline (None under ``fusion="q"``)
        """
        if isinstance(outputs, CategoricalOutputs):
            mode, mode_weights = None, outputs.log_probs[-1].detach().exp()  # pi_o(a|s) [B, n]
            q_values = self.policy.critic.min_q(features) if q_values is None else q_values  # [C, B, n]
        else:
            mode, mode_weights = th.tanh(outputs.mean[-1]).detach(), None  # a_bar [B, A]
            q_values = self.policy.critic.min_q(features, mode) if q_values is None else q_values  # [C, B]
        baseline = None
        if self.fusion == "advantage" and mode_weights is not None:
            baseline = (mode_weights * q_values).sum(dim=-1, keepdim=True)  # [C, B, 1]
        elif self.fusion == "advantage":
            baseline = self.gaussian_baseline(features, outputs.mean[-1], outputs.log_std[-1])  # [C, B]
        if baseline is not None and scale_update_values is not None:
            self.update_advantage_scale(scale_update_values - baseline)
        fusion = self.fuse(features, mode, q_values, baseline)
        if mode_weights is None:
            return fusion, fusion.confidences, baseline
        return fusion, (mode_weights * fusion.confidences).sum(dim=-1), baseline

    def values_and_action_gradients(self, features: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``min_k Q_c(s, a)`` ``[C, B]`` and its action gradient per component ``[C, B, A]``, both detached."""
        per_component = actions.detach().expand(self.policy.n_components, *actions.shape).clone().requires_grad_(True)
        with th.enable_grad():
            q_values = self.policy.critic.min_q(features, per_component)  # [C, B]
            grads = th.autograd.grad(q_values.sum(), per_component)[0]  # [C, B, A]
        return q_values.detach(), grads

    def temperatures(self, ent_coef: th.Tensor) -> th.Tensor:
        """
        The ``alpha`` dividing each ``q_i`` in Eq. 8: the target's own temperature ``alpha_o`` for every ``i``.

        A deviation from the paper's ``alpha_i`` (docs/mrf.md, "Deviations"): Eq. 2 bounds
        ``KL(pi_o || exp(Q_o / alpha) / Z)`` with one ``alpha``, and only with ``alpha_o`` there does ``pi_o``'s
        entropy answer to ``alpha_o``. With ``alpha_i``, Eq. 9's rule for ``alpha_o`` has no feedback: it grew
        without bound (0.2 to 1e3 within 8k steps on Pendulum-v1), and the target critic's bootstrap with it.

        :return: ``[m]``
        """
        return ent_coef[-1:].expand(self.policy.n_auxiliary)

    def terms(
        self, features: Features, outputs: PolicyOutputs, ent_coef: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        """
        Eq. 8, the target policy's bound, and Eq. 5, the lambda calculator's similarity regulariser, with their
        diagnostics (mean lambda and cosine similarity ``[m]``, the pivot-guarded share). The auxiliary policies and
        the critics are constants here.
        """
        if isinstance(outputs, CategoricalOutputs):
            return self.categorical_terms(features, outputs.log_probs, ent_coef)
        return self.gaussian_terms(features, outputs, ent_coef)

    def kl_to_auxiliaries(self, outputs: PolicyOutputs) -> th.Tensor:
        """
        ``KL(pi_o(.|s) || pi_i(.|s))`` for every auxiliary ``[m, B]``, differentiable in ``pi_o`` alone.

        Box: closed-form between the Gaussians before the tanh. Discrete: exact.
        """
        n_aux = self.policy.n_auxiliary
        if isinstance(outputs, CategoricalOutputs):
            target_log_probs = outputs.log_probs[-1]  # [B, n]
            aux_log_probs = outputs.log_probs[:n_aux].detach()  # [m, B, n]
            return (target_log_probs.exp() * (target_log_probs - aux_log_probs)).sum(dim=-1)
        aux_mean, aux_log_std = outputs.mean[:n_aux].detach(), outputs.log_std[:n_aux].detach()  # [m, B, A]
        return diagonal_gaussian_kl(outputs.mean[-1], outputs.log_std[-1], aux_mean, aux_log_std)

    def gaussian_terms(
        self, features: Features, outputs: GaussianOutputs, ent_coef: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        """
        Eq. 8 and Eq. 5 for Box actions.

        ``a_bar``, the stand-in for the mean-value point ``xi`` of Eq. 2, is the mode ``tanh(mu_o)``, detached.
        The KL is closed-form between the Gaussians before the tanh; ``E_{a ~ pi_o}`` is one
        reparameterised sample; ``M_i`` (Eq. 5) is taken from the action gradients at ``a_bar``.
        """
        n_aux = self.policy.n_auxiliary
        target_mean = outputs.mean[-1]  # [B, A]
        aux_mean, aux_log_std = outputs.mean[:n_aux].detach(), outputs.log_std[:n_aux].detach()  # [m, B, A]
        mode = th.tanh(target_mean).detach()  # a_bar [B, A]

        mode_q, mode_grads = self.values_and_action_gradients(features.critic, mode)  # [C, B], [C, B, A]
        # [C, B], differentiable in the action
        sample_q = self.policy.critic.min_q(features.critic, outputs.target_action)
        fusion_at_mode, _, baseline = self.fusion_at_mode(
            features.critic, outputs, mode_q, scale_update_values=sample_q
        )  # [m, B]
        fusion_at_sample = self.fuse(features.critic, outputs.target_action, sample_q, baseline)  # [m, B]

        kl_to_aux = self.kl_to_auxiliaries(outputs)  # [m, B]
        aux_log_prob = squashed_gaussian_log_prob(outputs.target_pre_tanh, aux_mean, aux_log_std)  # [m, B]
        bound = distillation_bound(
            fusion_at_mode.confidences,
            kl_to_aux,
            fusion_at_sample,
            aux_log_prob,
            self.temperatures(ent_coef),
            kl_coef=self.kl_coef,
        )  # [B]
        guarded = fusion_at_mode.guarded | fusion_at_sample.guarded  # [B]
        mask = disagreement_mask(mode_grads[:n_aux], mode_grads[-1]) * ~guarded  # [m, B]
        regulariser = similarity_penalty(fusion_at_mode.weights, mask)
        diagnostics = {
            "lambda": fusion_at_mode.confidences.detach().mean(dim=1),
            "similarity": gradient_cosine_similarity(mode_grads[:n_aux], mode_grads[-1]).mean(dim=1),
            "pivot_guarded_fraction": guarded.float().mean(),
        }
        return mean_over_unguarded_states(bound, guarded), regulariser, diagnostics

    def categorical_terms(
        self, features: Features, log_probs: th.Tensor, ent_coef: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        """
        Eq. 8 and Eq. 5 for Discrete actions (docs/mrf.md, "The equations, as implemented"): every expectation is exact.

        Lambda "at ``a_bar``" is lambda weighted by ``pi_o(a|s)`` (detached, like ``a_bar``); ``dQ/da`` in Eq. 5 is
        the centred action-value vector ``Q(s, .) - mean_a Q(s, .)``, and ``w^2`` is weighted like lambda.

        :param log_probs: every component's action log-probabilities ``[C, B, n_actions]``
        """
        n_aux = self.policy.n_auxiliary
        target_log_probs, aux_log_probs = log_probs[-1], log_probs[:n_aux].detach()  # [B, n], [m, B, n]
        target_probs = target_log_probs.exp()  # [B, n]
        mode_weights = target_probs.detach()  # [B, n]
        q_values = self.policy.critic.min_q(features.critic)  # [C, B, n]
        fusion, mode_confidences, _ = self.fusion_at_mode(
            features.critic, CategoricalOutputs(log_probs), q_values, scale_update_values=q_values
        )  # [m, B, n], [m, B]

        kl_to_aux = self.kl_to_auxiliaries(CategoricalOutputs(log_probs))  # [m, B]
        bound = distillation_bound(
            mode_confidences,
            kl_to_aux,
            fusion,
            aux_log_probs,
            self.temperatures(ent_coef),
            action_weights=target_probs,
            kl_coef=self.kl_coef,
        )  # [B]
        guarded = fusion.guarded.any(dim=-1)  # a state with any guarded action is dropped [B]
        centred = q_values - q_values.mean(dim=-1, keepdim=True)  # [C, B, n]
        mask = disagreement_mask(centred[:n_aux], centred[-1]) * ~guarded  # [m, B]
        regulariser = similarity_penalty(fusion.weights, mask, action_weights=mode_weights)
        diagnostics = {
            "lambda": mode_confidences.detach().mean(dim=1),
            "similarity": gradient_cosine_similarity(centred[:n_aux], centred[-1]).mean(dim=1),
            "pivot_guarded_fraction": guarded.float().mean(),
        }
        return mean_over_unguarded_states(bound, guarded), regulariser, diagnostics
