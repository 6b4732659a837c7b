"""Properties of the fusion math (Eq. 1-5, 8), for random values and every number of components."""

import math

import numpy as np
import pytest
import torch as th
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sb3_mrf.mrf.fusion import (
    PIVOT_GUARD,
    Fusion,
    confidences_and_scaled_values,
    diagonal_gaussian_kl,
    disagreement_mask,
    distillation_bound,
    fuse,
    mean_over_unguarded_states,
    similarity_penalty,
    solve_fusion_weights,
)
from sb3_mrf.mrf.policies import squashed_gaussian_log_prob

EPS64 = float(np.finfo(np.float64).eps)

# Q values: negative, positive, zero, tiny and large.
q_floats = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
# z, the lambda calculator's output.
z_floats = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
# Box: one value per sample [B]; Discrete: one per action [B, n_actions].
sample_shapes = st.one_of(
    st.tuples(st.integers(1, 4)),
    st.tuples(st.integers(1, 3), st.integers(1, 4)),
)


@st.composite
def fusion_cases(draw, aux_elements=q_floats, target_elements=q_floats, min_aux: int = 1, max_aux: int = 8):
    """``(Qh [m, *S], Q_o [*S], z [m - 1, *S])`` as float64 tensors."""
    n_aux = draw(st.integers(min_aux, max_aux))
    shape = draw(sample_shapes)
    aux_values = draw(arrays(np.float64, (n_aux, *shape), elements=aux_elements))
    target_values = draw(arrays(np.float64, shape, elements=target_elements))
    free_weights = draw(arrays(np.float64, (n_aux - 1, *shape), elements=z_floats))
    return th.from_numpy(aux_values), th.from_numpy(target_values), th.from_numpy(free_weights)


def pivot_is_guarded(aux_values: th.Tensor) -> th.Tensor:
    """Where ``|Q_p| >= guard``, so that the constraint holds exactly (``[*S]``)."""
    return aux_values.abs().amax(dim=0) >= PIVOT_GUARD


def rounding_tolerance(weights: th.Tensor, aux_values: th.Tensor, target_values: th.Tensor) -> th.Tensor:
    """A float64 rounding bound for ``sum_i w_i Q_i``: a few ulps of the largest term, per sample.

    The absolute floor covers subnormal inputs, whose rounding is not relative.
    """
    magnitude = target_values.abs() + (weights * aux_values).abs().sum(dim=0)
    return 16 * (aux_values.shape[0] + 1) * EPS64 * magnitude + 1e-300


@given(fusion_cases())
def test_weights_reproduce_target_q_for_any_z(case):
    aux_values, target_values, free_weights = case
    weights = solve_fusion_weights(aux_values, target_values, free_weights)
    assert weights.shape == aux_values.shape
    guarded = pivot_is_guarded(aux_values)
    error = ((weights * aux_values).sum(dim=0) - target_values).abs()
    tolerance = rounding_tolerance(weights, aux_values, target_values)
    assert th.all(error[guarded] <= tolerance[guarded]), (error[guarded], tolerance[guarded])


@given(fusion_cases())
def test_free_weights_fill_every_slot_but_the_pivot(case):
    aux_values, target_values, free_weights = case
    weights = solve_fusion_weights(aux_values, target_values, free_weights)
    pivot = aux_values.abs().argmax(dim=0)  # [*S]
    n_aux = aux_values.shape[0]
    for index in np.ndindex(*target_values.shape):
        others = [j for j in range(n_aux) if j != pivot[index]]
        assert th.equal(weights[(others, *index)], free_weights[(slice(None), *index)])


@given(fusion_cases())
def test_fuse_weights_reproduce_target_q(case):
    aux_values, target_values, free_weights = case
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    guarded = pivot_is_guarded(aux_values)
    error = ((fusion.weights * aux_values).sum(dim=0) - target_values).abs()
    tolerance = rounding_tolerance(fusion.weights, aux_values, target_values)
    assert th.all(error[guarded] <= tolerance[guarded])


@given(fusion_cases())
def test_lambda_is_a_distribution_over_components(case):
    aux_values, target_values, free_weights = case
    weights = solve_fusion_weights(aux_values, target_values, free_weights)
    fusion = confidences_and_scaled_values(weights, aux_values)
    assert th.all(fusion.confidences >= 0)
    th.testing.assert_close(fusion.confidences.sum(dim=0), th.ones_like(target_values), rtol=0, atol=1e-12)


@given(fusion_cases())
def test_lambda_weights_reproduce_target_q(case):
    aux_values, target_values, free_weights = case
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    guarded = pivot_is_guarded(aux_values)
    fused = (fusion.confidences * fusion.scaled_values).sum(dim=0)
    error = (fused - target_values).abs()
    tolerance = 4 * rounding_tolerance(fusion.weights, aux_values, target_values)
    assert th.all(error[guarded] <= tolerance[guarded])


@given(fusion_cases())
def test_log_confidences_are_log_lambda(case):
    aux_values, target_values, free_weights = case
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    positive = fusion.confidences > 1e-10
    th.testing.assert_close(fusion.log_confidences[positive], th.log(fusion.confidences[positive]))


def assert_finite_fusion(fusion: Fusion) -> None:
    """Every value finite, but log lambda, which is -inf exactly where lambda = 0 (subnormal lambda: floored)."""
    for name in ("weights", "confidences", "scaled_values"):
        assert th.all(th.isfinite(getattr(fusion, name))), name
    tiny = th.finfo(fusion.confidences.dtype).tiny
    th.testing.assert_close(fusion.log_confidences.exp(), fusion.confidences, rtol=1e-12, atol=2 * tiny)
    assert th.equal(th.isneginf(fusion.log_confidences), fusion.confidences == 0)


@given(fusion_cases(aux_elements=st.floats(-PIVOT_GUARD, PIVOT_GUARD)))
def test_weights_finite_when_every_aux_q_is_near_zero(case):
    aux_values, target_values, free_weights = case
    assert_finite_fusion(fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights))


@pytest.mark.parametrize("n_aux", [1, 2, 5])
@pytest.mark.parametrize("target", [0.0, -3.0, 1e6])
def test_weights_finite_when_every_aux_q_is_exactly_zero(n_aux: int, target: float):
    aux_values = th.zeros(n_aux, 4, dtype=th.float64)
    target_values = th.full((4,), target, dtype=th.float64)
    free_weights = th.linspace(-2.0, 2.0, (n_aux - 1) * 4, dtype=th.float64).view(n_aux - 1, 4)
    assert_finite_fusion(fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights))


# Dyadic values (multiples of 2^-8 below 2^32): float64 adds and subtracts them exactly, so invariance
# must hold bit for bit, with no rounding near a pivot tie to blur it.
dyadic = st.integers(-(2**40), 2**40).map(lambda k: k / 2**8)


@given(
    case=fusion_cases(aux_elements=dyadic, target_elements=dyadic),
    offsets_seed=st.integers(0, 2**31 - 1),
    scale_exponents=st.lists(st.integers(-6, 6), min_size=9, max_size=9),
)
def test_advantage_fusion_ignores_functions_of_the_state(case, offsets_seed, scale_exponents):
    aux_values, target_values, free_weights = case
    n_aux = aux_values.shape[0]
    values = th.cat([aux_values, target_values.unsqueeze(0)])  # [C, *S]
    n_comp = values.shape[0]
    # A function of s: one value per component and sample, shared by every action (Discrete).
    state_shape = (n_comp, values.shape[1], *([1] * (values.dim() - 2)))  # [C, B, 1...]
    rng = np.random.default_rng(offsets_seed)
    baseline = th.from_numpy(rng.integers(-(2**40), 2**40, size=state_shape) / 2**8)
    offsets = th.from_numpy(rng.integers(-(2**40), 2**40, size=state_shape) / 2**8)
    offsets[rng.random(n_comp) < 0.3] = 0.0  # some components untouched
    scale = th.tensor([2.0**e for e in scale_exponents[:n_comp]], dtype=th.float64)

    fusion = fuse(values, free_weights, baseline, scale)
    shifted = fuse(values + offsets, free_weights, baseline + offsets, scale)
    assert th.equal(fusion.weights, shifted.weights)
    assert th.equal(fusion.confidences, shifted.confidences)
    assert th.equal(fusion.scaled_values, shifted.scaled_values)

    # sum_i lambda_i q_i is the target's advantage Q_o - b_o, in the target's units.
    aux_advantages = (values[:n_aux] - baseline[:n_aux]) / scale[:n_aux].view(-1, *([1] * (values.dim() - 1)))
    guarded = pivot_is_guarded(aux_advantages)
    target_advantage = values[-1] - baseline[-1]
    fused = (fusion.confidences * fusion.scaled_values).sum(dim=0)
    tolerance = (
        64 * (n_aux + 1) * EPS64 * (target_advantage.abs() + scale[-1] * (fusion.weights * aux_advantages).abs().sum(0))
        + 1e-300
    )
    assert th.all((fused - target_advantage).abs()[guarded] <= tolerance[guarded])


@given(fusion_cases(min_aux=1, max_aux=1))
def test_single_auxiliary_component_takes_all_the_weight(case):
    aux_values, target_values, free_weights = case
    assert free_weights.shape[0] == 0
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    guarded = pivot_is_guarded(aux_values)
    th.testing.assert_close(fusion.weights[0][guarded], (target_values / aux_values[0])[guarded])
    assert th.all(fusion.confidences == 1.0)
    assert th.all(fusion.log_confidences == 0.0)


def test_fusion_by_hand():
    # m = 2, B = 1: Q_1 = 2, Q_2 = -1, Q_o = 3, z = 0.5. Pivot p = 1 (|2| > |-1|), so w_2 = z = 0.5 and
    # w_1 = (3 - 0.5 * -1) / 2 = 1.75; sum |w| = 2.25, lambda = (7/9, 2/9), q = (4.5, -2.25).
    values = th.tensor([[2.0], [-1.0], [3.0]], dtype=th.float64)
    fusion = fuse(values, th.tensor([[0.5]], dtype=th.float64))
    th.testing.assert_close(fusion.weights, th.tensor([[1.75], [0.5]], dtype=th.float64))
    th.testing.assert_close(fusion.confidences, th.tensor([[7 / 9], [2 / 9]], dtype=th.float64))
    th.testing.assert_close(fusion.scaled_values, th.tensor([[4.5], [-2.25]], dtype=th.float64))


def test_distillation_bound_by_hand():
    # The fusion of test_fusion_by_hand at the sampled action; lambda at the mode and the KLs chosen freely.
    fusion_at_sample = fuse(th.tensor([[2.0], [-1.0], [3.0]], dtype=th.float64), th.tensor([[0.5]], dtype=th.float64))
    kl_confidences = th.tensor([[0.6], [0.4]], dtype=th.float64)
    kl_to_aux = th.tensor([[0.2], [1.5]], dtype=th.float64)
    aux_log_prob = th.tensor([[-1.0], [0.3]], dtype=th.float64)
    aux_ent_coef = th.tensor([0.5, 2.0], dtype=th.float64)

    bound = distillation_bound(kl_confidences, kl_to_aux, fusion_at_sample, aux_log_prob, aux_ent_coef)

    kl_term = 0.6 * 0.2 + 0.4 * 1.5
    mixture = 7 / 9 * math.exp(-1.0) * math.exp(-4.5 / 0.5) + 2 / 9 * math.exp(0.3) * math.exp(2.25 / 2.0)
    assert bound.shape == (1,)
    assert bound.item() == pytest.approx(kl_term + math.log(mixture), rel=1e-12)


def test_distillation_bound_discrete_by_hand():
    # m = 2, B = 1, three actions: the expectation over a ~ pi_o is the exact sum with pi_o(a|s).
    confidences = [[0.25, 0.5, 1.0], [0.75, 0.5, 0.0]]  # lambda_i(s, a) [m, n_actions]
    scaled = [[1.0, -2.0, 0.5], [3.0, 0.0, -1.0]]  # q_i(s, a)
    log_probs = [[math.log(0.2), math.log(0.3), math.log(0.5)], [math.log(0.6), math.log(0.3), math.log(0.1)]]
    alphas = [1.0, 0.25]
    pi_o = [0.1, 0.2, 0.7]
    fusion_at_sample = Fusion(
        weights=th.zeros(2, 1, 3, dtype=th.float64),  # unused by the bound
        confidences=th.tensor([confidences], dtype=th.float64).transpose(0, 1),
        log_confidences=th.log(th.tensor([confidences], dtype=th.float64).transpose(0, 1)),
        scaled_values=th.tensor([scaled], dtype=th.float64).transpose(0, 1),
    )
    bound = distillation_bound(
        th.tensor([[0.3], [0.7]], dtype=th.float64),
        th.tensor([[0.4], [0.1]], dtype=th.float64),
        fusion_at_sample,
        th.tensor([log_probs], dtype=th.float64).transpose(0, 1),
        th.tensor(alphas, dtype=th.float64),
        action_weights=th.tensor([pi_o], dtype=th.float64),
    )

    expected = 0.3 * 0.4 + 0.7 * 0.1
    for a in range(3):
        mixture = sum(
            confidences[i][a] * math.exp(log_probs[i][a]) * math.exp(-scaled[i][a] / alphas[i]) for i in range(2)
        )
        expected += pi_o[a] * math.log(mixture)
    assert bound.shape == (1,)
    assert bound.item() == pytest.approx(expected, rel=1e-9)


def test_diagonal_gaussian_kl_matches_monte_carlo():
    generator = th.Generator().manual_seed(0)
    mean_p, log_std_p = th.tensor([0.3, -1.0, 2.0]), th.tensor([-0.5, 0.2, 0.0])
    mean_q, log_std_q = th.tensor([0.0, 0.5, 1.0]), th.tensor([0.1, -0.3, 0.4])
    p = th.distributions.Normal(mean_p.double(), log_std_p.double().exp())
    q = th.distributions.Normal(mean_q.double(), log_std_q.double().exp())
    samples = mean_p.double() + log_std_p.double().exp() * th.randn(400_000, 3, generator=generator, dtype=th.float64)
    log_ratio = (p.log_prob(samples) - q.log_prob(samples)).sum(dim=-1)  # [N]
    estimate, std_error = log_ratio.mean().item(), log_ratio.std().item() / math.sqrt(len(log_ratio))

    kl = diagonal_gaussian_kl(mean_p, log_std_p, mean_q, log_std_q).item()
    assert abs(kl - estimate) < 5 * std_error + 1e-3
    exact = th.distributions.kl_divergence(p, q).sum().item()
    assert kl == pytest.approx(exact, rel=1e-5)


def test_diagonal_gaussian_kl_broadcasts_over_components():
    generator = th.Generator().manual_seed(1)
    mean_o, log_std_o = th.randn(5, 2, generator=generator), th.randn(5, 2, generator=generator) * 0.5  # [B, A]
    mean_i, log_std_i = th.randn(3, 5, 2, generator=generator), th.randn(3, 5, 2, generator=generator) * 0.5
    kl = diagonal_gaussian_kl(mean_o, log_std_o, mean_i, log_std_i)  # [m, B]
    assert kl.shape == (3, 5)
    assert th.all(kl >= 0)


@given(
    mean=arrays(np.float64, (4, 3), elements=st.floats(-10, 10)),
    log_std=arrays(np.float64, (4, 3), elements=st.floats(-5, 2)),
)
def test_diagonal_gaussian_kl_to_itself_is_zero(mean, log_std):
    mean, log_std = th.from_numpy(mean), th.from_numpy(log_std)
    assert th.all(diagonal_gaussian_kl(mean, log_std, mean, log_std) == 0.0)


@given(
    pre_tanh=arrays(np.float64, (6, 2), elements=st.floats(-3, 3)),
    mean=arrays(np.float64, (6, 2), elements=st.floats(-3, 3)),
    log_std=arrays(np.float64, (6, 2), elements=st.floats(-3, 1)),
)
def test_squashed_gaussian_log_prob_matches_torch_distributions(pre_tanh, mean, log_std):
    pre_tanh, mean, log_std = th.from_numpy(pre_tanh), th.from_numpy(mean), th.from_numpy(log_std)
    squashed = th.distributions.TransformedDistribution(
        th.distributions.Independent(th.distributions.Normal(mean, log_std.exp()), 1),
        th.distributions.transforms.TanhTransform(cache_size=1),
    )
    action = squashed.transforms[0](pre_tanh)  # cached: log_prob sees pre_tanh itself, no atanh
    expected = squashed.log_prob(action)
    th.testing.assert_close(squashed_gaussian_log_prob(pre_tanh, mean, log_std), expected, rtol=1e-9, atol=1e-9)


def test_disagreement_mask_marks_exactly_the_opposed_components():
    target_gradient = th.tensor([[1.0, 0.0], [0.0, 2.0]])  # [B, A]
    aux_gradients = th.tensor(
        [
            [[1.0, 5.0], [3.0, -0.1]],  # inner products: 1 (agrees), -0.2 (disagrees)
            [[-0.5, 9.0], [1.0, 0.0]],  # -0.5 (disagrees), 0 (orthogonal: not masked)
            [[2.0, -2.0], [-1.0, 1.0]],  # 2 (agrees), 2 (agrees)
        ]
    )  # [m, B, A]
    mask = disagreement_mask(aux_gradients, target_gradient)
    assert th.equal(mask, th.tensor([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]]))

    weights = th.tensor([[3.0, -2.0], [0.5, 7.0], [-4.0, 1.0]], requires_grad=True)  # [m, B]
    penalty = similarity_penalty(weights, mask)
    # mean over B of sum_i mask_i w_i^2: sample 0 -> 0.5^2, sample 1 -> (-2)^2.
    assert penalty.item() == pytest.approx((0.25 + 4.0) / 2)
    (weight_grad,) = th.autograd.grad(penalty, weights)
    th.testing.assert_close(weight_grad, mask * weights.detach())  # d/dw of mean_B(w^2) = 2 w / B, B = 2


@given(
    weights=arrays(np.float64, (2, 3, 4), elements=z_floats),
    probabilities=arrays(np.float64, (3, 4), elements=st.floats(0.01, 1.0)),
    mask=arrays(np.float64, (2, 3), elements=st.sampled_from([0.0, 1.0])),
)
def test_the_discrete_penalty_weights_every_action_by_pi_o(weights, probabilities, mask):
    pi_o = probabilities / probabilities.sum(axis=-1, keepdims=True)
    expected = (mask * (pi_o * weights**2).sum(axis=-1)).sum(axis=0).mean()
    penalty = similarity_penalty(th.tensor(weights), th.tensor(mask), action_weights=th.tensor(pi_o))
    assert penalty.item() == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_disagreement_mask_is_a_constant():
    aux_gradients = th.tensor([[[1.0, -3.0]], [[-2.0, 0.5]]], requires_grad=True)  # [m, B, A]
    target_gradient = th.tensor([[1.0, 1.0]], requires_grad=True)  # [B, A]
    weights = th.tensor([[2.0], [-1.0]], requires_grad=True)
    mask = disagreement_mask(aux_gradients, target_gradient)
    assert not mask.requires_grad
    penalty = similarity_penalty(weights, mask)
    grads = th.autograd.grad(penalty, [aux_gradients, target_gradient, weights], allow_unused=True)
    for grad in grads[:2]:
        assert grad is None or th.all(grad == 0)
    assert th.all(grads[2] != 0)


@pytest.mark.parametrize("shape", [(5,), (3, 4)])
@pytest.mark.parametrize("n_aux", [2, 3, 8])
@pytest.mark.parametrize("advantage", [False, True])
def test_fusion_is_differentiable_in_free_weights(n_aux: int, shape: tuple[int, ...], advantage: bool):
    generator = th.Generator().manual_seed(n_aux)
    values = 10 * th.randn(n_aux + 1, *shape, generator=generator, dtype=th.float64)
    free_weights = th.randn(n_aux - 1, *shape, generator=generator, dtype=th.float64, requires_grad=True)
    baseline = scale = None
    if advantage:
        baseline = values.mean(dim=tuple(range(1, values.dim())), keepdim=True)
        scale = th.rand(n_aux + 1, generator=generator, dtype=th.float64) + 0.5
    fusion = fuse(values, free_weights, baseline, scale)
    for name in ("weights", "confidences", "log_confidences", "scaled_values"):
        (grad,) = th.autograd.grad(getattr(fusion, name).pow(2).sum(), free_weights, retain_graph=True)
        assert th.all(th.isfinite(grad)), name
        assert grad.abs().sum() > 0, name


@given(
    logits=arrays(np.float64, (2, 4), elements=st.floats(-5, 5)),
    q_values=arrays(np.float64, (4,), elements=st.floats(-10, 10)),
    alpha=st.floats(0.05, 5.0),
    kl_coef=st.floats(0.0, 100.0),
)
def test_with_one_auxiliary_the_bound_is_sac_on_q_o_plus_the_kl_beyond_the_paper(logits, q_values, alpha, kl_coef):
    # m = 1, Discrete (exact expectations): lambda = 1 and q_1 = Q_o, so Eq. 8 is
    # KL(pi_o || pi_1) + E_{pi_o}[log pi_1 - Q_o / alpha] = E_{pi_o}[log pi_o - Q_o / alpha], whatever pi_1 is;
    # kl_coef adds (kl_coef - 1) KL(pi_o || pi_1) to that.
    log_probs = th.log_softmax(th.tensor(logits), dim=-1)  # [pi_o, pi_1]
    pi_o, log_pi_o, log_pi_1 = log_probs[0].exp(), log_probs[0], log_probs[1]
    kl = (pi_o * (log_pi_o - log_pi_1)).sum()
    q = th.tensor(q_values)
    fusion = Fusion(
        weights=th.ones(1, 1, 4, dtype=th.float64),
        confidences=th.ones(1, 1, 4, dtype=th.float64),
        log_confidences=th.zeros(1, 1, 4, dtype=th.float64),
        scaled_values=q.view(1, 1, 4),
    )
    bound = distillation_bound(
        th.ones(1, 1, dtype=th.float64),
        kl.view(1, 1),
        fusion,
        log_pi_1.view(1, 1, 4),
        th.tensor([alpha], dtype=th.float64),
        action_weights=pi_o.view(1, 4),
        kl_coef=kl_coef,
    )
    sac_objective = (pi_o * (log_pi_o - q / alpha)).sum()
    assert bound.item() == pytest.approx((sac_objective + (kl_coef - 1) * kl).item(), rel=1e-9, abs=1e-9)


def test_a_component_with_lambda_exactly_zero_leaves_the_bound_in_closed_form():
    # m = 2, z = 0: the non-pivot weight is 0, so lambda = (1, 0) and q_1 = Q_o. The bound is then exactly
    # KL_1 + log pi_1(a) - Q_o / alpha; a floored log lambda_2 = log 1e-12 = -27.6 would dominate it once
    # Q_o / alpha > 27.6.
    target_q, alpha = 60.0, 1.0
    values = th.tensor([[2.0], [-1.0], [target_q]], dtype=th.float64, requires_grad=True)
    free_weights = th.zeros(1, 1, dtype=th.float64, requires_grad=True)
    fusion = fuse(values, free_weights)
    assert fusion.confidences[:, 0].tolist() == [1.0, 0.0]
    kl_to_aux = th.tensor([[0.2], [1.5]], dtype=th.float64)
    aux_log_prob = th.tensor([[-1.0], [0.3]], dtype=th.float64)
    aux_ent_coef = th.full((2,), alpha, dtype=th.float64)

    bound = distillation_bound(fusion.confidences, kl_to_aux, fusion, aux_log_prob, aux_ent_coef)

    assert bound.item() == pytest.approx(0.2 + -1.0 - target_q / alpha, rel=1e-12)
    bound.sum().backward()
    assert th.all(th.isfinite(values.grad)) and th.all(th.isfinite(free_weights.grad))


@given(fusion_cases(aux_elements=st.floats(-PIVOT_GUARD / 2, PIVOT_GUARD / 2), target_elements=st.floats(0.5, 1e3)))
def test_states_where_every_aux_q_is_near_zero_are_marked_guarded(case):
    # There no finite w meets Eq. 1 (sum_i w_i Q_i is at most m |w| guard / 2, far from Q_o >= 0.5 here).
    aux_values, target_values, free_weights = case
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    assert fusion.guarded.shape == target_values.shape
    assert th.all(fusion.guarded)


@given(fusion_cases(aux_elements=st.floats(PIVOT_GUARD, 1e6) | st.floats(-1e6, -PIVOT_GUARD)))
def test_the_constraint_holds_wherever_the_fusion_is_not_guarded(case):
    aux_values, target_values, free_weights = case
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    assert not fusion.guarded.any()
    fused = (fusion.confidences * fusion.scaled_values).sum(dim=0)
    assert th.all((fused - target_values).abs() <= rounding_tolerance(fusion.weights, aux_values, target_values))


def test_the_mean_over_unguarded_states_drops_the_guarded_ones_and_their_gradient():
    per_state = th.tensor([1.0, 2.0, 1e30, 3.0], dtype=th.float64, requires_grad=True)
    guarded = th.tensor([False, False, True, False])
    mean = mean_over_unguarded_states(per_state, guarded)
    assert mean.item() == pytest.approx(2.0)
    mean.backward()
    assert per_state.grad.tolist() == [1 / 3, 1 / 3, 0.0, 1 / 3]
    # Every state guarded: no distillation at all, not a NaN.
    assert mean_over_unguarded_states(per_state, th.ones(4, dtype=th.bool)).item() == 0.0


@pytest.mark.parametrize("n_aux", [1, 3])
def test_the_constraint_holds_with_shaping_values_a_million_times_q_o(n_aux: int):
    # float32 critic values, as MRF's critics give them: aux values ~1e6, Q_o ~1, z ~1. In float32 the pivot's
    # Q_o - sum_j z_j Q_j loses Q_o to rounding (about 0.06 of it per 1e6); the fusion runs in float64.
    generator = th.Generator().manual_seed(0)
    aux_values = 1e6 * (1 + th.rand(n_aux, 64, generator=generator))  # [m, B]
    target_values = th.rand(64, generator=generator) + 0.5  # [B]
    free_weights = th.randn(n_aux - 1, 64, generator=generator)  # [m - 1, B]
    fusion = fuse(th.cat([aux_values, target_values.unsqueeze(0)]), free_weights)
    fused = (fusion.confidences * fusion.scaled_values).sum(dim=0)
    th.testing.assert_close(fused, target_values.double(), rtol=1e-6, atol=0)
