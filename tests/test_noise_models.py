"""The noise-model registry (issue 18): every model's NumPy sampler against its torch distribution.

Per model (parametrized): the sampler's and the distribution's samples have the mean and covariance of the
closed-form ``Σ_u`` (within Z standard errors of the sample moments, fixed seeds), and the distribution's
log-density is the closed-form Gaussian density of ``N(μ, Σ_u)`` (SciPy; for a degenerate ``Σ_u`` the density
on its support). Then the limits (one per option, shared by measurement and learning) and the closed forms of
colored noise over an episode.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from taskexp.errors import ConfigError, TaskexpError
from taskexp.exploration.colored import ColoredActionNoise, colored_sequences, sequence_correlation, summed_variance
from taskexp.exploration.limits import BETA, NSR, POWER, _largest_finite_power
from taskexp.exploration.models import (
    ENTROPY_METHOD_MODELS,
    LEARNING_METHOD_MODELS,
    NOISE_MODELS,
    check_method_options,
    noise_model,
)
from taskexp.exploration.noise import JointSpaceNoise, TaskSpaceNoise, nsr_standard_deviations

Z = 5.0  # standard errors allowed in sampled checks
SAMPLES = 40_000

# (name, model, robot (n, m)): every kind, with and without null-space noise, several powers
CASES = [
    ("gaussian", JointSpaceNoise(0.7), (4, 2)),
    ("task-space p=0 NSR 50", TaskSpaceNoise(0.0, *nsr_standard_deviations(4, 2, 0.8, 50.0)), (4, 2)),
    ("task-space p=-1", TaskSpaceNoise(-1.0, 0.6, 0.3), (7, 3)),
    ("task-space p=1.5 NSR 100", TaskSpaceNoise(1.5, 0.9, 0.0), (4, 2)),
    ("task-space p=0 m=n", TaskSpaceNoise(0.0, 0.5, 0.2), (3, 3)),
    ("colored beta=0", ColoredActionNoise(0.6, 0.0, 64), (4, 2)),
    ("colored beta=2", ColoredActionNoise(0.6, 2.0, 64), (4, 2)),
]


def _jacobian(n: int, m: int, seed: int = 0) -> np.ndarray:
    """One well-conditioned random Jacobian, shape ``(1, m, n)``."""
    return np.random.default_rng(seed).normal(size=(1, m, n))


def _moment_tolerance(covariance: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Z standard errors of the sample mean and the sample covariance of ``N(0, Σ)``:
    ``Var(x̄_i) = Σ_ii / N`` and ``Var(Σ̂_ij) = (Σ_ij² + Σ_ii Σ_jj) / N``."""
    diag = np.diag(covariance)
    return Z * np.sqrt(diag / count) + 1e-12, Z * np.sqrt((covariance**2 + np.outer(diag, diag)) / count) + 1e-12


def _check_moments(samples: np.ndarray, covariance: np.ndarray) -> None:
    mean_tol, cov_tol = _moment_tolerance(covariance, len(samples))
    assert np.all(np.abs(samples.mean(0)) <= mean_tol)
    assert np.all(np.abs(np.cov(samples.T) - covariance) <= cov_tol)


def test_registry_names_every_model_and_method():
    assert set(NOISE_MODELS) == {"gaussian", "task-space", "colored"}
    assert set(ENTROPY_METHOD_MODELS.values()) <= set(NOISE_MODELS) >= set(LEARNING_METHOD_MODELS.values())
    from taskexp.exploration.measure import SAMPLING_METHODS
    from taskexp.methods import METHODS

    assert set(ENTROPY_METHOD_MODELS) == set(SAMPLING_METHODS)
    assert set(LEARNING_METHOD_MODELS) <= set(METHODS) and set(METHODS) - set(LEARNING_METHOD_MODELS) == {"gsde"}
    assert noise_model("colored") is ColoredActionNoise
    with pytest.raises(TaskexpError, match="unknown noise model 'pink'"):
        noise_model("pink")


@pytest.mark.parametrize(("name", "model", "shape"), CASES, ids=[c[0] for c in CASES])
def test_numpy_sampler_and_torch_distribution_agree_in_law(name, model, shape):
    """Both samplers' mean and covariance match the closed-form Σ_u (fixed seeds, Z standard errors)."""
    n, m = shape
    jacobian = _jacobian(n, m)
    covariance = model.covariance(jacobian)[0]
    assert model.mean_squared_norm(jacobian)[0] == pytest.approx(np.trace(covariance))
    _check_moments(model.sample(jacobian, np.random.default_rng(1), SAMPLES)[0], covariance)
    torch.manual_seed(2)
    distribution = model.distribution(torch.zeros(1, n, dtype=torch.float64), torch.as_tensor(jacobian))
    assert tuple(distribution.batch_shape) == (1,) and tuple(distribution.event_shape) == (n,)
    drawn = distribution.sample((SAMPLES,))[:, 0].numpy()
    _check_moments(drawn, covariance)


@pytest.mark.parametrize(("name", "model", "shape"), CASES, ids=[c[0] for c in CASES])
def test_torch_log_density_is_the_closed_form_density_of_the_numpy_model(name, model, shape):
    """``log π(u)`` of the torch distribution equals ``log N(u; μ, Σ_u)`` with the sampler's Σ_u (SciPy), at
    the sampler's own draws shifted by μ; for a singular Σ_u (100 % NSR) the density on its support."""
    n, m = shape
    jacobian = _jacobian(n, m, seed=3)
    mean = np.random.default_rng(4).normal(size=(1, n))
    actions = mean + model.sample(jacobian, np.random.default_rng(5), 50)[0]  # on the support
    covariance = model.covariance(jacobian)[0]
    singular = np.linalg.matrix_rank(covariance) < n
    expected = scipy.stats.multivariate_normal(mean[0], covariance, allow_singular=singular).logpdf(actions)
    distribution = model.distribution(torch.as_tensor(mean), torch.as_tensor(jacobian))
    log_prob = distribution.log_prob(torch.as_tensor(actions[:, None, :]))[:, 0].numpy()
    assert log_prob == pytest.approx(expected, rel=1e-9, abs=1e-9)
    entropy = scipy.stats.multivariate_normal(mean[0], covariance, allow_singular=singular).entropy()
    assert float(distribution.entropy()[0]) == pytest.approx(entropy, rel=1e-9, abs=1e-9)


def test_task_space_distribution_takes_one_numpy_std_per_batch_entry():
    """A NumPy σ_v is per batch entry (the sampler's convention); the distribution reads it the same way."""
    jacobian = np.stack([_jacobian(4, 2, s)[0] for s in range(3)])
    model = TaskSpaceNoise(0.0, np.array([0.2, 0.5, 1.1]), 0.3)
    distribution = model.distribution(torch.zeros(3, 4, dtype=torch.float64), torch.as_tensor(jacobian))
    assert np.allclose(distribution.covariance_matrix.numpy(), model.covariance(jacobian), atol=1e-12)
    with pytest.raises(TaskexpError, match="tensors"):
        TaskSpaceNoise(0.0, torch.ones(2), 0.3).sample(jacobian, np.random.default_rng(0), 2)


def test_gaussian_distribution_is_sb3s_diagonal_gaussian():
    """PPO scores actions with SB3's ``DiagGaussianDistribution``: the gaussian model's distribution is it."""
    from stable_baselines3.common.distributions import DiagGaussianDistribution

    mean = torch.randn(5, 4, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    actions = mean + torch.randn(5, 4, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    sb3 = DiagGaussianDistribution(4).proba_distribution(mean, torch.full((4,), math.log(0.7), dtype=torch.float64))
    for model in (JointSpaceNoise(0.7), ColoredActionNoise(0.7, 1.0, 30)):
        ours = model.distribution(mean)
        assert torch.allclose(ours.log_prob(actions), sb3.log_prob(actions), atol=1e-12)
        assert torch.allclose(ours.entropy(), sb3.entropy(), atol=1e-12)


def test_the_taas_policy_builds_its_distribution_from_the_registry_model():
    from taskexp.taas.distribution import TaskSpaceGaussian

    noise = TaskSpaceNoise(0.5, torch.tensor([0.4, 0.9]), None)  # the policy's learnable σ_v, 100 % NSR
    dist = noise.distribution(torch.zeros(1, 4), torch.as_tensor(_jacobian(4, 2)))
    assert isinstance(dist, TaskSpaceGaussian) and dist.null_std is None and dist.power == 0.5
    assert torch.equal(dist.task_std, torch.tensor([0.4, 0.9]))
    with pytest.raises(TaskexpError, match="needs the Jacobian"):
        noise.distribution(torch.zeros(1, 4))


# ------------------------------------------------------------------------------------ the limits
@pytest.mark.parametrize(("limit", "inside", "outside"), [
    (POWER, [-20, 0, 2.5, 20.0], [-20.01, 21, float("nan"), float("inf"), None, True, "1"]),
    (NSR, [0, 50, 100.0], [-0.1, 100.1, float("nan")]),
    (BETA, [0, 1, 2.0], [-0.5, 2.5, float("nan"), True]),
])
def test_each_limit_accepts_its_interval_and_refuses_in_one_line(limit, inside, outside):
    for value in inside:
        assert limit.check(value) == float(value) and value in limit
    for value in outside:
        with pytest.raises(ConfigError) as caught:
            limit.check(value)
        assert caught.value.field == limit.field and "\n" not in str(caught.value)
        assert value not in limit


def test_the_power_limit_keeps_both_samplers_finite_at_the_singular_value_floor():
    """|p| = 20 at an all-zero Jacobian (every singular value at the floor 1e-6): the NumPy sampler, its
    covariance and the float64 torch density stay finite; float64 would hold up to |p| = 25."""
    assert _largest_finite_power() == 25.0 and POWER.high < _largest_finite_power()
    jacobian = np.zeros((1, 2, 4))
    for power in (-POWER.high, POWER.high):
        from taskexp.exploration.noise import task_std_for_norm

        model = TaskSpaceNoise(power, task_std_for_norm(jacobian, power, 1e6, "per-config"), 0.5)
        actions = model.sample(jacobian, np.random.default_rng(0), 10)
        assert np.isfinite(actions).all() and np.isfinite(model.covariance(jacobian)).all()
        distribution = model.distribution(torch.zeros(1, 4, dtype=torch.float64), torch.as_tensor(jacobian))
        assert torch.isfinite(distribution.log_prob(torch.as_tensor(actions[0][:, None, :]))).all()


@pytest.mark.parametrize(("method", "option", "value"), [
    ("taas", "power", POWER.high), ("taas", "power", -POWER.high), ("taas", "nsr", 100.0), ("colored", "beta", 2.0),
])
def test_learning_and_measurement_accept_the_same_boundary_values(method, option, value):
    """A learning run's configuration agrees with the shared limit at the boundary and just beyond it."""
    from taskexp.agents.config import RunConfig

    assert check_method_options(method, {option: value}) == {option: value}
    assert getattr(RunConfig("planar-reach", method, 1.0, 0, 1000, **{option: value}), option) == value
    beyond = value + math.copysign(0.5, value)
    with pytest.raises(ConfigError):
        check_method_options(method, {option: beyond})
    with pytest.raises(ConfigError) as caught:
        RunConfig("planar-reach", method, 1.0, 0, 1000, **{option: beyond})
    assert caught.value.field == option


# ------------------------------------------------------------------- colored noise over an episode
@pytest.mark.parametrize("length", [8, 9, 64])
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_colored_sequences_have_the_closed_form_circulant_covariance(beta, length):
    """The sample covariance of 40,000 sequences equals ``R((s − t) mod T)`` entry by entry (Z standard errors)."""
    sequences = colored_sequences(beta, (SAMPLES, length), np.random.default_rng(int(10 * beta) + length))
    correlation = sequence_correlation(beta, length)
    lags = (np.arange(length)[None, :] - np.arange(length)[:, None]) % length
    expected = correlation[lags]
    _, tolerance = _moment_tolerance(expected, SAMPLES)
    assert np.all(np.abs(sequences.T @ sequences / SAMPLES - expected) <= tolerance)
    assert correlation[0] == pytest.approx(1.0)
    assert np.sum(expected) == pytest.approx(summed_variance(beta, length), rel=1e-12)  # 1ᵀ R 1


def test_white_sequences_are_uncorrelated_and_sum_to_variance_t():
    assert np.allclose(sequence_correlation(0.0, 300)[1:], 0.0, atol=1e-12)
    assert summed_variance(0.0, 300) == pytest.approx(300.0) and summed_variance(0.0, 301) == pytest.approx(301.0)
    assert summed_variance(1.5, 1) == 1.0 and np.array_equal(sequence_correlation(1.5, 1), [1.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 1.99), st.floats(0.001, 0.01), st.integers(2, 500))
def test_property_summed_variance_grows_with_beta(beta, step, length):
    """``V_β(T) = T² / (1 + 2 Σ_k k^{−β} + [(T/2)^{−β}])`` increases with β, from T at β = 0, up to T².

    For T ≤ 3 every non-zero frequency has |k| = 1 (k^{−β} = 1), so V_β(T) = T for every β.
    """
    low, high = summed_variance(beta, length), summed_variance(beta + step, length)
    if length <= 3:
        assert low == pytest.approx(length, rel=1e-12) and high == pytest.approx(length, rel=1e-12)
    else:
        assert length - 1e-9 <= low < high <= length**2
    dc = 1.0
    terms = np.arange(1, (length + 1) // 2, dtype=float) ** (-beta)
    nyquist = (length / 2) ** (-beta) if length % 2 == 0 else 0.0
    assert low == pytest.approx(length**2 * dc / (dc + 2 * terms.sum() + nyquist), rel=1e-9)


def test_colored_model_episodes_step_through_the_sequences():
    model = ColoredActionNoise(0.5, 2.0, 50)
    episodes = model.episodes((3, 2), 4, np.random.default_rng(0))
    assert episodes.shape == (3, 2, 50, 4)
    again = 0.5 * np.moveaxis(colored_sequences(2.0, (3, 2, 4, 50), np.random.default_rng(0)), -1, -2)
    assert np.array_equal(episodes, again)
    assert np.allclose(model.summed_covariance(4), 0.25 * summed_variance(2.0, 50) * np.eye(4))
    with pytest.raises(ConfigError, match="beta"):
        ColoredActionNoise(0.5, 3.0, 50)
    with pytest.raises(ValueError, match="length"):
        ColoredActionNoise(0.5, 1.0, 0)
