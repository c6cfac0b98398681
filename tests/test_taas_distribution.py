"""TAAS action distribution (thesis §4.5) against SciPy Gaussians and independent algebra."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats
from stable_baselines3.common.distributions import DiagGaussianDistribution

from taskexp.exploration.noise import nsr_standard_deviations
from taskexp.robots import load
from taskexp.taas import TaskSpaceGaussian

POWERS = [-1.0, -0.5, 0.0, 1.0, 2.0]
SHAPES = [(2, 4), (3, 7), (1, 3)]  # (m, n), redundant robots


def f64(array) -> torch.Tensor:
    return torch.as_tensor(np.asarray(array), dtype=torch.float64)


def reference_covariance(jacobian: np.ndarray, power: float, task_std: np.ndarray, null_std: float) -> np.ndarray:
    """``Σ_u = J_p† Σ_v J_p†ᵀ + σ₀² (I − J_p†J_p)`` (§4.5) from NumPy's SVD, independently of taskexp."""
    m, n = jacobian.shape
    u, s, vh = np.linalg.svd(jacobian)
    k = min(m, n)
    method = vh[:k].T @ np.diag(s**power) @ u[:, :k].T  # V P S^p Uᵀ
    pseudo = u[:, :k] @ np.diag(s ** (-power)) @ vh[:k]  # U S^-p Pᵀ Vᵀ
    return method @ np.diag(task_std**2) @ method.T + null_std**2 * (np.eye(n) - method @ pseudo)


def random_case(rng: np.random.Generator, batch: int, m: int, n: int):
    mean = rng.normal(size=(batch, n))
    jacobian = rng.normal(size=(batch, m, n))
    task_std = rng.uniform(0.3, 1.5, size=m)  # non-isotropic Σ_v
    return mean, jacobian, task_std


# ---- density, covariance, entropy against SciPy ---------------------------------------------


@pytest.mark.parametrize("m,n", SHAPES)
@pytest.mark.parametrize("power", POWERS)
def test_log_prob_equals_scipy_gaussian_with_taas_covariance(rng, m, n, power):
    mean, jacobian, task_std = random_case(rng, 6, m, n)
    null_std = 0.4
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(null_std), power)
    actions = dist.sample() + 0.3 * torch.randn(6, n, dtype=torch.float64)  # off-sample points too
    expected = [
        stats.multivariate_normal(mean[i], reference_covariance(jacobian[i], power, task_std, null_std))
        .logpdf(actions[i].numpy())
        for i in range(6)
    ]
    np.testing.assert_allclose(dist.log_prob(actions).numpy(), expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0])
def test_covariance_matrix_matches_reference(rng, power):
    mean, jacobian, task_std = random_case(rng, 4, 2, 4)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(0.7), power)
    expected = np.stack([reference_covariance(j, power, task_std, 0.7) for j in jacobian])
    np.testing.assert_allclose(dist.covariance_matrix.numpy(), expected, atol=1e-10)


@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0])
def test_sample_mean_and_covariance_match_sigma_u(rng, power):
    torch.manual_seed(7)
    mean, jacobian, task_std = random_case(rng, 3, 2, 4)
    jacobian /= np.linalg.norm(jacobian, axis=(-2, -1), keepdims=True) / 2  # moderate singular values
    null_std = 0.5
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(null_std), power)
    num_samples = 100_000
    samples = dist.sample(torch.Size((num_samples,))).numpy()  # (S, B, n)
    assert samples.shape == (num_samples, 3, 4)
    for i in range(3):
        sigma = reference_covariance(jacobian[i], power, task_std, null_std)
        x = samples[:, i]
        # Standard errors: mean σ_ii/√N, covariance entry √((σ_ii σ_jj + σ_ij²)/N); 5 of them.
        mean_tol = 5 * np.sqrt(np.diag(sigma) / num_samples)
        assert np.all(np.abs(x.mean(0) - mean[i]) < mean_tol)
        cov_tol = 5 * np.sqrt((np.outer(np.diag(sigma), np.diag(sigma)) + sigma**2) / num_samples)
        assert np.all(np.abs(np.cov(x.T) - sigma) < cov_tol)


@pytest.mark.parametrize("m,n", SHAPES)
@pytest.mark.parametrize("power", POWERS)
def test_entropy_equals_closed_form_gaussian_entropy(rng, m, n, power):
    mean, jacobian, task_std = random_case(rng, 5, m, n)
    null_std = 0.3
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(null_std), power)
    for i in range(5):
        sigma = reference_covariance(jacobian[i], power, task_std, null_std)
        closed_form = 0.5 * np.linalg.slogdet(2 * np.pi * np.e * sigma)[1]  # eq. 3.2
        assert dist.entropy()[i].item() == pytest.approx(closed_form, abs=1e-9)
        assert dist.entropy()[i].item() == pytest.approx(stats.multivariate_normal(mean[i], sigma).entropy(), abs=1e-9)


def test_entropy_is_mean_negative_log_prob(rng):
    torch.manual_seed(3)
    mean, jacobian, task_std = random_case(rng, 2, 2, 4)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(0.6), 1.0)
    monte_carlo = -dist.log_prob(dist.sample(torch.Size((50_000,)))).mean(0)
    np.testing.assert_allclose(monte_carlo.numpy(), dist.entropy().numpy(), atol=0.03)


# ---- 100 % NSR: degenerate distribution on the task subspace ---------------------------------


@pytest.mark.parametrize("power", POWERS)
def test_full_nsr_samples_have_no_null_space_component(rng, power):
    mean, jacobian, task_std = random_case(rng, 8, 2, 4)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), None, power)
    delta = (dist.sample(torch.Size((100,))) - f64(mean)).numpy()  # (S, B, n)
    projector = np.eye(4) - np.linalg.pinv(jacobian) @ jacobian  # independent of JacobianMethod
    null_part = np.einsum("bij,sbj->sbi", projector, delta)
    assert np.abs(null_part).max() < 1e-9 * max(1.0, np.abs(delta).max())


@pytest.mark.parametrize("m,n", SHAPES)
@pytest.mark.parametrize("power", POWERS)
def test_full_nsr_log_prob_is_density_on_task_subspace(rng, m, n, power):
    """Two independent forms: the m-dim Gaussian of ``J_p(u−μ)`` plus ``log|det J_p|``, and
    the Lebesgue density of the subspace coordinates ``V_kᵀ(u−μ) ~ N(0, S^p Uᵀ Σ_v U S^p)``."""
    mean, jacobian, task_std = random_case(rng, 5, m, n)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), None, power)
    actions = dist.sample()
    log_prob = dist.log_prob(actions).numpy()
    assert dist.null_std is None and not dist.uses_null_space
    for i in range(5):
        u, s, vh = np.linalg.svd(jacobian[i])
        delta = actions[i].numpy() - mean[i]
        pseudo = u @ np.diag(s ** (-power)) @ vh[:m]
        task = stats.multivariate_normal(np.zeros(m), np.diag(task_std**2)).logpdf(pseudo @ delta)
        assert log_prob[i] == pytest.approx(task - power * np.log(s).sum(), abs=1e-9)
        coordinate_cov = np.diag(s**power) @ u.T @ np.diag(task_std**2) @ u @ np.diag(s**power)
        coordinates = stats.multivariate_normal(np.zeros(m), coordinate_cov).logpdf(vh[:m] @ delta)
        assert log_prob[i] == pytest.approx(coordinates, abs=1e-9)
    expected_entropy = [
        stats.multivariate_normal(np.zeros(m), np.diag(task_std**2)).entropy()
        + power * np.log(np.linalg.svd(j)[1]).sum()
        for j in jacobian
    ]
    np.testing.assert_allclose(dist.entropy().numpy(), expected_entropy, atol=1e-9)


def test_null_space_noise_changes_entropy_by_the_null_term(rng):
    mean, jacobian, task_std = random_case(rng, 3, 2, 4)
    with_null = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(0.2), 0.5)
    without = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), None, 0.5)
    null_term = 2 * (0.5 + 0.5 * math.log(2 * math.pi) + math.log(0.2))  # n − m = 2 dimensions
    np.testing.assert_allclose((with_null.entropy() - without.entropy()).numpy(), null_term, atol=1e-12)


# ---- NSR 0 %, p = 0: SB3's diagonal Gaussian -------------------------------------------------


@pytest.mark.parametrize("std_old", [0.3, 1.0, 2.5])
def test_zero_nsr_power_zero_is_diagonal_gaussian(rng, std_old):
    mean, jacobian, _ = random_case(rng, 16, 2, 4)
    task_std, null_std = nsr_standard_deviations(4, 2, std_old, 0.0)
    assert task_std == pytest.approx(std_old) and null_std == pytest.approx(std_old)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64([task_std, task_std]), f64(null_std), 0.0)
    actions = f64(mean + rng.normal(scale=2 * std_old, size=mean.shape))
    sb3 = DiagGaussianDistribution(4).proba_distribution(f64(mean), f64(np.full(4, np.log(std_old))))
    torch.testing.assert_close(dist.log_prob(actions), sb3.log_prob(actions), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(dist.entropy(), sb3.entropy(), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(dist.covariance_matrix, std_old**2 * torch.eye(4, dtype=torch.float64).expand(16, 4, 4))


def test_zero_nsr_power_zero_float32_matches_sb3_to_float_tolerance(rng):
    mean = torch.as_tensor(rng.normal(size=(64, 4)), dtype=torch.float32)
    jacobian = f64(load("planar4").jacobian(rng.uniform(-np.pi, np.pi, size=(64, 4))))  # the policy's dtypes
    log_std = torch.tensor(np.log(0.8), dtype=torch.float32)
    dist = TaskSpaceGaussian(mean, jacobian, log_std.exp().expand(2), log_std.exp(), 0.0)
    actions = dist.sample()
    sb3 = DiagGaussianDistribution(4).proba_distribution(mean, log_std.expand(4))
    assert dist.log_prob(actions).dtype == torch.float32
    torch.testing.assert_close(dist.log_prob(actions), sb3.log_prob(actions), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(dist.entropy(), sb3.entropy(), rtol=1e-6, atol=1e-6)


# ---- gradients and singular configurations ---------------------------------------------------


@pytest.mark.parametrize("null", [True, False])
@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0])
def test_gradients_reach_mean_and_log_stds(rng, power, null):
    mean, jacobian, task_std = random_case(rng, 5, 2, 4)
    mean_t = f64(mean).requires_grad_()
    task_log_std = f64(np.log(task_std)).requires_grad_()
    null_log_std = f64(np.log(0.5)).requires_grad_()
    dist = TaskSpaceGaussian(mean_t, f64(jacobian), task_log_std.exp(), null_log_std.exp() if null else None, power)
    actions = dist.sample()
    assert not actions.requires_grad  # sample() is detached; rsample() is not
    (dist.log_prob(actions).sum() + dist.entropy().sum()).backward()
    for grad in [mean_t.grad, task_log_std.grad] + ([null_log_std.grad] if null else []):
        assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0
    if not null:
        assert null_log_std.grad is None


def test_rsample_is_reparametrised(rng):
    mean, jacobian, task_std = random_case(rng, 3, 2, 4)
    task_log_std = f64(np.log(task_std)).requires_grad_()
    mean_t = f64(mean).requires_grad_()
    dist = TaskSpaceGaussian(mean_t, f64(jacobian), task_log_std.exp(), f64(0.5))
    dist.rsample().sum().backward()
    torch.testing.assert_close(mean_t.grad, torch.ones_like(mean_t))
    assert task_log_std.grad is not None and task_log_std.grad.abs().sum() > 0


@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0, 2.0])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_log_prob_finite_near_singular_jacobians(power, dtype):
    robot = load("planar4")
    q = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, np.pi, 0.0, 0.0], [1e-7, -1e-7, 0.0, 1e-8], [0.3, 0.0, 0.0, 0.0]])
    jacobian = f64(robot.jacobian(q))  # outstretched / folded arms: rank 1
    mean = torch.zeros(4, 4, dtype=dtype, requires_grad=True)
    task_log_std = torch.zeros(2, dtype=dtype, requires_grad=True)
    for null_std in [torch.tensor(0.5, dtype=dtype), None]:
        dist = TaskSpaceGaussian(mean, jacobian, task_log_std.exp(), null_std, power)
        actions = dist.sample()
        assert torch.isfinite(actions).all()
        log_prob = dist.log_prob(actions)
        assert torch.isfinite(log_prob).all() and torch.isfinite(dist.entropy()).all()
        mean.grad = task_log_std.grad = None
        log_prob.sum().backward()
        assert torch.isfinite(mean.grad).all() and torch.isfinite(task_log_std.grad).all()


# ---- batching, shapes, non-redundant robots --------------------------------------------------


@pytest.mark.parametrize("null", [True, False])
def test_batched_equals_per_sample(rng, null):
    mean, jacobian, task_std = random_case(rng, 7, 3, 6)
    null_std = f64(0.4) if null else None
    batched = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), null_std, 0.7)
    actions = batched.sample()
    for i in range(7):
        single = TaskSpaceGaussian(f64(mean[i]), f64(jacobian[i]), f64(task_std), null_std, 0.7)
        assert single.batch_shape == torch.Size(())
        torch.testing.assert_close(single.log_prob(actions[i]), batched.log_prob(actions)[i])
        torch.testing.assert_close(single.entropy(), batched.entropy()[i])
    many = batched.sample(torch.Size((5, 2)))
    assert many.shape == (5, 2, 7, 6) and batched.log_prob(many).shape == (5, 2, 7)


def test_per_sample_task_std_and_sb3_style_interface(rng):
    mean, jacobian, _ = random_case(rng, 4, 2, 4)
    task_std = f64(rng.uniform(0.5, 1.0, size=(4, 2)))  # one σ_v per batch entry
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), task_std, f64(0.5), 0.0)
    for i in range(4):
        single = TaskSpaceGaussian(f64(mean[i]), f64(jacobian[i]), task_std[i], f64(0.5), 0.0)
        torch.testing.assert_close(single.entropy(), dist.entropy()[i])
    torch.testing.assert_close(dist.mode(), f64(mean))
    torch.testing.assert_close(dist.mean, f64(mean))
    torch.testing.assert_close(dist.get_actions(deterministic=True), f64(mean))
    assert dist.get_actions().shape == (4, 4)
    torch.testing.assert_close(dist.variance, dist.covariance_matrix.diagonal(dim1=-2, dim2=-1))


@pytest.mark.parametrize("m,n", [(2, 2), (3, 3), (3, 2), (5, 3)])
@pytest.mark.parametrize("power", [-1.0, 0.0, 1.0])
def test_non_redundant_robots_have_no_null_space(rng, m, n, power):
    mean, jacobian, task_std = random_case(rng, 4, m, n)
    dist = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), f64(0.5), power)  # σ₀ is ignored
    assert dist.null_dim == 0 and not dist.uses_null_space
    actions = dist.sample()
    for i in range(4):
        u, s, vh = np.linalg.svd(jacobian[i])
        method = vh[:n].T @ np.diag(s**power) @ u[:, :n].T
        sigma = method @ np.diag(task_std**2) @ method.T  # u = μ + J_p† v, full rank
        gaussian = stats.multivariate_normal(mean[i], sigma)
        assert dist.log_prob(actions)[i].item() == pytest.approx(gaussian.logpdf(actions[i].numpy()), abs=1e-8)
        assert dist.entropy()[i].item() == pytest.approx(gaussian.entropy(), abs=1e-8)
    without = TaskSpaceGaussian(f64(mean), f64(jacobian), f64(task_std), None, power)
    torch.testing.assert_close(without.log_prob(actions), dist.log_prob(actions))


def test_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="action dimensions"):
        TaskSpaceGaussian(torch.zeros(3, 5), torch.zeros(3, 2, 4), torch.ones(2))
