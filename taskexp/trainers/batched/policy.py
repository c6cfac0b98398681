"""The agents: S actor-critics (thesis Table A.8) in stacked networks with a leading agent axis."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import torch
from torch.nn.functional import pad

from taskexp.agents.config import RunConfig
from taskexp.trainers.batched.heads import GaussianHead, TaskSpaceHead, make_head

#: Independent random streams of an agent, derived from its seed with ``numpy.random.SeedSequence``.
STREAMS = {"init": 0, "noise": 1, "minibatch": 2}


def agent_generator(seed: int, stream: str) -> torch.Generator:
    """Agent ``seed``'s random stream ``stream`` (:data:`STREAMS`), independent of every other agent's."""
    state = np.random.SeedSequence([seed, STREAMS[stream]]).generate_state(2, np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


#: :class:`StackedMLP` pads a layer's output width (other than 1) to a multiple of this (batch invariance).
OUTPUT_ALIGNMENT = 4


def stacked_linear(bias: torch.Tensor, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``x @ weight + bias`` per agent (``x (S, B, in)``, ``weight (S, in, out)``, ``bias (S, 1, out)``),
    with the same bits for an agent alone and at any place of any group, its gradients included.

    ``torch.baddbmm`` alone is not (measured, torch 2.13 / MKL 2024.2, docs/batched.md § Batch invariance):
    a width that is not a multiple of :data:`OUTPUT_ALIGNMENT` (TIAGo's 7 joints) rounds by the agent's
    place in the batch, so zero columns are appended and cut off again; width 1 (the value net) rounds
    differently for one agent than for several (a matrix-vector product), so a lone agent is computed
    as a batch of two copies of itself.

    :param bias: ``(S, 1, out)``.
    :param x: the inputs ``(S, B, in)``.
    :param weight: ``(S, in, out)``.
    :return: ``(S, B, out)``.
    """
    agents, width = x.shape[0], weight.shape[-1]
    if width == 1:
        if agents > 1:
            return torch.baddbmm(bias, x, weight)

        def pair(t: torch.Tensor) -> torch.Tensor:
            return t.expand(2, *t.shape[1:])

        return torch.baddbmm(pair(bias), pair(x), pair(weight))[:1]
    padding = -width % OUTPUT_ALIGNMENT
    if padding:
        return torch.baddbmm(pad(bias, (0, padding)), x, pad(weight, (0, padding)))[..., :width]
    return torch.baddbmm(bias, x, weight)


class StackedMLP:
    """S multilayer perceptrons with a leading agent axis: ReLU hidden layers, linear output.

    Layer ``i`` maps ``x (S, B, in)`` to ``x @ W_i + b_i`` with ``W_i (S, in, out)``, ``b_i (S, 1, out)``
    (:func:`stacked_linear`: an agent's bits do not depend on its group).
    """

    def __init__(self, sizes: Sequence[int], agents: int):
        self.layers = [(torch.zeros(agents, fan_in, fan_out, requires_grad=True),
                        torch.zeros(agents, 1, fan_out, requires_grad=True))
                       for fan_in, fan_out in pairwise(sizes)]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        for index, (weight, bias) in enumerate(self.layers):
            x = stacked_linear(bias, x, weight)
            if index < len(self.layers) - 1:
                x = torch.relu(x)
        return x

    def parameters(self) -> list[torch.Tensor]:
        return [tensor for layer in self.layers for tensor in layer]


class BatchedPolicy:
    """S actor-critics (thesis Table A.8): policy network → mean action μ, value network → V,
    the method's action distribution around μ; all parameters with a leading agent axis.

    Initialisation (Table A.8, :class:`~taskexp.taas.policy.UniformInitPolicy`): every weight and
    bias uniform in ``[−init_uniform, init_uniform]``, drawn from the agent's own ``init`` stream
    in SB3's module order (policy hidden layers, value hidden layers, action net, value net;
    weight ``(out, in)`` then bias), then the action-net bias set to 0.

    :param critic_inputs: the value network reads only the first ``critic_inputs`` observation entries (the
        residual methods: the environment's observation, not the base action the actor also sees;
        :class:`~taskexp.methods.residual.EnvObservationCritic`); ``None``: all of them.
    """

    def __init__(self, configs: Sequence[RunConfig], robot, observation: str, obs_dim: int,
                 critic_inputs: int | None = None):
        hp = configs[0].hyperparameters
        agents = len(configs)
        self.critic_inputs = None if critic_inputs == obs_dim else critic_inputs
        self.policy_net = StackedMLP([obs_dim] + [hp.policy_hidden] * hp.hidden_layers + [robot.n], agents)
        self.value_net = StackedMLP([critic_inputs or obs_dim] + [hp.value_hidden] * hp.hidden_layers + [1], agents)
        self.head: GaussianHead | TaskSpaceHead = make_head(configs, robot, observation)
        self._initialise([config.seed for config in configs], hp.init_uniform)

    @torch.no_grad()
    def _initialise(self, seeds: Sequence[int], bound: float) -> None:
        policy, value = self.policy_net.layers, self.value_net.layers
        linears = policy[:-1] + value[:-1] + [policy[-1], value[-1]]  # SB3's module order
        for agent, seed in enumerate(seeds):
            generator = agent_generator(seed, "init")
            for weight, bias in linears:
                fan_in, fan_out = weight.shape[1:]
                weight[agent] = torch.empty(fan_out, fan_in).uniform_(-bound, bound, generator=generator).T
                bias[agent, 0] = torch.empty(fan_out).uniform_(-bound, bound, generator=generator)
        policy[-1][1].zero_()

    def parameters(self) -> list[torch.Tensor]:
        return self.policy_net.parameters() + self.value_net.parameters() + self.head.parameters()

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean actions ``(S, B, n)`` and values ``(S, B)`` of observations ``(S, B, obs_dim)``."""
        return self.policy_net(obs), self.values(obs)

    def values(self, obs: torch.Tensor) -> torch.Tensor:
        """Values ``(S, B)`` of observations ``(S, B, obs_dim)`` (the critic's entries, :attr:`critic_inputs`)."""
        return self.value_net(obs if self.critic_inputs is None else obs[..., :self.critic_inputs]).squeeze(-1)

    def sample(self, obs: torch.Tensor, mean: torch.Tensor, noise: torch.Tensor):
        """Actions of the distribution around ``mean`` for standard-normal ``noise`` (each agent's own
        draws), and the distribution."""
        distribution = self.head.distribution(self.head.features(obs), mean)
        return self.head.sample(distribution, noise), distribution

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor, features, entropy: bool):
        """Values, log-probabilities and (if asked) entropies, each ``(S, B)`` (SB3's ``evaluate_actions``).

        :param features: ``head.features(obs)``.
        """
        mean, values = self.forward(obs)
        distribution = self.head.distribution(features, mean, update=True)
        return (values, self.head.log_prob(distribution, actions),
                self.head.entropy(distribution) if entropy else None)

    # SB3 interchange: agent ``index`` as an SB3 policy state dict (UniformInitPolicy / TAASPolicy names).
    def _sb3_names(self) -> dict[str, torch.Tensor]:
        names: dict[str, torch.Tensor] = {}
        for prefix, layers, output in (("policy_net", self.policy_net.layers, "action_net"),
                                       ("value_net", self.value_net.layers, "value_net")):
            for i, (weight, bias) in enumerate(layers):
                name = f"mlp_extractor.{prefix}.{2 * i}" if i < len(layers) - 1 else output
                names[f"{name}.weight"], names[f"{name}.bias"] = weight.transpose(1, 2), bias[:, 0]
        return {**names, **self.head.sb3_parameters()}

    def sb3_state_dict(self, index: int) -> dict[str, torch.Tensor]:
        """Agent ``index``'s parameters under the names of its SB3 policy's ``state_dict()``."""
        return {name: tensor[index].detach().clone() for name, tensor in self._sb3_names().items()}

    @torch.no_grad()
    def load_sb3_state_dict(self, index: int, state: dict[str, torch.Tensor]) -> None:
        """Set agent ``index``'s parameters from an SB3 policy's ``state_dict()`` (same names)."""
        for name, tensor in self._sb3_names().items():
            tensor[index] = state[name]
