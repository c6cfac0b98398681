"""The agents: S actor-critics (thesis Table A.8) in stacked networks with a leading agent axis."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np
import torch

from taskexp.agents.config import RunConfig
from taskexp.trainers.batched.heads import Head, make_head
from taskexp.trainers.batched.layers import stacked_linear

#: Independent random streams of an agent, derived from its seed with ``numpy.random.SeedSequence``.
STREAMS = {"init": 0, "noise": 1, "minibatch": 2}


def agent_generator(seed: int, stream: str) -> torch.Generator:
    """Agent ``seed``'s random stream ``stream`` (:data:`STREAMS`), independent of every other agent's."""
    state = np.random.SeedSequence([seed, STREAMS[stream]]).generate_state(2, np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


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
        return self.output(self.hidden(x))

    def hidden(self, x: torch.Tensor) -> torch.Tensor:
        """The last hidden layer's activations ``(S, B, width)`` (SB3's ``latent_pi`` of the policy network)."""
        for weight, bias in self.layers[:-1]:
            x = torch.relu(stacked_linear(bias, x, weight))
        return x

    def output(self, hidden: torch.Tensor) -> torch.Tensor:
        """The linear output layer on :meth:`hidden`'s activations."""
        weight, bias = self.layers[-1]
        return stacked_linear(bias, hidden, weight)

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
        self.head: Head = make_head(configs, robot, observation, hp.policy_hidden)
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

    def act(self, obs: torch.Tensor, noise: torch.Tensor):
        """Mean actions ``(S, B, n)``, the actions of the distribution around them for standard-normal ``noise``
        (each agent's own draws), and the distribution. The policy network's hidden layer is computed once: it
        gives the mean and, for gSDE, the latent features."""
        latent = self.policy_net.hidden(obs)
        mean = self.policy_net.output(latent)
        features = latent.detach() if self.head.latent_features else self.head.features(obs)
        distribution = self.head.distribution(features, mean)
        return mean, self.head.sample(distribution, noise), distribution

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor, features, entropy: bool):
        """Values, log-probabilities and (if asked) entropies, each ``(S, B)`` (SB3's ``evaluate_actions``).

        :param features: ``head.features(obs)`` (a head with ``latent_features``: ignored, the policy network's
            last hidden features of ``obs`` are taken, detached, as SB3's gSDE takes them).
        """
        if self.head.latent_features:
            latent = self.policy_net.hidden(obs)
            mean, values, features = self.policy_net.output(latent), self.values(obs), latent.detach()
        else:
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
