"""``gsde``: PPO with generalized State-Dependent Exploration (Raffin et al., CoRL 2021), SB3's ``use_sde=True``.

The action noise is a linear function of the policy's last hidden features ``z(s)``:
``u = μ_θ(s) + ε(s)``, ``ε(s) = z(s)ᵀ E`` with an exploration matrix ``E ~ N(0, σ²)`` (entrywise, one learnable
``log σ`` per feature and joint, SB3's ``full_std=True``), held fixed between resamplings, so the noise is
smooth along a trajectory and a deterministic function of the state in between. Log-probabilities are SB3's:
per step, the Gaussian ``N(u; μ_θ(s), diag v(s))`` with ``v_j(s) = Σ_i z_i(s)² σ_ij²``.

Option ``sde_sample_freq`` (``--sde-sample-freq N``), SB3's own (``OnPolicyAlgorithm``: "Sample a new noise
matrix every n steps when using gSDE. Default: -1 (only sample at the beginning of the rollout)"). Our
rollouts are one episode per copy (``n_steps`` = the horizon), so ``-1`` draws one matrix per copy and
episode, ``N`` a new one every N steps of the episode. Evaluations do the same: the evaluation environment
(:class:`~taskexp.methods.gsde_sb3.SDEResamplingVecEnv`) draws a matrix per copy at every reset and, with
``N > 0``, every N steps.

Network: the thesis' (Table A.8, :class:`~taskexp.taas.policy.UniformInitPolicy`, as ``ppo``); ``log σ``
initialised from ``--std`` as SB3 does (``log_std_init = log Std``). σ is the std of the exploration
matrix's entries, so the per-step action std (``‖z(s)‖ σ`` per joint while all σ_ij are equal) is *not*
the Std: it scales with the size of the hidden features. Trainers: Stable-Baselines3 (the default) and, with
``--trainer batched``, :class:`~taskexp.trainers.batched.heads.StateDependentHead` (the same distribution and
draws, tested against SB3 in tests/test_batched_gsde.py).
"""

from __future__ import annotations

from typing import Any

from taskexp.errors import ConfigError
from taskexp.methods.base import Method, Option

#: SB3's default: one exploration matrix per rollout (here: per episode).
DEFAULT_SDE_SAMPLE_FREQ = -1

#: Largest ``sde_sample_freq`` accepted (longer than every horizon: the same as -1).
MAX_SDE_SAMPLE_FREQ = 10**6


def check_sde_sample_freq(value: Any) -> int:
    """The canonical ``sde_sample_freq``: -1 (SB3's "once per rollout"; 0 means the same in SB3) or N ≥ 1."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) \
            or not -1 <= value <= MAX_SDE_SAMPLE_FREQ:
        raise ConfigError("sde_sample_freq", f"must be -1 (once per episode) or a whole number of steps in "
                                             f"[1, {MAX_SDE_SAMPLE_FREQ:,}], got {value!r}")
    return -1 if int(value) <= 0 else int(value)


SDE_SAMPLE_FREQ = Option(
    "sde_sample_freq", int, DEFAULT_SDE_SAMPLE_FREQ, check_sde_sample_freq,
    "steps between resamplings of the exploration matrix (SB3's sde_sample_freq)",
    lambda freq: "" if freq == DEFAULT_SDE_SAMPLE_FREQ else f"resampled every {freq} steps",
    shown_default=f"{DEFAULT_SDE_SAMPLE_FREQ}: once per episode")


class GSDEMethod(Method):
    """PPO with SB3's gSDE: ``u = μ(s) + z(s)ᵀ E``, ``E ~ N(0, σ²)`` resampled every ``sde_sample_freq`` steps."""

    name = "gsde"
    label = "gSDE"
    help = "PPO with generalized State-Dependent Exploration (SB3's use_sde; --sde-sample-freq, -1: once per episode)"
    declared_options = (SDE_SAMPLE_FREQ,)
    batched_head = "gaussian-sde"
    batched_default = False  # the stored planar gSDE runs are SB3's; --trainer batched runs the batched head

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        return self.gaussian_policy(config)  # std → log_std_init = log Std

    def algorithm_kwargs(self, config) -> dict[str, Any]:
        return {"use_sde": True, "sde_sample_freq": config.sde_sample_freq}

    def wrap_env(self, vec_env, config):
        from taskexp.methods.gsde_sb3 import SDEResamplingVecEnv

        return SDEResamplingVecEnv(vec_env, config.sde_sample_freq)

    def prepare_evaluation(self, vec_env, model, deterministic: bool) -> None:
        """The stochastic evaluation resamples the exploration matrices as training does (module docstring)."""
        vec_env.policy = None if deterministic else model.policy
