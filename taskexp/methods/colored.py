"""``colored``: PPO with temporally correlated ("colored") Gaussian action noise (docs/baselines.md).

The policy is PPO's diagonal Gaussian ``π(u|s) = N(μ_θ(s), diag σ²)`` (σ initialised to the run's Std);
only the sampling changes: the executed action is ``u_t = μ_θ(s_t) + σ ⊙ ε_t`` where ``ε_1 … ε_T`` is, per
environment copy and joint, one Gaussian sequence with power spectrum ``1/f^β`` over the episode, drawn
anew at every episode start (:mod:`taskexp.exploration.colored`). Each ``ε_t`` is marginally standard
normal, so every step is distributed as plain PPO's; ``β = 0`` *is* plain PPO's white noise.

Log-probability (Hollenstein et al., "Colored Noise in PPO", AAAI 2024): PPO's ratio uses the per-step
Gaussian density ``N(u_t; μ_θ(s_t), σ²)`` of the executed action, ignoring the correlation between steps,
as their implementation does (SB3's ``DiagGaussianDistribution.log_prob``).

Option ``beta`` (``--beta``): the exponent β in [0, 2]; default 1 (pink noise, the papers' recommendation).
Stable-Baselines3 trainer only. The SB3 pieces are in :mod:`taskexp.methods.colored_sb3`.
"""

from __future__ import annotations

from typing import Any, ClassVar

from taskexp.methods.base import Method

#: β of ``--method colored`` without ``--beta``: pink noise.
DEFAULT_BETA = 1.0


class ColoredNoiseMethod(Method):
    """PPO with colored action noise ``u_t = μ(s_t) + σ ε_t``, ``ε`` of power spectrum ``1/f^β`` per episode."""

    name = "colored"
    help = "PPO with colored Gaussian action noise, spectrum 1/f^β over each episode (--beta; 0 white, 1 pink, 2 red)"
    defaults: ClassVar[dict[str, Any]] = {"beta": DEFAULT_BETA}

    def check_options(self, options: dict[str, Any]) -> None:
        from taskexp.exploration.colored import check_beta

        options["beta"] = check_beta(options["beta"])

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.methods.colored_sb3 import ColoredNoisePolicy

        return ColoredNoisePolicy, dict(self.network(config), std=config.std)

    def algorithm(self) -> type:
        from taskexp.methods.colored_sb3 import ColoredPPO

        return ColoredPPO

    def wrap_env(self, vec_env, config):
        """The environment with its copies' noise (one sequence of the horizon's length per copy and episode)."""
        from taskexp.methods.colored_sb3 import ColoredNoiseVecEnv

        return ColoredNoiseVecEnv(vec_env, config.beta, config.horizon)

    def prepare_evaluation(self, vec_env, model, deterministic: bool) -> None:
        """The stochastic evaluation explores with the evaluation environment's colored noise."""
        model.policy.use_noise(None if deterministic else vec_env.colored_noise)

    def describe(self, options: dict[str, Any]) -> str:
        return f"colored noise, β = {options['beta']:g}"
