"""The fusion math of MRF, one function per equation of the paper.

Shapes: the component axis leads. ``m`` is the number of auxiliary components, ``S`` any trailing
sample shape (``[batch]`` for Box actions, ``[batch, n_actions]`` for Discrete ones). Equation numbers
are the paper's; the reading of every equation is docs/mrf.md's "The equations, as implemented".

The fusion runs in float64 (``FUSION_DTYPE``): with a shaping term 1e6 times ``r_o``, float32's 7 digits
would lose ``Q_o`` in ``Q_o - sum_j z_j Q_j`` (docs/mrf.md, "Deviations from the paper, and why").
"""

import math
from typing import NamedTuple

import torch as th

# |Q_p| is kept at least this far from zero (sign-preserving), so that w stays finite
# when every auxiliary value is near 0 (docs/mrf.md, "Deviations from the paper").
PIVOT_GUARD = 1e-3
# The penalties of Eq. 5's regulariser on a masked weight: the paper's w^2, or |w| (beyond the paper).
# Eq. 1-4 are solved in this dtype, whatever the critics' (see the module docstring).
FUSION_DTYPE = th.float64


class Fusion(NamedTuple):
    """The fused weights of one batch. All ``[m, *S]``."""

    weights: th.Tensor  # w, with sum_i w_i Q_i = Q_o (Eq. 1)
    confidences: th.Tensor  # lambda, non-negative, summing to 1 over components (Eq. 2)
    log_confidences: th.Tensor  # log lambda, -inf where lambda = 0
    scaled_values: th.Tensor  # q, with sum_i lambda_i q_i = Q_o (Eq. 2) where not `guarded`
    # [*S] bool, set by `fuse`: every |Q_i| is below the pivot guard, so that no finite w meets Eq. 1 there.
    guarded: th.Tensor | None = None


def guard_from_zero(values: th.Tensor, guard: float = PIVOT_GUARD) -> th.Tensor:
    """Move ``values`` at least ``guard`` away from 0, keeping their sign (0 counts as positive)."""
    return th.where(values >= 0, values.clamp(min=guard), values.clamp(max=-guard))


def solve_fusion_weights(
    aux_values: th.Tensor, target_values: th.Tensor, free_weights: th.Tensor, guard: float = PIVOT_GUARD
) -> th.Tensor:
    """
    Eq. 1, 3 and 4: the weights ``w`` of the affine set ``{w | <Qh, w> = Q_o} = {F z + w_hat}``.

    The LU of the ``m x 1`` matrix ``Qh`` with partial pivoting picks the pivot ``p = argmax_i |Q_i|``.
    Written out (docs/mrf.md, "The equations, as implemented"): ``w_j = z_j`` for ``j != p`` (in order) and
    ``w_p = (Q_o - sum_{j != p} z_j Q_j) / Q_p``, so ``sum_i w_i Q_i = Q_o`` for every ``z``
    (exactly while ``|Q_p| >= guard``). With ``m = 1``, ``w_1 = Q_o / Q_1``.

    :param aux_values: ``Qh``, the auxiliary values ``[m, *S]``
    :param target_values: ``Q_o`` ``[*S]``
    :param free_weights: ``z``, the lambda calculator's output ``[m - 1, *S]``
    :param guard: lower bound on ``|Q_p|``
    :return: ``w`` ``[m, *S]``
    """
    n_aux = aux_values.shape[0]
    assert free_weights.shape == (n_aux - 1, *target_values.shape), "z must be [m - 1, *S]"
    pivot = aux_values.abs().argmax(dim=0)  # [*S]
    component = th.arange(n_aux, device=aux_values.device).view(n_aux, *([1] * pivot.dim()))  # [m, 1, ...]
    is_pivot = component == pivot  # [m, *S]
    if n_aux > 1:
        # Slot j takes z_j before the pivot and z_{j-1} after it; the pivot's own slot is overwritten below.
        z_index = (component - (component > pivot).long()).clamp(max=n_aux - 2).expand_as(is_pivot)
        free = th.gather(free_weights, 0, z_index).masked_fill(is_pivot, 0.0)  # [m, *S]
    else:
        free = th.zeros_like(aux_values)
    pivot_values = guard_from_zero(th.gather(aux_values, 0, pivot.unsqueeze(0)).squeeze(0), guard)  # [*S]
    pivot_weight = (target_values - (free * aux_values).sum(dim=0)) / pivot_values  # [*S]
    return th.where(is_pivot, pivot_weight.unsqueeze(0), free)


def confidences_and_scaled_values(weights: th.Tensor, aux_values: th.Tensor) -> Fusion:
    """
    Eq. 2's definitions: ``lambda_i = |w_i| / sum_j |w_j|`` and ``q_i = Q_i sign(w_i) sum_j |w_j|``.

    They satisfy ``lambda_i >= 0``, ``sum_i lambda_i = 1`` and ``sum_i lambda_i q_i = sum_i w_i Q_i``.
    Where ``w = 0`` lambda is undefined and taken uniform (then ``q = 0``, and ``sum_i w_i Q_i = 0`` still holds).

    :param weights: ``w`` ``[m, *S]``
    :param aux_values: ``Qh`` ``[m, *S]``
    """
    n_aux = weights.shape[0]
    abs_weights = weights.abs()  # [m, *S]
    total = abs_weights.sum(dim=0)  # [*S]
    # w = 0 (e.g. Q_o = 0 and z = 0) leaves lambda undefined: take it uniform. The divisor is made safe
    # first, so that the unused branch puts no NaN into the gradient.
    degenerate = total == 0  # [*S]
    safe_total = th.where(degenerate, th.ones_like(total), total)
    confidences = th.where(degenerate, 1.0 / n_aux, abs_weights / safe_total)  # [m, *S]
    # log 0 = -inf drops a muted component from Eq. 8's log-sum (logsumexp handles it). The log is taken of a
    # clamped copy, so that its derivative 1 / lambda is finite where the -inf branch is selected.
    positive = confidences > 0  # [m, *S]
    log_confidences = th.where(positive, th.log(confidences.clamp(min=th.finfo(confidences.dtype).tiny)), -math.inf)
    scaled_values = aux_values * th.sign(weights) * total  # [m, *S]
    return Fusion(weights, confidences, log_confidences, scaled_values)


def advantages(values: th.Tensor, baseline: th.Tensor, scale: th.Tensor) -> th.Tensor:
    """
    The offset- and scale-free inputs of the advantage fusion (docs/mrf.md, "A known weakness").

    ``A_c(s, a) = (Q_c(s, a) - b_c(s)) / scale_c``. Subtracting a function of ``s`` leaves the target of
    Eq. 2 (``exp(Q_o / alpha) / Z``) unchanged, so Eq. 1-8 hold with advantages in place of values.

    :param values: ``Q_c(s, a)`` ``[C, *S]``
    :param baseline: ``b_c(s)``, broadcastable to ``values``
    :param scale: a positive, detached scale per component ``[C]``
    """
    scale = scale.view(-1, *([1] * (values.dim() - 1)))  # [C, 1, ...]
    return (values - baseline) / scale


def fuse(
    values: th.Tensor,
    free_weights: th.Tensor,
    baseline: th.Tensor | None = None,
    scale: th.Tensor | None = None,
) -> Fusion:
    """
    Eq. 1-4 end to end: from the components' values (target last) and ``z`` to ``w``, lambda and ``q``.

    Raw-Q fusion (the paper's) when ``baseline`` is None. Advantage fusion otherwise: lambda and ``w``
    are computed on ``advantages(values, baseline, scale)`` and ``q`` is put back in the target's
    units (``q_i * scale_o``), so that ``sum_i lambda_i q_i = A_o = Q_o - b_o``, the SAC target up to a
    function of ``s`` (docs/mrf.md, "A known weakness").

    Every input is cast to ``FUSION_DTYPE`` and so is every output. Where every ``|Q_i|`` is below
    ``PIVOT_GUARD`` (``guarded``) the guarded pivot keeps ``w`` finite but no ``w`` meets Eq. 1: the caller
    drops those samples from the distillation.

    :param values: ``[Q_1 .. Q_m, Q_o]`` ``[m + 1, *S]``
    :param free_weights: ``z`` ``[m - 1, *S]``
    :param baseline: ``b_c(s)``, broadcastable to ``values``, or None
    :param scale: per-component scale ``[m + 1]`` (advantage fusion only)
    """
    values, free_weights = values.to(FUSION_DTYPE), free_weights.to(FUSION_DTYPE)
    if baseline is None:
        fused = values
    else:
        assert scale is not None, "the advantage fusion needs a scale per component"
        scale = scale.to(FUSION_DTYPE)
        fused = advantages(values, baseline.to(FUSION_DTYPE), scale)
    weights = solve_fusion_weights(fused[:-1], fused[-1], free_weights)
    fusion = confidences_and_scaled_values(weights, fused[:-1])
    fusion = fusion._replace(guarded=(fused[:-1].abs() < PIVOT_GUARD).all(dim=0))  # [*S]
    if baseline is not None:
        fusion = fusion._replace(scaled_values=fusion.scaled_values * scale[-1])
    return fusion


def diagonal_gaussian_kl(mean_p: th.Tensor, log_std_p: th.Tensor, mean_q: th.Tensor, log_std_q: th.Tensor) -> th.Tensor:
    """
    The KL term of Eq. 8, ``KL(p || q)`` between diagonal Gaussians, summed over the action dimensions.

    For tanh-squashed policies it is taken before the tanh: the same bijection on both sides leaves KL
    unchanged (docs/mrf.md, Eq. 8 in "The equations, as implemented"), so it is exact.

    :return: ``[*batch]``, broadcast over the leading axes of the inputs
    """
    var_ratio = th.exp(2 * (log_std_p - log_std_q))
    mean_term = ((mean_p - mean_q) * th.exp(-log_std_q)).pow(2)
    return 0.5 * (var_ratio + mean_term - 1.0 - 2 * (log_std_p - log_std_q)).sum(dim=-1)


def distillation_bound(
    kl_confidences: th.Tensor,
    kl_to_aux: th.Tensor,
    fusion_at_sample: Fusion,
    aux_log_prob: th.Tensor,
    aux_ent_coef: th.Tensor,
    action_weights: th.Tensor | None = None,
    kl_coef: float = 1.0,
) -> th.Tensor:
    """
    Eq. 8, the target policy's loss, per state (the mean over states is the caller's).

    ``sum_i lambda_i(s, a_bar) KL(pi_o || pi_i) + E_{a ~ pi_o} log sum_i lambda_i(s, a) pi_i(a|s) exp(-q_i / alpha_i)``,
    the log-sum taken as a logsumexp over ``i`` of ``log lambda_i + log pi_i(a|s) - q_i / alpha_i``.

    With ``kl_coef = 1`` (the paper's bound) the auxiliary policies' pull on ``pi_o`` through the KL term
    cancels against their ``log pi_i`` in the mixture: for ``m = 1`` the bound is ``E[log pi_o - q_1 / alpha_1]``
    whatever ``pi_1`` is. ``kl_coef > 1`` keeps ``kl_coef - 1`` of the KL term, so ``pi_o`` distils its
    auxiliary policies (an option beyond the paper).

    :param kl_confidences: lambda at ``a_bar`` ``[m, B]`` (Discrete: lambda averaged over ``pi_o(a|s)``)
    :param kl_to_aux: ``KL(pi_o(.|s) || pi_i(.|s))`` ``[m, B]``
    :param fusion_at_sample: lambda and ``q`` at ``a ~ pi_o`` ``[m, B]``
        (Discrete: at every action ``[m, B, n_actions]``)
    :param aux_log_prob: ``log pi_i(a|s)`` at the same actions, same shape
    :param aux_ent_coef: the auxiliary temperatures ``alpha_i`` ``[m]``
    :param action_weights: Discrete only: ``pi_o(a|s)`` ``[B, n_actions]``, the exact expectation's weights
    :param kl_coef: weight of the KL term
    :return: ``[B]``
    """
    alpha = aux_ent_coef.view(-1, *([1] * (aux_log_prob.dim() - 1)))  # [m, 1, ...]
    kl_term = kl_coef * (kl_confidences * kl_to_aux).sum(dim=0)  # [B]
    log_mixture = th.logsumexp(
        fusion_at_sample.log_confidences + aux_log_prob - fusion_at_sample.scaled_values / alpha, dim=0
    )  # [B] or [B, n_actions]
    if action_weights is not None:
        log_mixture = (action_weights * log_mixture).sum(dim=-1)  # [B]
    return kl_term + log_mixture


def mean_over_unguarded_states(per_state: th.Tensor, guarded: th.Tensor) -> th.Tensor:
    """
    The mean of a per-state loss over the states where Eq. 1 holds, i.e. not ``guarded`` (0 if none is).

    Where every ``|Q_i|`` is below ``PIVOT_GUARD`` no finite ``w`` meets ``sum_i w_i Q_i = Q_o``, so Eq. 8 there
    would distil towards a ``Q_o`` the fusion does not reproduce: such states are dropped, not guessed.

    :param per_state: ``[B]``
    :param guarded: ``[B]`` bool
    """
    kept = ~guarded  # [B]
    # `where`, not a product: a guarded state's loss may be large, and it must add no gradient at all.
    return th.where(kept, per_state, th.zeros_like(per_state)).sum() / kept.sum().clamp(min=1)


def disagreement_mask(aux_gradients: th.Tensor, target_gradient: th.Tensor) -> th.Tensor:
    """
    Eq. 5's indicator ``1[M_i < 0]`` with ``M_i = <dQ_i/da, dQ_o/da>``, as a constant float mask.

    :param aux_gradients: ``dQ_i/da`` ``[m, B, action_dim]`` (Discrete: centred action values)
    :param target_gradient: ``dQ_o/da`` ``[B, action_dim]``
    :return: ``[m, B]``
    """
    inner = (aux_gradients * target_gradient.unsqueeze(0)).sum(dim=-1)  # [m, B]
    return (inner < 0).to(aux_gradients.dtype).detach()


def similarity_penalty(weights: th.Tensor, mask: th.Tensor, action_weights: th.Tensor | None = None) -> th.Tensor:
    """
    Eq. 5: ``L_reg = mean over the batch of sum_i 1[M_i < 0] w_i^2``.

    :param weights: ``w`` at ``a_bar`` ``[m, B]`` (Discrete: at every action ``[m, B, n_actions]``)
    :param mask: ``1[M_i < 0]`` ``[m, B]``
    :param action_weights: Discrete only: ``pi_o(a|s)`` ``[B, n_actions]``, to weight the penalty over actions
    """
    size = weights.pow(2)
    if action_weights is not None:
        size = (action_weights * size).sum(dim=-1)  # [m, B]
    return (mask * size).sum(dim=0).mean()


def gradient_cosine_similarity(aux_gradients: th.Tensor, target_gradient: th.Tensor) -> th.Tensor:
    """The paper's "mean similarity" (Fig. 4-6): cosine of each ``dQ_i/da`` with ``dQ_o/da``, ``[m, B]``."""
    return th.nn.functional.cosine_similarity(aux_gradients, target_gradient.unsqueeze(0), dim=-1, eps=1e-8)
