"""Jacobian methods of power p (thesis Definition 1, eSVD of §3.5) checked against linear algebra.

The reference values never come from the eSVD code under test. For a full-row-rank
``J`` (``m <= n``) the eSVD ``J = U S Pᵀ Vᵀ`` gives the closed forms

* ``J_p† = V P S^p Uᵀ = Jᵀ (J Jᵀ)^{(p-1)/2}``,
* ``J_p  = U S^{-p} Pᵀ Vᵀ = (J Jᵀ)^{-(p+1)/2} J``,
* ``J J_p† = U S^{p+1} Uᵀ = (J Jᵀ)^{(p+1)/2}``,
* ``det J_p = √det(J_p J_pᵀ)``, ``Tr[J_p† J_p†ᵀ] = Tr[(J Jᵀ)^p]``,

and for full column rank (``m >= n``) ``J_p† = (Jᵀ J)^{(p-1)/2} Jᵀ``. Matrix powers of
symmetric positive definite matrices are taken by ``numpy.linalg.eigh``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from taskexp.kinematics import JacobianMethod, esvd
from taskexp.robots.planar import PlanarArm

SHAPES = [(2, 4), (3, 7), (1, 3), (3, 3), (2, 2), (5, 2), (6, 3)]  # m < n, m = n, m > n
WIDE_OR_SQUARE = [s for s in SHAPES if s[0] <= s[1]]
POWERS = [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.7, 2.0]
BACKENDS = ["numpy", "torch"]


# --- helpers ------------------------------------------------------------------------------


def random_jacobian(m: int, n: int, seed: int, low: float = 0.3, high: float = 3.0) -> np.ndarray:
    """A random m×n matrix with singular values spread over [low, high] (well conditioned)."""
    from scipy.stats import ortho_group

    rng = np.random.default_rng(seed)
    k = min(m, n)
    u = ortho_group.rvs(m, random_state=rng) if m > 1 else np.ones((1, 1))
    v = ortho_group.rvs(n, random_state=rng) if n > 1 else np.ones((1, 1))
    s = np.sort(rng.uniform(low, high, size=k))[::-1]
    return u[:, :k] @ np.diag(s) @ v[:, :k].T


def spd_power(matrix: np.ndarray, exponent: float) -> np.ndarray:
    """``matrix ** exponent`` for a symmetric positive definite matrix (eigendecomposition)."""
    w, q = np.linalg.eigh(matrix)
    return (q * w**exponent) @ q.T


def expected_method_matrix(jacobian: np.ndarray, p: float) -> np.ndarray:
    m, n = jacobian.shape
    if m <= n:
        return jacobian.T @ spd_power(jacobian @ jacobian.T, (p - 1) / 2)
    return spd_power(jacobian.T @ jacobian, (p - 1) / 2) @ jacobian.T


def expected_pseudo_jacobian(jacobian: np.ndarray, p: float) -> np.ndarray:
    m, n = jacobian.shape
    if m <= n:
        return spd_power(jacobian @ jacobian.T, -(p + 1) / 2) @ jacobian
    return jacobian @ spd_power(jacobian.T @ jacobian, -(p + 1) / 2)


def backend(array: np.ndarray, name: str):
    return torch.tensor(array, dtype=torch.float64) if name == "torch" else np.asarray(array)


def to_numpy(value) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def check_kind(value, name: str):
    """Torch in → torch out; NumPy in → NumPy out."""
    if name == "torch":
        assert isinstance(value, torch.Tensor), type(value)
    else:
        assert isinstance(value, (np.ndarray, np.floating, float)), type(value)
        assert not isinstance(value, torch.Tensor)


# --- the defining identities --------------------------------------------------------------


@pytest.mark.parametrize("shape", WIDE_OR_SQUARE)
@pytest.mark.parametrize("p", POWERS)
@pytest.mark.parametrize("name", BACKENDS)
def test_pseudo_jacobian_is_a_right_inverse_of_the_method(shape, p, name):
    """``J_p J_p† = U S^{-p} Pᵀ Vᵀ V P S^p Uᵀ = I_m`` for full-rank J with m <= n, any p."""
    jacobian = random_jacobian(*shape, seed=1)
    method = JacobianMethod(backend(jacobian, name), p)
    product = method.pseudo_jacobian @ method.method_matrix
    check_kind(product, name)
    np.testing.assert_allclose(to_numpy(product), np.eye(shape[0]), atol=1e-10)


@pytest.mark.parametrize("shape", [(5, 2), (6, 3), (3, 3)])
@pytest.mark.parametrize("p", POWERS)
def test_method_is_a_left_inverse_of_the_pseudo_jacobian_for_tall_matrices(shape, p):
    """For m >= n (J = U P S Vᵀ) the roles swap: ``J_p† J_p = V S^p Pᵀ Uᵀ U P S^{-p} Vᵀ = I_n``."""
    jacobian = random_jacobian(*shape, seed=2)
    method = JacobianMethod(jacobian, p)
    np.testing.assert_allclose(method.method_matrix @ method.pseudo_jacobian, np.eye(shape[1]), atol=1e-10)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", BACKENDS)
def test_power_minus_one_is_the_moore_penrose_pseudo_inverse(shape, name):
    jacobian = random_jacobian(*shape, seed=3)
    method = JacobianMethod(backend(jacobian, name), -1.0)
    check_kind(method.method_matrix, name)
    np.testing.assert_allclose(to_numpy(method.method_matrix), np.linalg.pinv(jacobian), atol=1e-10)
    # J_{-1} = U S Pᵀ Vᵀ is J itself.
    np.testing.assert_allclose(to_numpy(method.pseudo_jacobian), jacobian, atol=1e-10)
    if shape[0] <= shape[1]:
        np.testing.assert_allclose(jacobian @ to_numpy(method.method_matrix), np.eye(shape[0]), atol=1e-10)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("name", BACKENDS)
def test_power_one_is_the_jacobian_transpose(shape, name):
    jacobian = random_jacobian(*shape, seed=4)
    method = JacobianMethod(backend(jacobian, name), 1.0)
    np.testing.assert_allclose(to_numpy(method.method_matrix), jacobian.T, atol=1e-10)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("p", POWERS)
def test_method_and_pseudo_jacobian_match_matrix_power_closed_forms(shape, p):
    jacobian = random_jacobian(*shape, seed=5)
    method = JacobianMethod(jacobian, p)
    assert method.method_matrix.shape == (shape[1], shape[0])
    assert method.pseudo_jacobian.shape == shape
    np.testing.assert_allclose(method.method_matrix, expected_method_matrix(jacobian, p), atol=1e-9)
    np.testing.assert_allclose(method.pseudo_jacobian, expected_pseudo_jacobian(jacobian, p), atol=1e-9)


@pytest.mark.parametrize("shape", WIDE_OR_SQUARE)
@pytest.mark.parametrize("p", POWERS)
@pytest.mark.parametrize("name", BACKENDS)
def test_resulting_task_velocity_map(shape, p, name):
    """``v_r = J J_p† v_d = U S^{p+1} Uᵀ v_d`` (§4.2), i.e. ``(J Jᵀ)^{(p+1)/2}``."""
    jacobian = random_jacobian(*shape, seed=6)
    method = JacobianMethod(backend(jacobian, name), p)
    u, s, _ = np.linalg.svd(jacobian)
    expected = (u * s ** (p + 1)) @ u.T
    np.testing.assert_allclose(jacobian @ to_numpy(method.method_matrix), expected, atol=1e-9)
    np.testing.assert_allclose(expected, spd_power(jacobian @ jacobian.T, (p + 1) / 2), atol=1e-9)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("p", POWERS)
@pytest.mark.parametrize("name", BACKENDS)
def test_pseudo_determinant(shape, p, name):
    """``det J_p = √det(J_p J_pᵀ)`` (m <= n) or ``√det(J_pᵀ J_p)`` (m > n), computed from J_p directly."""
    jacobian = random_jacobian(*shape, seed=7)
    method = JacobianMethod(backend(jacobian, name), p)
    jp = expected_pseudo_jacobian(jacobian, p)
    gram = jp @ jp.T if shape[0] <= shape[1] else jp.T @ jp
    expected = np.sqrt(np.linalg.det(gram))
    check_kind(method.log_pseudo_determinant, name)
    np.testing.assert_allclose(float(to_numpy(method.pseudo_determinant)), expected, rtol=1e-9)
    np.testing.assert_allclose(float(to_numpy(method.log_pseudo_determinant)), np.log(expected), atol=1e-9)


@pytest.mark.parametrize("shape", SHAPES)
def test_pseudo_determinant_of_power_zero_is_one(shape):
    jacobian = random_jacobian(*shape, seed=8, low=0.01, high=50.0)
    method = JacobianMethod(jacobian, 0.0)
    assert method.pseudo_determinant == pytest.approx(1.0, abs=1e-12)
    assert method.log_pseudo_determinant == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("shape", WIDE_OR_SQUARE)
@pytest.mark.parametrize("p", POWERS)
def test_method_trace_is_the_mean_squared_norm_per_unit_task_variance(shape, p):
    """``Tr[J_p† J_p†ᵀ] = Tr[(J Jᵀ)^p] = Σ s_i^{2p}``; with p = 0 it is m."""
    jacobian = random_jacobian(*shape, seed=9)
    method = JacobianMethod(jacobian, p)
    expected = np.trace(spd_power(jacobian @ jacobian.T, p))
    assert method.method_trace == pytest.approx(expected, rel=1e-9)
    mm = expected_method_matrix(jacobian, p)
    assert method.method_trace == pytest.approx(np.trace(mm @ mm.T), rel=1e-9)
    if p == 0:
        assert method.method_trace == pytest.approx(shape[0])


# --- null space ---------------------------------------------------------------------------


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("p", [-1.0, 0.0, 2.0])
@pytest.mark.parametrize("name", BACKENDS)
def test_null_space_basis_and_projector(shape, p, name):
    m, n = shape
    jacobian = random_jacobian(m, n, seed=10)
    method = JacobianMethod(backend(jacobian, name), p)
    basis, projector = method.null_space_basis, method.null_space_projector
    check_kind(projector, name)
    basis, projector = to_numpy(basis), to_numpy(projector)
    null_dim = n - min(m, n)
    assert basis.shape == (n, null_dim)
    np.testing.assert_allclose(basis.T @ basis, np.eye(null_dim), atol=1e-10)  # orthonormal
    np.testing.assert_allclose(jacobian @ basis, np.zeros((m, null_dim)), atol=1e-10)  # J V R = 0
    np.testing.assert_allclose(to_numpy(method.pseudo_jacobian) @ basis, np.zeros((m, null_dim)), atol=1e-10)
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-10)  # idempotent
    np.testing.assert_allclose(projector, projector.T, atol=1e-12)  # symmetric
    np.testing.assert_allclose(projector, np.eye(n) - np.linalg.pinv(jacobian) @ jacobian, atol=1e-10)
    assert np.trace(projector) == pytest.approx(null_dim, abs=1e-10)  # rank n - k
    # I − J_p† J_p: the same projector for every power (§3.3.3).
    np.testing.assert_allclose(projector, np.eye(n) - to_numpy(method.method_matrix @ method.pseudo_jacobian),
                               atol=1e-9)


# --- batching ------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(2, 4), (3, 3), (5, 2)])
@pytest.mark.parametrize("name", BACKENDS)
def test_batched_results_equal_per_matrix_results(shape, name):
    p = 0.7
    stack = np.stack([random_jacobian(*shape, seed=100 + i) for i in range(6)]).reshape(2, 3, *shape)
    batched = JacobianMethod(backend(stack, name), p)
    assert tuple(batched.method_matrix.shape) == (2, 3, shape[1], shape[0])
    assert tuple(batched.log_pseudo_determinant.shape) == (2, 3)
    task = np.random.default_rng(0).standard_normal((2, 3, 5, shape[0]))  # 5 task vectors per matrix
    applied = to_numpy(batched.apply(backend(task, name)))
    single_vector = to_numpy(batched.apply(backend(task[:, :, 0], name)))
    for i in range(2):
        for j in range(3):
            single = JacobianMethod(stack[i, j], p)
            np.testing.assert_allclose(to_numpy(batched.method_matrix[i, j]), single.method_matrix, atol=1e-12)
            np.testing.assert_allclose(to_numpy(batched.pseudo_jacobian[i, j]), single.pseudo_jacobian, atol=1e-12)
            np.testing.assert_allclose(to_numpy(batched.null_space_projector[i, j]), single.null_space_projector,
                                       atol=1e-12)
            np.testing.assert_allclose(float(to_numpy(batched.log_pseudo_determinant[i, j])),
                                       single.log_pseudo_determinant, atol=1e-12)
            np.testing.assert_allclose(float(to_numpy(batched.method_trace[i, j])), single.method_trace, rtol=1e-12)
            # apply: u = J_p† v for every one of the task vectors.
            np.testing.assert_allclose(applied[i, j], task[i, j] @ expected_method_matrix(stack[i, j], p).T,
                                       atol=1e-9)
            np.testing.assert_allclose(single_vector[i, j], expected_method_matrix(stack[i, j], p) @ task[i, j, 0],
                                       atol=1e-9)


# --- singular configurations --------------------------------------------------------------


def _singular_jacobians():
    arm = PlanarArm()
    return {
        "planar-stretched": arm.jacobian(np.zeros(4)),  # rank 1: all links along x
        "planar-folded": arm.jacobian(np.array([0.3, np.pi, 0.0, np.pi])),  # rank 1 as well
        "zero-wide": np.zeros((2, 4)),
        "zero-tall": np.zeros((5, 3)),
        "rank-one-square": np.outer([1.0, 2.0, 3.0], [0.5, -1.0, 2.0]),
        "nearly-singular": np.array([[1.0, 0.0, 0.0], [0.0, 1e-9, 0.0]]),
    }


SINGULAR = _singular_jacobians()


def test_stretched_planar_arm_is_singular():
    """The fully stretched arm: ∂x/∂q = 0 and ∂y/∂q = (4, 3, 2, 1), so rank J = 1."""
    np.testing.assert_allclose(SINGULAR["planar-stretched"], [[0, 0, 0, 0], [4, 3, 2, 1]], atol=1e-12)
    assert np.linalg.matrix_rank(SINGULAR["planar-folded"]) == 1


@pytest.mark.parametrize("case", sorted(SINGULAR))
@pytest.mark.parametrize("p", [-2.0, -1.0, 0.0, 1.0, 2.0])
@pytest.mark.parametrize("name", BACKENDS)
def test_rank_deficient_jacobians_give_finite_values(case, p, name):
    jacobian = SINGULAR[case]
    m, n = jacobian.shape
    method = JacobianMethod(backend(jacobian, name), p)
    task = backend(np.random.default_rng(1).standard_normal((7, m)), name)
    for value in (method.method_matrix, method.pseudo_jacobian, method.log_pseudo_determinant,
                  method.pseudo_determinant, method.method_trace, method.null_space_projector,
                  method.apply(task)):
        check_kind(value, name)
        assert np.all(np.isfinite(to_numpy(value))), (case, p)
    projector = to_numpy(method.null_space_projector)
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-9)
    # The floor keeps the null-space dimension at n − min(m, n), whatever the rank.
    assert to_numpy(method.null_space_basis).shape == (n, n - min(m, n))
    # p = 0 is scale-free: S^0 = I even for floored singular values, so Tr = k exactly.
    if p == 0:
        assert float(to_numpy(method.method_trace)) == pytest.approx(min(m, n))


def test_singular_values_are_floored_but_otherwise_exact():
    s = np.array([3.0, 1e-12])
    jacobian = np.array([[s[0], 0.0, 0.0], [0.0, s[1], 0.0]])
    _, floored, _ = esvd(jacobian, singular_floor=1e-6)
    np.testing.assert_allclose(floored, [3.0, 1e-6])
    # The transpose method is J^T up to the floor's size.
    np.testing.assert_allclose(JacobianMethod(jacobian, 1.0).method_matrix, jacobian.T, atol=2e-6)


# --- torch agreement ----------------------------------------------------------------------


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("p", [-1.5, 0.0, 1.0])
def test_torch_matches_numpy(shape, p):
    stack = np.stack([random_jacobian(*shape, seed=200 + i) for i in range(4)])
    a, b = JacobianMethod(stack, p), JacobianMethod(torch.tensor(stack), p)
    for name in ("method_matrix", "pseudo_jacobian", "log_pseudo_determinant", "method_trace",
                 "null_space_projector"):
        value = getattr(b, name)
        assert isinstance(value, torch.Tensor), name
        np.testing.assert_allclose(value.numpy(), getattr(a, name), atol=1e-10, err_msg=name)


def test_torch_float32_and_gradients():
    """Torch keeps its dtype, and gradients flow through the method (used by policy code)."""
    jacobian = torch.tensor(random_jacobian(2, 4, seed=11), dtype=torch.float32, requires_grad=True)
    method = JacobianMethod(jacobian, 0.0)
    assert method.method_matrix.dtype == torch.float32
    (method.method_matrix.sum() + method.log_pseudo_determinant).backward()
    assert jacobian.grad is not None and torch.all(torch.isfinite(jacobian.grad))


# --- property tests ------------------------------------------------------------------------


@st.composite
def full_rank_wide_jacobians(draw):
    m = draw(st.integers(1, 3))
    n = draw(st.integers(m, 6))
    jacobian = draw(arrays(np.float64, (m, n), elements=st.floats(-3, 3, allow_nan=False, allow_subnormal=False)))
    s = np.linalg.svd(jacobian, compute_uv=False)
    assume(s.min() > 0.1 and s.max() / s.min() < 30)
    return jacobian


@settings(max_examples=60, deadline=None)
@given(jacobian=full_rank_wide_jacobians(), p=st.floats(-2, 2), use_torch=st.booleans())
def test_property_right_inverse_and_velocity_map(jacobian, p, use_torch):
    m, n = jacobian.shape
    method = JacobianMethod(backend(jacobian, "torch" if use_torch else "numpy"), p)
    jp_dagger, jp = to_numpy(method.method_matrix), to_numpy(method.pseudo_jacobian)
    scale = max(1.0, np.abs(jp_dagger).max() * np.abs(jp).max())
    np.testing.assert_allclose(jp @ jp_dagger, np.eye(m), atol=1e-9 * scale)
    np.testing.assert_allclose(jacobian @ jp_dagger, spd_power(jacobian @ jacobian.T, (p + 1) / 2),
                               atol=1e-8 * scale)
    np.testing.assert_allclose(float(to_numpy(method.method_trace)),
                               np.trace(spd_power(jacobian @ jacobian.T, p)), rtol=1e-8)
    np.testing.assert_allclose(float(to_numpy(method.log_pseudo_determinant)),
                               -p / 2 * np.linalg.slogdet(jacobian @ jacobian.T)[1], atol=1e-8)
    projector = to_numpy(method.null_space_projector)
    np.testing.assert_allclose(projector, np.eye(n) - np.linalg.pinv(jacobian) @ jacobian, atol=1e-8)
