"""Colored (power-law) Gaussian action noise: the ``colored`` baseline's noise source (docs/baselines.md).

A colored sequence ``ε_1 … ε_T`` has the power spectrum ``S(f) ∝ 1/f^β``: ``β = 0`` white (independent
steps), ``β = 1`` pink, ``β = 2`` red (Brownian-like). Every ``ε_t`` is marginally standard normal; only the
correlation between the steps of one sequence changes with β (Eberhard et al., "Pink noise is all you
need", ICLR 2023; Hollenstein et al., "Colored Noise in PPO", AAAI 2024).

The sequences come from :func:`colorednoise.powerlaw_psd_gaussian` (the Timmer–König algorithm: random
Fourier amplitudes shaped by ``f^(−β/2)``, low-frequency cut-off ``1/T``, normalised to unit variance), as
in both papers' code. One correction: colorednoise 2.2.0 draws a random DC (f = 0) component with the
amplitude of the lowest frequency but leaves it out of its unit-variance normalisation, so its output's
marginal variance is about ``1 + s₀²/(2 Σ_{f>0} s_f²)`` (1.003 white, 1.09 pink, 1.31 red at T = 300 steps, measured
and in closed form); :func:`colored_sequences` divides by the square root of that factor, so every ``ε_t``
has variance 1 (``tests/test_colored_noise.py``) and β = 0 is exactly PPO's per-step law.

:class:`ColoredNoise` keeps one sequence per action dimension and environment copy and hands out one step
of each per call; :meth:`ColoredNoise.reset` draws new sequences for the copies whose episode starts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from taskexp.errors import ConfigError

#: The exponents accepted: white (0) to red (2), the range both papers study.
BETA_RANGE = (0.0, 2.0)


def check_beta(value: Any) -> float:
    """``β`` as a float; a one-line :class:`ConfigError` unless it is a finite number in :data:`BETA_RANGE`."""
    low, high = BETA_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        raise ConfigError("beta", f"must be a number in [{low:g}, {high:g}] (0 white, 1 pink, 2 red), got {value!r}")
    return float(value)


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


def _variance_factor(beta: float, length: int) -> float:
    """The marginal variance of ``colorednoise.powerlaw_psd_gaussian(beta, (..., length))`` (module docstring).

    Its amplitudes (``fmin`` = 0, the default): ``s_f = f^(−β/2)`` for ``f = k/length > 0``, ``s_0 = s_{1/length}``.
    A term ``0 < f < ½`` adds ``4 s_f² / length²`` of variance, the real DC and (even lengths) Nyquist terms
    ``2 s² / length²`` each; the library divides by ``σ² = 4 (Σ_{0<f<½} s_f² + s_½²/4) / length²`` instead.
    """
    amplitudes = np.fft.rfftfreq(length)[1:] ** (-beta / 2)
    inner = amplitudes[:-1] if length % 2 == 0 else amplitudes
    nyquist = amplitudes[-1] ** 2 if length % 2 == 0 else 0.0
    produced = np.sum(inner**2) + nyquist / 2 + amplitudes[0] ** 2 / 2
    normalised = np.sum(inner**2) + nyquist / 4
    return float(produced / normalised)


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
