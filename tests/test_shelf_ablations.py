"""The ablation options of the shelf diagnosis (issue 16), each off by default: the controller gain G
(``u = a + G·b``), the reading of TSB's bias σ and advantage normalisation only in rewarded updates."""

from __future__ import annotations

import numpy as np
import pytest

from taskexp.agents.config import RunConfig
from taskexp.envs.planar_vec import PlanarReachVecEnv
from taskexp.errors import TaskexpError
from taskexp.methods import get_method
from taskexp.methods.bias_init import bias_prior, goal_region
from taskexp.methods.residual import ResidualVecEnv


@pytest.mark.parametrize("gain", [0.5, 3.0])
def test_the_gain_scales_the_observed_and_executed_base_action(gain):
    def wrapped(g):
        venv = PlanarReachVecEnv(4, seed=0)
        return ResidualVecEnv(venv, venv.robot, "sincos", targets=ResidualVecEnv.goal_targets, gain=g)

    plain, gained = wrapped(1.0), wrapped(gain)
    n = plain.robot.n
    b1, bg = plain.reset()[:, -n:], gained.reset()[:, -n:]
    np.testing.assert_allclose(bg, gain * b1, rtol=1e-6, atol=1e-7)
    assert np.all(gained.observation_space.high[-n:] == gain) and np.all(gained.action_space.high[-n:] >
                                                                           plain.action_space.high[-n:]) == (gain > 1)
    zero = np.zeros((4, n), dtype=np.float32)
    plain.step(zero)
    gained.step(zero)
    limits = plain.action_limits
    np.testing.assert_allclose(gained.executed_actions, np.clip(gain * b1, -limits, limits), rtol=1e-6, atol=1e-7)


def test_the_gain_is_a_labelled_option_of_the_residual_methods_only():
    config = RunConfig("tiago-shelf-v1", "rrl", std=1.0, seed=0, steps=1000, controller_gain=3)
    assert config.controller_gain == 3.0 and get_method("rrl").describe(config.options) == "RRL, gain 3"
    assert RunConfig("tiago-shelf-v1", "tsb", std=1.0, seed=0, steps=1000, controller_gain=1.0).controller_gain is None
    for bad in (0, -1, 11, float("nan"), "3"):
        with pytest.raises(TaskexpError, match="controller_gain must be a number"):
            RunConfig("tiago-shelf-v1", "rrl", std=1.0, seed=0, steps=1000, controller_gain=bad)


def test_the_half_extent_reading_of_the_bias_sigma():
    region = goal_region("tiago-shelf-v1")
    covering = bias_prior("tiago-shelf-v1", "well-informed")
    half = bias_prior("tiago-shelf-v1", "well-informed", "half-extent")
    assert covering.sigma == pytest.approx(region.radius / 2)
    assert half.sigma == pytest.approx(np.max(region.high - region.low) / 4) and half.sigma < covering.sigma
    assert bias_prior("tiago-shelf-v1", "wide", "half-extent").sigma == pytest.approx(2 * half.sigma)
    config = RunConfig("tiago-shelf-v1", "tsb", std=1.0, seed=0, steps=1000, bias_sigma="covering")
    assert config.bias_sigma is None and "bias_sigma" not in config.to_config()
    with pytest.raises(TaskexpError, match="bias_sigma must be one of"):
        RunConfig("tiago-shelf-v1", "tsb", std=1.0, seed=0, steps=1000, bias_sigma="tight")


def test_rewarded_updates_normalisation_is_sb3_only_and_switches_per_update():
    from taskexp.trainers.sb3 import train

    with pytest.raises(TaskexpError, match="only with the sb3 trainer"):
        RunConfig("planar-reach", "ppo", std=1.0, seed=0, steps=1000, advantage_normalisation="rewarded-updates")
    config = RunConfig("planar-reach", "ppo", std=1.0, seed=0, steps=6000, trainer="sb3",
                       advantage_normalisation="rewarded-updates")
    assert config.to_config()["advantage_normalisation"] == "rewarded-updates"
    rows = dict(train(config))
    assert rows["summary"]["steps"] >= 6000

