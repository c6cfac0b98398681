"""Noise models, entropy estimators and the entropy claims of thesis §4.1–4.4, §4.6.1–4.6.2.

Stochastic checks use fixed seeds and tolerances of a few standard errors of the statistic
being checked (given next to each test), so a correct implementation passes for these seeds
and an implementation off by more than a few standard errors fails.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from taskexp.errors import TaskexpError
from taskexp.exploration.gaussian import fitted_gaussian_entropy, gaussian_entropy_of_covariance, histogram_entropy
from taskexp.exploration.measure import EntropySpec, measure, measure_local
from taskexp.exploration.noise import JointSpaceNoise, TaskSpaceNoise, nsr_standard_deviations
from taskexp.robots import load
from taskexp.robots.planar import PlanarArm

Z = 5.0  # standard errors allowed in sampled checks


def spd_power(matrix, exponent):
    w, q = np.linalg.eigh(matrix)
    return (q * w**exponent) @ q.T


def random_spd(d, rng):
    a = rng.standard_normal((d, d))
    return a @ a.T + 0.5 * np.eye(d)


def planar_jacobians(count=5, seed=0):
    arm = PlanarArm()
    return arm.jacobian(arm.sample_configurations(np.random.default_rng(seed), count))


def expected_task_noise_covariance(jacobian, p, mean_squared_norm):
    """Σ_u = σ_v² J_p† J_p†ᵀ = σ_v² Jᵀ (J Jᵀ)^{p-1} J with σ_v² chosen so Tr Σ_u = E‖u‖² (m <= n)."""
    shape = jacobian.T @ spd_power(jacobian @ jacobian.T, p - 1) @ jacobian
    return mean_squared_norm * shape / np.trace(shape)


def sample_covariance_tolerance(covariance, count):
    """Z standard errors of the sample covariance of a zero-mean Gaussian:
    Var(Σ̂_ij) = (Σ_ij² + Σ_ii Σ_jj) / N."""
    diag = np.diag(covariance)
    return Z * np.sqrt((covariance**2 + np.outer(diag, diag)) / count) + 1e-12


# --- Gaussian entropy ---------------------------------------------------------------------


@pytest.mark.parametrize("d", [1, 2, 3, 7])
def test_gaussian_entropy_matches_scipy(d):
    rng = np.random.default_rng(d)
    covariances = np.stack([random_spd(d, rng) for _ in range(4)])
    got = gaussian_entropy_of_covariance(covariances)
    assert got.shape == (4,)
    for value, cov in zip(got, covariances, strict=True):
        assert value == pytest.approx(scipy.stats.multivariate_normal(np.zeros(d), cov).entropy(), abs=1e-10)


def test_gaussian_entropy_of_a_singular_covariance_is_minus_infinity():
    assert gaussian_entropy_of_covariance(np.diag([1.0, 0.0])) == -np.inf
    assert gaussian_entropy_of_covariance(np.eye(2)) == pytest.approx(math.log(2 * math.pi * math.e))


@pytest.mark.parametrize("d", [2, 3])
def test_fitted_gaussian_entropy_converges(d):
    """Var(½ log det Σ̂) ≈ d / (2N) for N samples, so the estimate lies within Z·√(d/2N)."""
    rng = np.random.default_rng(10 + d)
    cov = random_spd(d, rng)
    count = 200_000
    samples = rng.multivariate_normal(np.full(d, 3.0), cov, size=(2, count))  # batch of 2, non-zero mean
    got = fitted_gaussian_entropy(samples)
    assert got.shape == (2,)
    np.testing.assert_allclose(got, gaussian_entropy_of_covariance(cov), atol=Z * math.sqrt(d / (2 * count)))


def test_fitted_gaussian_entropy_is_affine_equivariant():
    """H(A x + b) = H(x) + log|det A| holds exactly for the fitted Gaussian too."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal((50, 2))
    a = np.array([[2.0, 0.3], [-0.4, 0.5]])
    assert fitted_gaussian_entropy(x @ a.T + 7.0) == pytest.approx(
        fitted_gaussian_entropy(x) + math.log(abs(np.linalg.det(a))), abs=1e-10)


# --- histogram entropy --------------------------------------------------------------------


def test_histogram_entropy_of_one_point_per_cell_is_log_of_cells():
    centres = (np.arange(20) + 0.5) / 20
    points = np.stack(np.meshgrid(centres, centres), -1).reshape(-1, 2)
    assert histogram_entropy(points, np.zeros(2), np.ones(2), 400) == pytest.approx(math.log(400), abs=1e-12)
    centres = (np.arange(7) + 0.5) / 7 * 4 - 2  # 400 bins in 3-D → 7 per axis
    cube = np.stack(np.meshgrid(centres, centres, centres), -1).reshape(-1, 3)
    assert histogram_entropy(cube, np.full(3, -2.0), np.full(3, 2.0), 400) == pytest.approx(math.log(343), abs=1e-12)


def test_histogram_cells_per_axis_are_rounded():
    """b = round(bins^(1/d)) cells per axis: 350 bins in the plane → 19 × 19 (√350 ≈ 18.7)."""
    centres = (np.arange(19) + 0.5) / 19
    points = np.stack(np.meshgrid(centres, centres), -1).reshape(-1, 2)
    assert histogram_entropy(points, np.zeros(2), np.ones(2), 350) == pytest.approx(math.log(361), abs=1e-12)


def test_histogram_entropy_of_uniform_points_is_about_log_400():
    """The plug-in estimator's bias is about −(K−1)/(2N) (Miller–Madow); its sd is ≪ that here."""
    count = 400_000
    points = np.random.default_rng(0).uniform([-4.0, -4.0], [4.0, 4.0], size=(count, 2))
    got = histogram_entropy(points, np.full(2, -4.0), np.full(2, 4.0), 400)
    assert got == pytest.approx(math.log(400) - 399 / (2 * count), abs=2e-4)


def test_histogram_entropy_of_one_occupied_cell_is_zero():
    points = np.random.default_rng(1).uniform(0.10, 0.14, size=(500, 2))  # inside cell (2, 2) of 20 × 20
    assert histogram_entropy(points, np.zeros(2), np.ones(2), 400) == pytest.approx(0.0, abs=1e-12)


def test_histogram_entropy_two_equal_cells_batched_and_outside_points():
    low, high = np.zeros(2), np.ones(2)
    two_cells = np.array([[0.01, 0.01]] * 5 + [[0.99, 0.99]] * 5)
    below = np.array([[-5.0, -5.0]] * 5 + [[0.01, 0.01]] * 5)  # outside → nearest border cell (0, 0)
    above = np.array([[5.0, 7.0]] * 4 + [[1.0, 1.0]] * 3 + [[0.99, 0.99]] * 3)  # → cell (19, 19), edge included
    got = histogram_entropy(np.stack([two_cells, below, above]), low, high, 400)
    np.testing.assert_allclose(got, [math.log(2), 0.0, 0.0], atol=1e-12)


# --- noise models: covariance and E‖u‖² ---------------------------------------------------


def test_joint_space_noise_covariance_and_norm():
    jacobians = planar_jacobians(3)
    noise = JointSpaceNoise.for_mean_squared_norm(0.5, 4)
    assert noise.std == pytest.approx(math.sqrt(0.5 / 4))
    np.testing.assert_allclose(noise.covariance(jacobians), np.broadcast_to(0.125 * np.eye(4), (3, 4, 4)))
    np.testing.assert_allclose(noise.mean_squared_norm(jacobians), 0.5)
    count = 100_000
    u = noise.sample(jacobians, np.random.default_rng(0), count)
    assert u.shape == (3, count, 4)
    for batch in u:
        np.testing.assert_array_less(np.abs(np.cov(batch, rowvar=False) - 0.125 * np.eye(4)),
                                     sample_covariance_tolerance(0.125 * np.eye(4), count))
        # ‖u‖²/σ² ~ χ²_n: mean n σ², sd √(2n) σ² per sample.
        assert np.mean(np.sum(batch**2, -1)) == pytest.approx(0.5, abs=Z * math.sqrt(2 * 4) * 0.125 / math.sqrt(count))


@pytest.mark.parametrize("p", [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0])
def test_task_space_noise_covariance_and_norm_for_every_power(p):
    jacobians = planar_jacobians(3, seed=1)
    norm = 0.5
    noise = TaskSpaceNoise.for_mean_squared_norm(jacobians, p, norm)
    expected = np.stack([expected_task_noise_covariance(j, p, norm) for j in jacobians])
    np.testing.assert_allclose(noise.covariance(jacobians), expected, atol=1e-10)
    np.testing.assert_allclose(noise.mean_squared_norm(jacobians), norm, rtol=1e-12)
    count = 100_000
    u = noise.sample(jacobians, np.random.default_rng(1), count)
    for batch, cov in zip(u, expected, strict=True):
        np.testing.assert_array_less(np.abs(batch.T @ batch / count - cov), sample_covariance_tolerance(cov, count))
        # Var‖u‖² = 2 Tr Σ² for a zero-mean Gaussian.
        sd = math.sqrt(2 * np.trace(cov @ cov) / count)
        assert np.mean(np.sum(batch**2, -1)) == pytest.approx(norm, abs=Z * sd)


@pytest.mark.parametrize("nsr", [0.0, 50.0, 90.0, 99.9, 100.0])
def test_null_space_reduction_keeps_the_mean_squared_norm(nsr):
    """Eq. 4.5: E‖u‖² = m σ_v² + (n−m) σ₀² = n σ_old² for every NSR."""
    jacobians = planar_jacobians(3, seed=2)
    n, m, std_old = 4, 2, 0.7
    noise = TaskSpaceNoise.null_space_reduction(n, m, std_old, nsr)
    sigma_0 = (1 - nsr / 100) * std_old
    sigma_v = math.sqrt(n / m * std_old**2 - (n - m) / m * sigma_0**2)
    for jacobian, cov in zip(jacobians, noise.covariance(jacobians), strict=True):
        task_projector = np.linalg.pinv(jacobian) @ jacobian
        expected = sigma_v**2 * task_projector + sigma_0**2 * (np.eye(n) - task_projector)
        np.testing.assert_allclose(cov, expected, atol=1e-10)
    np.testing.assert_allclose(noise.mean_squared_norm(jacobians), n * std_old**2, rtol=1e-12)
    count = 100_000
    u = noise.sample(jacobians, np.random.default_rng(2), count)
    for batch, cov in zip(u, noise.covariance(jacobians), strict=True):
        np.testing.assert_array_less(np.abs(batch.T @ batch / count - cov), sample_covariance_tolerance(cov, count))
        sd = math.sqrt(2 * np.trace(cov @ cov) / count)
        assert np.mean(np.sum(batch**2, -1)) == pytest.approx(n * std_old**2, abs=Z * sd)


def test_full_null_space_reduction_has_no_null_space_component():
    jacobians = planar_jacobians(4, seed=3)
    u = TaskSpaceNoise.null_space_reduction(4, 2, 1.0, 100.0).sample(jacobians, np.random.default_rng(3), 1000)
    for jacobian, batch in zip(jacobians, u, strict=True):
        null_projector = np.eye(4) - np.linalg.pinv(jacobian) @ jacobian
        assert np.abs(batch @ null_projector).max() < 1e-12 * max(1.0, np.abs(batch).max())
    # ... while 0 % NSR does move in the null space.
    u0 = TaskSpaceNoise.null_space_reduction(4, 2, 1.0, 0.0).sample(jacobians, np.random.default_rng(3), 1000)
    assert np.abs(u0[0] @ (np.eye(4) - np.linalg.pinv(jacobians[0]) @ jacobians[0])).max() > 0.1


def test_zero_nsr_is_isotropic_joint_noise():
    """σ₀ = σ_v = σ_old: Σ_u = σ² (J⁺J + I − J⁺J) = σ² I (no benefit without NSR, §4.4)."""
    jacobians = planar_jacobians(3, seed=4)
    cov = TaskSpaceNoise.null_space_reduction(4, 2, 0.8, 0.0).covariance(jacobians)
    np.testing.assert_allclose(cov, np.broadcast_to(0.64 * np.eye(4), cov.shape), atol=1e-12)


def test_power_zero_widens_task_covariance_by_n_over_m():
    """Eq. 4.4: at equal E‖u‖², J Σ_u Jᵀ of p = 0 is n/m times that of joint-space sampling,
    for the scaled Jacobian method and for 100 % NSR alike; checked on samples as well."""
    jacobians = planar_jacobians(4, seed=5)
    n, m, norm = 4, 2, 0.5

    def task_cov(noise):
        return jacobians @ noise.covariance(jacobians) @ jacobians.swapaxes(-1, -2)

    joint = task_cov(JointSpaceNoise.for_mean_squared_norm(norm, n))
    np.testing.assert_allclose(joint, norm / n * jacobians @ jacobians.swapaxes(-1, -2), atol=1e-12)
    np.testing.assert_allclose(task_cov(TaskSpaceNoise.for_mean_squared_norm(jacobians, 0.0, norm)),
                               n / m * joint, atol=1e-10)
    nsr100 = TaskSpaceNoise.null_space_reduction(n, m, math.sqrt(norm / n), 100.0)
    np.testing.assert_allclose(task_cov(nsr100), n / m * joint, atol=1e-10)
    count = 100_000
    u = nsr100.sample(jacobians, np.random.default_rng(5), count)
    for jacobian, batch, cov in zip(jacobians, u, n / m * joint, strict=True):
        v = batch @ jacobian.T
        np.testing.assert_array_less(np.abs(v.T @ v / count - cov), sample_covariance_tolerance(cov, count))


# --- closed-form local entropy: p = 0 is optimal --------------------------------------------


@st.composite
def redundant_jacobians(draw):
    m = draw(st.integers(1, 3))
    n = draw(st.integers(m + 1, 7))
    jacobian = draw(arrays(np.float64, (m, n), elements=st.floats(-2, 2, allow_nan=False, allow_subnormal=False)))
    s = np.linalg.svd(jacobian, compute_uv=False)
    assume(s.min() > 0.05 and s.max() / s.min() < 100)
    return jacobian


@settings(max_examples=80, deadline=None)
@given(jacobian=redundant_jacobians(), norm=st.floats(0.01, 10.0))
def test_property_linearised_entropy_is_maximal_at_power_zero(jacobian, norm):
    """H(N(0, J Σ_u Jᵀ)) at E‖u‖² fixed is concave in p with its maximum at p = 0 (§4.1–4.3),
    and p = 0 beats joint-space sampling by exactly (m/2) log(n/m) (eq. 4.4)."""
    m, n = jacobian.shape

    def entropy(noise):
        return float(gaussian_entropy_of_covariance(jacobian @ noise.covariance(jacobian) @ jacobian.T))

    grid = np.round(np.linspace(-2, 2, 17), 12)
    values = np.array([entropy(TaskSpaceNoise.for_mean_squared_norm(jacobian, p, norm)) for p in grid])
    at_zero = values[grid == 0][0]
    assert np.all(values <= at_zero + 1e-9), dict(zip(grid, values, strict=True))
    joint = entropy(JointSpaceNoise.for_mean_squared_norm(norm, n))
    assert at_zero - joint == pytest.approx(m / 2 * math.log(n / m), abs=1e-9)
    # Direct closed form: ½ log det(2πe E/m J Jᵀ).
    assert at_zero == pytest.approx(0.5 * (m * math.log(2 * math.pi * math.e * norm / m)
                                           + np.linalg.slogdet(jacobian @ jacobian.T)[1]), abs=1e-9)


def test_power_minus_one_and_one_are_symmetric_for_planar_tasks():
    """For m = 2: f(p) = −2 log(s₁^{2p}+s₂^{2p}) + 2p log(s₁s₂) is even in p, so the
    linearised entropies of p and −p coincide (thesis Fig. 4.6's closed form)."""
    jacobian = planar_jacobians(1, seed=6)[0]

    def entropy(p):
        noise = TaskSpaceNoise.for_mean_squared_norm(jacobian, p, 0.5)
        return float(gaussian_entropy_of_covariance(jacobian @ noise.covariance(jacobian) @ jacobian.T))

    for p in (0.5, 1.0, 2.0):
        assert entropy(p) == pytest.approx(entropy(-p), abs=1e-9)
        assert entropy(p) < entropy(0.0)


# --- Monte-Carlo local estimator -----------------------------------------------------------


@pytest.mark.parametrize("method,power,nsr,scaling", [
    ("joint", None, None, None), ("jacobian", -2.0, None, "per-config"), ("jacobian", -1.0, None, "per-config"),
    ("jacobian", 0.0, None, "per-config"), ("jacobian", 1.0, None, "per-config"), ("jacobian", 2.0, None, "per-config"),
    ("jacobian", -1.0, None, "mean"), ("jacobian", 1.0, None, "mean"), ("taas", 0.0, 90.0, None)])
def test_local_estimator_converges_to_the_closed_form_for_small_steps(method, power, nsr, scaling):
    """With Δt = 1e-5 the step is linear and unclipped, so per configuration the fitted
    entropy estimates ½ log det(2πe Δt² J Σ_u Jᵀ): sd ≈ √(m/2S) per configuration,
    bias ≈ −m(m+1)/(4S); over C configurations the mean is within Z·√(m/2SC) + bias.
    Under ``mean`` scaling Σ_u = σ_v² J_p† J_p†ᵀ with one σ_v² = E‖u‖² / mean_c Σ s_i^{2p}(c)."""
    arm = PlanarArm(control_dt=1e-5)
    configs, samples = 40, 2000
    spec = EntropySpec("planar-reach", method, power, nsr, "local", 0.5, configs, samples, seed=3, norm_scaling=scaling)
    assert spec.norm_scaling == scaling
    row = measure_local(spec, arm)
    # E‖u‖² = 0.5 at every configuration, or on average over them: the RMS over all samples is √0.5 either way.
    assert row.rms_action_norm == pytest.approx(math.sqrt(0.5), rel=0.05)
    assert abs(row.entropy - row.analytic) <= row.ci95  # as reported: within the row's own CI
    tolerance = Z * math.sqrt(2 / (2 * samples * configs)) + 2 * 3 / (4 * samples)
    assert row.entropy == pytest.approx(row.analytic, abs=tolerance)
    # The closed form itself, from the Jacobians at the same configurations.
    q = arm.sample_configurations(np.random.default_rng(3), configs)
    jac = arm.jacobian(q)
    if method == "joint":
        cov_u = np.broadcast_to(0.5 / 4 * np.eye(4), (configs, 4, 4))
    elif scaling == "per-config":
        cov_u = np.stack([expected_task_noise_covariance(j, power, 0.5) for j in jac])
    elif scaling == "mean":
        shapes = np.stack([j.T @ spd_power(j @ j.T, power - 1) @ j for j in jac])  # J_p† J_p†ᵀ
        cov_u = 0.5 / np.trace(shapes, axis1=1, axis2=2).mean() * shapes
    else:
        s0 = (1 - nsr / 100) * math.sqrt(0.5 / 4)
        sv2 = 2 * 0.5 / 4 - s0**2
        tp = np.stack([np.linalg.pinv(j) @ j for j in jac])
        cov_u = sv2 * tp + s0**2 * (np.eye(4) - tp)
    closed = np.mean([0.5 * (2 * math.log(2 * math.pi * math.e) + np.linalg.slogdet(1e-10 * j @ c @ j.T)[1])
                      for j, c in zip(jac, cov_u, strict=True)])
    assert row.analytic == pytest.approx(closed, abs=1e-8)


# --- planar arm kinematics -----------------------------------------------------------------


def test_planar_forward_kinematics_at_known_configurations():
    arm = PlanarArm()
    np.testing.assert_allclose(arm.fk(np.zeros(4)), [4.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(arm.fk(np.array([np.pi / 2, 0, 0, 0])), [0.0, 4.0], atol=1e-12)
    np.testing.assert_allclose(arm.fk(np.array([0, np.pi / 2, 0, 0])), [1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(arm.fk(np.array([0, np.pi, 0, 0])), [-2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(PlanarArm((2.0, 0.5)).fk(np.array([np.pi, -np.pi / 2])), [-2.0, 0.5], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(q=arrays(np.float64, 4, elements=st.floats(-2 * math.pi, 2 * math.pi)),
       lengths=st.sampled_from([(1.0, 1.0, 1.0, 1.0), (0.5, 1.5, 0.2, 2.0)]))
def test_property_planar_jacobian_matches_central_differences(q, lengths):
    arm = PlanarArm(lengths)
    h = 1e-6
    numeric = np.stack([(arm.fk(q + h * e) - arm.fk(q - h * e)) / (2 * h) for e in np.eye(4)], axis=-1)
    np.testing.assert_allclose(arm.jacobian(q), numeric, atol=1e-7)
    # Batched evaluation agrees with single evaluation.
    np.testing.assert_allclose(arm.jacobian(np.stack([q, q]))[1], arm.jacobian(q), atol=1e-14)


def test_planar_step_clips_actions():
    arm = PlanarArm(control_dt=0.1)
    q = np.zeros(4)
    np.testing.assert_allclose(arm.step(q, np.array([10.0, -10.0, 1.0, 0.0])), [0.1 * np.pi, -0.1 * np.pi, 0.1, 0.0])


# --- eq. 4.5 edge cases ----------------------------------------------------------------------


def test_nsr_standard_deviations_edge_cases():
    assert nsr_standard_deviations(4, 2, 1.3, 0.0) == pytest.approx((1.3, 1.3))  # σ_v = σ_old
    assert nsr_standard_deviations(4, 2, 1.3, 100.0) == pytest.approx((math.sqrt(2) * 1.3, 0.0))
    assert nsr_standard_deviations(7, 3, 1.0, 100.0) == pytest.approx((math.sqrt(7 / 3), 0.0))
    # 90 % NSR, σ_old = 1, n = 4, m = 2 (§4.6.2): σ₀ = 0.1, σ_v² = 2 − 0.01.
    assert nsr_standard_deviations(4, 2, 1.0, 90.0) == pytest.approx((math.sqrt(1.99), 0.1))
    assert nsr_standard_deviations(3, 3, 0.5, 70.0) == pytest.approx((0.5, 0.15))  # m = n: σ_v = σ_old


@pytest.mark.parametrize("args", [(4, 2, 1.0, -0.1), (4, 2, 1.0, 100.1), (4, 2, 1.0, float("nan")),
                                  (4, 2, 0.0, 50.0), (4, 2, -1.0, 50.0), (2, 4, 1.0, 50.0)])
def test_nsr_standard_deviations_rejects_invalid_input(args):
    with pytest.raises(TaskexpError):
        nsr_standard_deviations(*args)


# --- the thesis' ordering claims at default settings ------------------------------------------


@pytest.fixture(scope="module")
def planar():
    return load("planar4")


def _local(method, power=None, nsr=None, norm=0.5):
    return EntropySpec("planar-reach", method, power, nsr, "local", norm, 100, 100, 0)


def test_power_zero_beats_joint_space_by_log_two_on_the_planar_arm(planar):
    """§4.3: (m/2) log(n/m) = log 2 for n = 4, m = 2, at E‖u‖² = 0.5 with 100 × 100 samples."""
    joint, p0 = measure(_local("joint"), planar), measure(_local("jacobian", 0.0), planar)
    assert p0.analytic - joint.analytic == pytest.approx(math.log(2), abs=1e-9)
    assert abs((p0.entropy - joint.entropy) - math.log(2)) <= p0.ci95 + joint.ci95
    assert p0.entropy - joint.entropy > max(p0.ci95, joint.ci95)  # a clear gain


def test_local_entropy_peaks_at_power_zero_at_default_settings(planar):
    """Fig. 4.6: the empirical peak is at p = 0 (E‖u‖² = 0.5, 100 × 100 samples)."""
    rows = {p: measure(_local("jacobian", p), planar) for p in (-2.0, -1.0, 0.0, 1.0, 2.0)}
    for p in (-2.0, -1.0, 1.0, 2.0):
        assert rows[0.0].entropy > rows[p].entropy
    assert rows[-2.0].entropy < rows[2.0].entropy  # low powers hurt more than high ones (§4.6.1)


def test_null_space_reduction_increases_local_and_global_entropy(planar):
    """Fig. 4.8: 90 % NSR explores more than 0 % NSR, locally and globally
    (σ_old = 1 → E‖u‖² = 4; global: 3 trajectories × 100 starts × 300 steps, 400 bins)."""
    local = {nsr: measure(_local("taas", 0.0, nsr, norm=4.0), planar) for nsr in (0.0, 90.0)}
    assert local[90.0].entropy - local[0.0].entropy > local[90.0].ci95 + local[0.0].ci95
    spec = {nsr: EntropySpec("planar-reach", "taas", 0.0, nsr, "global", 4.0, 100, 3, 0, 300, 400)
            for nsr in (0.0, 90.0)}
    glob = {nsr: measure(s, planar) for nsr, s in spec.items()}
    assert glob[90.0].analytic is None
    assert 0 < glob[0.0].entropy < math.log(400)
    assert glob[90.0].entropy - glob[0.0].entropy > glob[90.0].ci95 + glob[0.0].ci95


def test_planar_joint_positions_end_at_the_forward_kinematics(rng):
    from taskexp.robots.planar import PlanarArm

    arm = PlanarArm(link_lengths=(1.0, 0.5, 2.0))
    q = rng.uniform(-np.pi, np.pi, size=(5, 3))
    points = arm.joint_positions(q)
    assert points.shape == (5, 4, 2)
    np.testing.assert_allclose(points[:, 0], 0.0)
    np.testing.assert_allclose(points[:, -1], arm.fk(q), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=1), axis=-1),
                               np.broadcast_to([1.0, 0.5, 2.0], (5, 3)))


# --- norm scaling of the Jacobian methods (thesis §4.6.1) ---------------------------------------


def test_task_std_for_norm_meets_the_norm_per_configuration_or_on_average():
    from taskexp.exploration.noise import task_std_for_norm

    jac = planar_jacobians(50, seed=4)
    for p in (-1.0, 1.0, 2.0):
        per_config = task_std_for_norm(jac, p, 0.5, "per-config")
        mean = task_std_for_norm(jac, p, 0.5, "mean")
        norms = TaskSpaceNoise(p, per_config).mean_squared_norm(jac)
        np.testing.assert_allclose(norms, 0.5, rtol=1e-10)  # exact at every configuration
        norms = TaskSpaceNoise(p, mean).mean_squared_norm(jac)
        assert isinstance(mean, float) and norms.mean() == pytest.approx(0.5, rel=1e-10)  # exact on average
        assert norms.std() > 0.01  # ... and not at every configuration
    # p = 0: Σ s_i^0 = m for every Jacobian, so both readings coincide (eq. 4.4).
    np.testing.assert_allclose(task_std_for_norm(jac, 0.0, 0.5, "per-config"), task_std_for_norm(jac, 0.0, 0.5, "mean"))
    with pytest.raises(TaskexpError):
        task_std_for_norm(jac, 1.0, 0.5, "median")


@pytest.fixture(scope="module")
def thesis_reading(planar):
    """Local rows at E‖u‖² = 0.5, 1, 2 with the default (mean) scaling; C = 2000 configurations × 100 samples,
    seed 0 (the margins below are checked at this seed; see docs/entropy.md for five seeds)."""
    return {norm: {name: measure(EntropySpec("planar-reach", method, power, None, "local", norm, 2000, 100, 0), planar)
                   for name, (method, power) in {"joint": ("joint", None), "p-1": ("jacobian", -1.0),
                                                 "p0": ("jacobian", 0.0), "p1": ("jacobian", 1.0)}.items()}
            for norm in (0.5, 1.0, 2.0)}


@pytest.mark.parametrize("norm", [0.5, 1.0, 2.0])
def test_mean_scaling_gives_the_thesis_orderings(thesis_reading, norm):
    """§4.6.1: p = −1 "performs slightly worse than joint exploration" and p = 0 "shows the highest local
    entropy for all reported action norms" (here: above p = 1). Margin: the two 95 % intervals do not
    overlap (difference > sum of half-widths, so each difference is significant at well below 5 %); at
    seed 0 the differences are 0.12–0.16 nats (joint − p(−1), half-widths 0.025) and 0.15–0.37 nats
    (p0 − p1, half-widths ≈ 0.075)."""
    rows = thesis_reading[norm]
    assert rows["joint"].entropy - rows["p-1"].entropy > rows["joint"].ci95 + rows["p-1"].ci95
    assert rows["p0"].entropy - rows["p1"].entropy > rows["p0"].ci95 + rows["p1"].ci95


def test_per_config_scaling_reverses_the_inverse_ordering(planar):
    """The other reading: with E‖u‖² exact at every configuration, p = −1 is above joint sampling
    (Fig. 4.5 would contradict the thesis' text); p = 0 is unchanged."""
    def at(method, power, scaling):
        return measure(EntropySpec("planar-reach", method, power, None, "local", 2.0, 400, 100, 0,
                                   norm_scaling=scaling), planar)

    joint, inverse = at("joint", None, None), at("jacobian", -1.0, "per-config")
    assert inverse.entropy - joint.entropy > 0
    assert at("jacobian", 0.0, "per-config").entropy == at("jacobian", 0.0, "mean").entropy


def test_global_mean_scaling_fixes_one_task_std(planar):
    from taskexp.exploration.measure import make_noise

    spec = EntropySpec("planar-reach", "jacobian", -1.0, None, "global", 0.5, 10, 2, 0, 5, 400)
    starts = planar.jacobian(planar.sample_configurations(np.random.default_rng(0), 10))
    later = planar.jacobian(planar.sample_configurations(np.random.default_rng(1), 10))
    assert make_noise(spec, planar, later, starts).task_std == make_noise(spec, planar, starts, starts).task_std
    per_config = EntropySpec("planar-reach", "jacobian", -1.0, None, "global", 0.5, 10, 2, 0, 5, 400,
                             norm_scaling="per-config")
    assert np.shape(make_noise(per_config, planar, later, starts).task_std) == (10,)
    assert 0 < measure(spec, planar).entropy <= math.log(400)


# --- EntropySpec validation -----------------------------------------------------------------------


GOOD = dict(env="planar-reach", method="jacobian", power=1.0, nsr=None, scope="local", norm=0.5, configs=10,
            samples=10, seed=0)


@pytest.mark.parametrize("changes,field", [
    ({"norm": float("nan")}, "norm"), ({"norm": float("inf")}, "norm"), ({"norm": 0.0}, "norm"),
    ({"norm": -1.0}, "norm"), ({"configs": 0}, "configs"), ({"configs": 2.5}, "configs"),
    ({"configs": True}, "configs"), ({"samples": 1}, "samples"), ({"seed": -1}, "seed"), ({"seed": 2**32}, "seed"),
    ({"seed": 99999999999999999999}, "seed"), ({"scope": "sideways"}, "scope"), ({"method": "random"}, "method"),
    ({"power": float("nan")}, "power"), ({"power": 1e308}, "power"), ({"power": None}, "power"),
    ({"nsr": 50.0}, "nsr"), ({"method": "joint"}, "power"), ({"method": "taas", "nsr": None}, "nsr"),
    ({"method": "taas", "nsr": 120.0}, "nsr"), ({"method": "taas", "nsr": float("nan")}, "nsr"),
    ({"horizon": 10}, "horizon"), ({"scope": "global"}, "horizon"), ({"scope": "global", "horizon": 10}, "bins"),
    ({"norm_scaling": "median"}, "norm_scaling"), ({"env": "moon"}, None),
])
def test_entropy_spec_rejects_bad_values_where_it_is_built(changes, field):
    from taskexp.errors import ConfigError

    with pytest.raises(TaskexpError) as caught:
        EntropySpec(**{**GOOD, **changes})
    assert "\n" not in str(caught.value)
    if field is not None:
        assert isinstance(caught.value, ConfigError) and caught.value.field == field


def test_entropy_spec_normalises_options_that_do_not_apply():
    assert EntropySpec(**GOOD).norm_scaling == "mean"  # the default of a Jacobian method
    joint = EntropySpec(**{**GOOD, "method": "joint", "power": None, "norm_scaling": "per-config"})
    assert joint.norm_scaling is None and "norm_scaling" not in joint.to_config()  # keys of older rows kept
    taas = EntropySpec(**{**GOOD, "method": "taas", "power": None, "nsr": 90.0})
    assert taas.power == 0.0 and taas.norm_scaling is None
    assert EntropySpec(**GOOD).to_config()["norm_scaling"] == "mean"


def test_stored_rows_without_the_option_are_per_config():
    from taskexp.exploration.measure import stored_norm_scaling

    assert stored_norm_scaling({"method": "jacobian", "power": 1.0}) == "per-config"
    assert stored_norm_scaling({"method": "jacobian", "norm_scaling": "mean"}) == "mean"
    assert stored_norm_scaling({"method": "joint"}) is None


def test_run_entropy_builds_each_robot_once(monkeypatch, tmp_db):
    import taskexp.jobs.entropy as jobs
    from taskexp.storage import Database

    built = []
    real = jobs.robot_for_env
    monkeypatch.setattr(jobs, "robot_for_env", lambda env: built.append(env) or real(env))
    specs = jobs.power_specs("planar-reach", [0.0, 1.0], [0.5, 1.0], "local", 5, 5, 0)
    results = jobs.run_entropy(Database(tmp_db), specs)
    assert len(results) == 6 and built == ["planar-reach"]
