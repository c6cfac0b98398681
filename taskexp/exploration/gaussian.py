"""Gaussian entropy in closed form and from samples (thesis eq. 3.2)."""

from __future__ import annotations

import numpy as np

LOG_2PI_E = np.log(2 * np.pi * np.e)


def gaussian_entropy_of_covariance(covariance: np.ndarray) -> np.ndarray:
    """Differential entropy ``½ log det(2πe Σ)`` of ``N(μ, Σ)`` (eq. 3.2), in nats.

    :param covariance: ``Σ`` of shape ``(..., d, d)``, symmetric positive definite.
    :return: entropies of shape ``(...)``; ``-inf`` for a singular ``Σ``.
    """
    dim = covariance.shape[-1]
    sign, logdet = np.linalg.slogdet(covariance)
    return np.where(sign > 0, 0.5 * (dim * LOG_2PI_E + logdet), -np.inf)


def fitted_gaussian_entropy(samples: np.ndarray) -> np.ndarray:
    """Entropy of the Gaussian fitted (maximum likelihood mean, unbiased covariance) to samples.

    :param samples: shape ``(..., S, d)``: S samples of a d-dimensional variable per batch entry.
    :return: shape ``(...)``.
    """
    centered = samples - samples.mean(axis=-2, keepdims=True)
    covariance = centered.swapaxes(-1, -2) @ centered / (samples.shape[-2] - 1)
    return gaussian_entropy_of_covariance(covariance)


def histogram_entropy(points: np.ndarray, low: np.ndarray, high: np.ndarray, bins: int) -> np.ndarray:
    """Shannon entropy (nats) of the occupancy of a regular grid of about ``bins`` cells.

    The box ``[low, high]`` is split into ``b = round(bins ** (1/d))`` cells per axis
    (400 bins → 20 × 20 in the plane, 7 × 7 × 7 = 343 in space); points outside are
    counted in the nearest border cell. The result lies in ``[0, log(b^d)]``.

    :param points: shape ``(..., N, d)``.
    :return: shape ``(...)``, one entropy per batch entry.
    """
    dim = points.shape[-1]
    per_axis = max(1, round(bins ** (1.0 / dim)))
    cell = np.floor((points - low) / (high - low) * per_axis).astype(np.int64).clip(0, per_axis - 1)
    flat = (cell * per_axis ** np.arange(dim)).sum(-1)  # (..., N)
    batch_shape, count = flat.shape[:-1], flat.shape[-1]
    groups = int(np.prod(batch_shape))
    offsets = np.arange(groups)[:, None] * per_axis**dim
    counts = np.bincount((flat.reshape(groups, count) + offsets).ravel(), minlength=groups * per_axis**dim)
    probabilities = counts.reshape(groups, -1) / count
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(probabilities > 0, probabilities * np.log(probabilities), 0.0)
    return -terms.sum(-1).reshape(batch_shape)

