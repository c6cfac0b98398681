"""Colored (power-law) Gaussian action noise: the ``colored`` baseline's noise source (docs/baselines.md).

A colored sequence ``ε_1 … ε_T`` has the power spectrum ``S(f) ∝ 1/f^β``: ``β = 0`` white (independent
steps), ``β = 1`` pink, ``β = 2`` red (Brownian-like). Every ``ε_t`` is marginally standard normal; only the
correlation between the steps of one sequence changes with β (Eberhard et al., "Pink noise is all you
need", ICLR 2023; Hollenstein et al., "Colored Noise in PPO", AAAI 2024).

The sequences come from :func:`colorednoise.powerlaw_psd_gaussian` (the Timmer–König algorithm: random
Fourier amplitudes shaped by ``f^(−β/2)``, low-frequency cut-off ``1/T``, normalised to unit variance), as
in both papers' code. One correction: colorednoise 2.2.0 draws a random DC (f = 0) component with the
amplitude of the lowest frequency but leaves it out of its unit-variance normalisation, so its output's
marginal variance is about ``1 + s₀²/(2 Σ_{f>0} s_f²)`` (1.005 white, 1.09 pink, 1.31 red at T = 300 steps, measured
and in closed form); :func:`colored_sequences` divides by the square root of that factor, so every ``ε_t``
has variance 1 (``tests/test_colored_noise.py``) and β = 0 is exactly PPO's per-step law.

The sequences are a stationary Gaussian process with a circulant correlation in closed form
(:func:`sequence_correlation`); the variance of a sequence's sum over an episode is
:func:`summed_variance` (``T`` for white noise, growing with β).

:class:`ColoredActionNoise` is the colored noise model of the registry (:mod:`taskexp.exploration.models`):
per-step actions ``σ ε_t`` and whole episodes of them for the entropy measurement, and the per-step torch
distribution learning scores actions with. :class:`ColoredNoise` (the learning side's sampler) keeps one
sequence per action dimension and environment copy and hands out one step of each per call;
:meth:`ColoredNoise.reset` draws new sequences for the copies whose episode starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from taskexp.exploration.limits import BETA, Limit
from taskexp.exploration.noise import ActionNoise, diagonal_gaussian

#: Most sequence entries :meth:`ColoredActionNoise.sample` generates at once (32 MB of float64).
_CHUNK = 2**22


def check_beta(value: Any) -> float:
    """``β`` as a float; a one-line :class:`~taskexp.errors.ConfigError` unless it lies in
    :data:`~taskexp.exploration.limits.BETA`."""
    return BETA.check(value)


def colored_sequences(beta: float, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Independent Gaussian sequences with power spectrum ``1/f^β`` along the last axis, unit marginal variance.

    :param shape: ``(..., T)``: every entry of the leading axes is one independent sequence of length ``T``.
    """
    import colorednoise

    if shape[-1] < 2:  # (a single step has no spectrum: it is a standard normal draw)
        return rng.standard_normal(shape)
    beta = check_beta(beta)
    sequences = np.asarray(colorednoise.powerlaw_psd_gaussian(beta, shape, random_state=rng), dtype=float)
    return sequences / math.sqrt(_variance_factor(beta, shape[-1]))


def torch_seeded_generator(stream: Any = None) -> np.random.Generator:
    """A NumPy generator seeded by one draw ``torch.randint(0, 2**62)`` of the torch random stream ``stream``.

    ``None``: torch's global stream, exactly what :class:`ColoredNoise` draws a generator with when it has no
    ``rng`` (SB3 runs); the batched trainer passes each agent's own ``torch.Generator``
    (:class:`~taskexp.trainers.batched.heads.ColoredGaussianHead`), so the same stream state gives both the
    same sequences.

    :param stream: a ``torch.Generator``, or ``None``.
    """
    import torch

    return np.random.default_rng(int(torch.randint(0, 2**62, (1,), generator=stream).item()))


def _squared_amplitudes(beta: float, length: int) -> tuple[float, np.ndarray, float]:
    """``(s_0², s_f² for 0 < f < ½, s_½²)`` of ``colorednoise.powerlaw_psd_gaussian(beta, (..., length))``.

    Its amplitudes (``fmin`` = 0, the default): ``s_f = f^(−β/2)`` for ``f = k/length > 0`` and
    ``s_0 = s_{1/length}``; the Nyquist term ``f = ½`` exists for even lengths only (else ``s_½² = 0``).
    """
    squared = np.fft.rfftfreq(length)[1:] ** (-beta)
    if length % 2 == 0:
        return float(squared[0]), squared[:-1], float(squared[-1])
    return float(squared[0]), squared, 0.0


def _produced_power(beta: float, length: int) -> float:
    """``P = Σ_{0<f<½} s_f² + s_½²/2 + s_0²/2``: the generator's marginal variance is ``4P/length²``.

    A term ``0 < f < ½`` of the inverse real FFT adds ``4 s_f²/length²`` of variance, the real DC and (even
    lengths) Nyquist terms, drawn with magnitude ``√2 s``, ``2 s²/length²`` each.
    """
    dc, inner, nyquist = _squared_amplitudes(beta, length)
    return float(np.sum(inner) + nyquist / 2 + dc / 2)


def _variance_factor(beta: float, length: int) -> float:
    """The marginal variance of ``colorednoise.powerlaw_psd_gaussian(beta, (..., length))`` (module docstring).

    It produces ``4P/length²`` (:func:`_produced_power`) but divides by
    ``σ² = 4 (Σ_{0<f<½} s_f² + s_½²/4) / length²``, leaving out the DC term and half the Nyquist term.
    """
    _, inner, nyquist = _squared_amplitudes(beta, length)
    return _produced_power(beta, length) / float(np.sum(inner) + nyquist / 4)


def sequence_correlation(beta: float, length: int) -> np.ndarray:
    """``R(τ) = Corr(ε_t, ε_{t+τ})`` of :func:`colored_sequences`, ``τ = 0 … length − 1`` (closed form).

    The sequence is the inverse real FFT of independent Gaussian coefficients, so it is stationary and
    circulant: ``R(τ) = (s_0²/2 + Σ_{0<f<½} s_f² cos(2π f τ) + (s_½²/2)(−1)^τ) / P`` (:func:`_produced_power`),
    ``Cov(ε_t, ε_s) = R((s − t) mod length)``. ``R(0) = 1``; for β = 0, ``R(τ) = 0`` at every ``τ > 0``.
    """
    if length < 2:
        return np.ones(1)
    dc, inner, nyquist = _squared_amplitudes(beta, length)
    lags = np.arange(length)
    frequencies = np.arange(1, inner.size + 1) / length
    cosines = np.cos(2 * np.pi * np.outer(lags, frequencies))
    return (dc / 2 + cosines @ inner + nyquist / 2 * (-1.0) ** lags) / _produced_power(beta, length)


def summed_variance(beta: float, length: int) -> float:
    """``Var(Σ_t ε_t)`` of one sequence of :func:`colored_sequences` (closed form).

    ``Σ_{t,s} R(s − t) = length · Σ_τ R(τ) = length² s_0² / (2P)``: every frequency but DC sums to zero over
    a period. White noise (β = 0): ``length``. With ``s_0 = s_{1/length}``, ``length² s_0²/(2P) =
    length² / (1 + 2 Σ_{k} (k)^{−β} + (length/2)^{−β})`` (k = 1 … ⌈length/2⌉ − 1, the last term for even lengths
    only), which increases with β: a redder sequence drifts further over an episode.
    """
    if length < 2:
        return 1.0
    dc, _, _ = _squared_amplitudes(beta, length)
    return length**2 * dc / (2 * _produced_power(beta, length))


@dataclass
class ColoredActionNoise(ActionNoise):
    """Colored Gaussian action noise ``u_t = σ ε_t`` (the ``colored`` learning method's noise, per joint).

    Per step, ``u_t ~ N(0, σ² I_n)``: the law of :class:`~taskexp.exploration.noise.JointSpaceNoise` with the
    same σ; over an episode of ``length`` steps each joint's ``ε_1 … ε_T`` is one sequence of
    :func:`colored_sequences`. It does not depend on the Jacobian.

    :param std: σ, the per-step standard deviation of every joint.
    :param beta: the spectral exponent β (:data:`~taskexp.exploration.limits.BETA`).
    :param length: ``T``, the steps of an episode (one sequence per joint and episode).
    """

    limits: ClassVar[dict[str, Limit]] = {"beta": BETA}

    std: float
    beta: float
    length: int

    def __post_init__(self) -> None:
        self.beta = check_beta(self.beta)
        if isinstance(self.length, bool) or int(self.length) != self.length or self.length < 1:
            raise ValueError(f"ColoredActionNoise needs a positive whole length, got {self.length!r}")
        self.length = int(self.length)

    def episodes(self, batch_shape: tuple[int, ...], n: int, rng: np.random.Generator) -> np.ndarray:
        """Whole episodes ``u_1 … u_T``: shape ``(*batch_shape, length, n)``, independent across the batch."""
        sequences = colored_sequences(self.beta, (*batch_shape, n, self.length), rng)
        return self.std * np.moveaxis(sequences, -1, -2)

    def sample(self, jacobian, rng, num_samples):
        """``num_samples`` actions per Jacobian, each the first step of its own episode: ``(..., S, n)``.

        Every step of a sequence has the same law (:func:`sequence_correlation`), so the first is one step
        of the process; the episodes are drawn whole (in chunks), so the step is the generator's own output.
        """
        *batch, _, n = jacobian.shape
        count = int(np.prod(batch, dtype=np.int64)) * num_samples * n
        per_chunk = max(1, _CHUNK // self.length)
        first = np.concatenate([colored_sequences(self.beta, (min(per_chunk, count - start), self.length), rng)[:, 0]
                                for start in range(0, count, per_chunk)]) if count else np.zeros(0)
        return self.std * first.reshape(*batch, num_samples, n)

    def covariance(self, jacobian):
        *batch, _, n = jacobian.shape
        return np.broadcast_to(self.std**2 * np.eye(n), (*batch, n, n))

    def summed_covariance(self, n: int) -> np.ndarray:
        """``Cov(Σ_t u_t) = σ² Var(Σ_t ε_t) I_n`` over an episode (:func:`summed_variance`)."""
        return self.std**2 * summed_variance(self.beta, self.length) * np.eye(n)

    def distribution(self, mean, jacobian=None):
        """The per-step ``N(μ, σ² I)`` (SB3's ``DiagGaussianDistribution``): learning scores each executed
        action with the marginal density of its step (docs/baselines.md, "Log-probability")."""
        return diagonal_gaussian(mean, self.std)


class ColoredNoise:
    """Per-copy colored noise for ``copies`` environment copies with ``dim`` action dimensions.

    Each copy has ``dim`` independent sequences of ``length`` steps (the episode horizon). :meth:`step` returns
    the current step of every copy, shape ``(copies, dim)``, and advances; a copy that runs past ``length``
    steps continues with a new sequence. :meth:`reset` draws new sequences (episode starts).

    :param rng: the random stream; ``None``: every draw seeds a generator from torch's global stream, so the
        noise follows the same seeding as SB3's own sampling (``set_random_seed``, and the evaluation's
        ``torch.random.fork_rng``).
    """

    def __init__(self, beta: float, copies: int, dim: int, length: int, rng: np.random.Generator | None = None):
        self.beta = check_beta(beta)
        self.copies, self.dim, self.length = int(copies), int(dim), int(length)
        if self.copies < 1 or self.dim < 1 or self.length < 1:
            raise ValueError(f"ColoredNoise needs positive copies, dim and length, got {copies}, {dim}, {length}")
        self.rng = rng
        self.sequences = np.zeros((self.copies, self.dim, self.length))
        self.t = np.zeros(self.copies, dtype=int)
        self.reset()

    def _generator(self) -> np.random.Generator:
        if self.rng is not None:
            return self.rng
        import torch

        return np.random.default_rng(int(torch.randint(0, 2**62, (1,)).item()))

    def reset(self, copies: np.ndarray | None = None) -> None:
        """New sequences for the copies selected by the boolean mask ``copies`` (``None``: all), from step 0."""
        mask = np.ones(self.copies, dtype=bool) if copies is None else np.asarray(copies, dtype=bool)
        count = int(mask.sum())
        if count:
            self.sequences[mask] = colored_sequences(self.beta, (count, self.dim, self.length), self._generator())
            self.t[mask] = 0

    def step(self) -> np.ndarray:
        """``ε_t`` of every copy, shape ``(copies, dim)``; advances every copy by one step."""
        self.reset(self.t >= self.length)
        eps = self.sequences[np.arange(self.copies), :, self.t]
        self.t += 1
        return eps
