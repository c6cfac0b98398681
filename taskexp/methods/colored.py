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
The SB3 pieces are in :mod:`taskexp.methods.colored_sb3`. The batched trainer runs it when asked
(``--trainer batched``; :class:`~taskexp.trainers.batched.heads.ColoredGaussianHead`: the same distribution and
log-probability, each agent's sequences drawn at every episode start from its own stream, β per agent).
"""

from __future__ import annotations

from typing import Any

from taskexp.exploration.colored import check_beta
from taskexp.methods.base import Method, Option

#: β of ``--method colored`` without ``--beta``: pink noise.
DEFAULT_BETA = 1.0

BETA = Option("beta", float, DEFAULT_BETA, check_beta,
              "exponent β of the action noise's power spectrum 1/f^β over each episode, in [0, 2] "
              "(0 white, 1 pink, 2 red)", lambda beta: f"β = {beta:g}", shown_default=f"{DEFAULT_BETA:g}",
              variant=True)  # runs of different β are reported apart: "colored noise (β = 2)"


class ColoredNoiseMethod(Method):
    """PPO with colored action noise ``u_t = μ(s_t) + σ ε_t``, ``ε`` of power spectrum ``1/f^β`` per episode."""

    name = "colored"
    label = "colored noise"
    help = "PPO with colored Gaussian action noise, spectrum 1/f^β over each episode (--beta; 0 white, 1 pink, 2 red)"
    declared_options = (BETA,)
    #: The batched trainer's head: PPO's Gaussian sampled with per-agent colored noise
    #: (:class:`~taskexp.trainers.batched.heads.ColoredGaussianHead`). SB3 stays the default trainer: no
    #: statistical comparison of the two trainers' colored runs (as issue 11's for ppo and taas) exists yet.
    batched_head = "gaussian-colored"
    batched_default = False

    def policy(self, config, robot) -> tuple[type, dict[str, Any]]:
        from taskexp.methods.colored_sb3 import ColoredNoisePolicy

        return ColoredNoisePolicy, dict(self.network(config), std=config.std)

    def algorithm(self) -> type:
        from taskexp.methods.colored_sb3 import ColoredPPO

        return ColoredPPO

    def wrap_env(self, vec_env, config):
        """The environment with its copies' noise (one sequence of the horizon's length per copy and episode).

        SB3 trainer only: the batched trainer draws each agent's sequences in its head from the agent's own
        stream (:meth:`~taskexp.trainers.batched.heads.ColoredGaussianHead.episode_noise`), so its environment
        stays as it is.
        """
        from taskexp.methods.colored_sb3 import ColoredNoiseVecEnv

        if config.trainer == "batched":
            return vec_env

        return ColoredNoiseVecEnv(vec_env, config.beta, config.horizon)

    def prepare_evaluation(self, vec_env, model, deterministic: bool) -> None:
        """The stochastic evaluation explores with the evaluation environment's colored noise."""
        model.policy.use_noise(None if deterministic else vec_env.colored_noise)
