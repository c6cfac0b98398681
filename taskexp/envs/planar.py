"""Planar reaching: a 4-link unit arm keeps its end-effector inside a goal disc (thesis §4.6, Table A.7).

The module holds the single Gymnasium environment :class:`PlanarReachEnv` and the pieces it
shares with the natively vectorized :class:`taskexp.envs.planar_vec.PlanarReachVecEnv`
(trial sampling, angle wrapping, observation and reward), so both compute bit-identical results.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from taskexp.errors import TaskexpError
from taskexp.robots.planar import PlanarArm

DEFAULT_LINK_LENGTHS: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
DEFAULT_GOAL_RADIUS = 0.5
DEFAULT_ACTION_LIMIT = float(np.pi)
DEFAULT_CONTROL_DT = 0.1


# --------------------------------------------------------------------------------------------
# Shared pieces (batched over leading axes; used by the single and the vectorized environment)
# --------------------------------------------------------------------------------------------


def wrap_angles(q: np.ndarray) -> np.ndarray:
    """Joint angles wrapped to ``[-π, π)`` (up to rounding); angles already inside stay bit-identical."""
    return q - (2 * np.pi) * np.floor((q + np.pi) / (2 * np.pi))


def sample_goal(rng: np.random.Generator, reach: float) -> np.ndarray:
    """One goal uniform by area over the disc of radius ``reach`` around the base.

    The radius is ``reach·sqrt(U)`` (so ``P(r ≤ ρ) = (ρ/reach)²``), the angle uniform in ``[-π, π)``.
    """
    radius = reach * np.sqrt(rng.uniform())
    angle = rng.uniform(-np.pi, np.pi)
    return np.array([radius * np.cos(angle), radius * np.sin(angle)])


def sample_trial(rng: np.random.Generator, robot: PlanarArm) -> tuple[np.ndarray, np.ndarray]:
    """A trial's ``(goal, q0)``: goal uniform over the reachable disc, then ``q0`` uniform over ``[-π, π)^n``.

    The draw order is part of the contract: a copy of the vectorized environment seeded with
    ``s`` draws exactly the trial a :class:`PlanarReachEnv` reset with ``seed=s`` draws.
    """
    goal = sample_goal(rng, robot.reach)
    initial_q = rng.uniform(-np.pi, np.pi, size=robot.n)
    return goal, initial_q


def observe(q: np.ndarray) -> np.ndarray:
    """Observation ``[sin q, cos q]`` as float32, shape ``(..., 2n)``."""
    return np.concatenate([np.sin(q), np.cos(q)], axis=-1).astype(np.float32)


def distance_to_goal(ee_position: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Euclidean distance between end-effector and goal over the last axis."""
    difference = ee_position - goal
    return np.sqrt(np.sum(difference * difference, axis=-1))


def in_goal_reward(distance: np.ndarray, goal_radius: float) -> np.ndarray:
    """+1 where the end-effector lies inside the goal disc (``distance ≤ radius``), else 0."""
    return np.asarray(distance <= goal_radius, dtype=np.float64)


def validated_point(value: Any, size: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of length ``size``; one-line :class:`TaskexpError` otherwise."""
    try:
        point = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TaskexpError(f"{what} must be {size} numbers, got {value!r}") from None
    if point.shape != (size,) or not np.all(np.isfinite(point)):
        raise TaskexpError(f"{what} must be {size} finite numbers, got {value!r}")
    return point.copy()


def build_planar_arm(link_lengths: Sequence[float], action_limit: float, control_dt: float) -> PlanarArm:
    """The environment's :class:`PlanarArm`, validating the arguments (one-line :class:`TaskexpError`)."""
    try:
        lengths = np.asarray(link_lengths, dtype=float)
    except (TypeError, ValueError):
        raise TaskexpError(f"link_lengths must be positive numbers, got {link_lengths!r}") from None
    if lengths.ndim != 1 or lengths.size == 0 or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise TaskexpError(f"link_lengths must be a non-empty list of positive numbers, got {link_lengths!r}")
    if not np.isfinite(action_limit) or action_limit <= 0:
        raise TaskexpError(f"action_limit must be a positive number of rad/s, got {action_limit!r}")
    if not np.isfinite(control_dt) or control_dt <= 0:
        raise TaskexpError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
    return PlanarArm(link_lengths=tuple(lengths), action_limit=float(action_limit), control_dt=float(control_dt))


def validated_goal_radius(goal_radius: float) -> float:
    """``goal_radius`` as a positive finite float; one-line :class:`TaskexpError` otherwise."""
    if not np.isfinite(goal_radius) or goal_radius <= 0:
        raise TaskexpError(f"goal_radius must be a positive number, got {goal_radius!r}")
    return float(goal_radius)


def planar_spaces(robot: PlanarArm) -> tuple[spaces.Box, spaces.Box]:
    """``(observation_space, action_space)``: sin/cos of every joint, and joint velocities within the limits."""
    observation_space = spaces.Box(-1.0, 1.0, shape=(2 * robot.n,), dtype=np.float32)
    limits = robot.action_limits.astype(np.float32)
    action_space = spaces.Box(-limits, limits, dtype=np.float32)
    return observation_space, action_space


# --------------------------------------------------------------------------------------------
# The single environment
# --------------------------------------------------------------------------------------------


class PlanarReachEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    Planar reaching (thesis §4.6, Fig. 4.4a, Table A.7). A serial arm of four revolute joints and
    links of unit length moves in the x-y plane without joint limits. It is velocity-controlled at
    10 Hz and shall bring its end-effector into a goal disc of radius 0.5 and keep it there for
    the rest of the 300-step episode.

    A *trial* is one goal and one initial joint configuration. Both are drawn once from the seed:
    `reset(seed=s)` starts trial `s`, a later `reset()` without a seed restarts the same trial
    (same goal, same initial configuration), and `reset(seed=s2)` starts a new trial. This is the
    thesis setup, where goal and start are "sampled randomly at the beginning of the training".

    ## Action Space

    The action is an `ndarray` of shape `(4,)`: a velocity command in rad/s for every joint,
    clipped to the action limits. One step moves `q ← q + 0.1·u`.

    | Num | Action                  | Min | Max |
    |-----|-------------------------|-----|-----|
    | i   | velocity of joint i     | -π  | π   |

    ## Observation Space

    The observation is an `ndarray` of shape `(8,)`, float32: the sine and cosine of every joint
    angle (angles are kept wrapped to `[-π, π)`, which the observation does not see).

    | Num   | Observation  | Min  | Max |
    |-------|--------------|------|-----|
    | 0-3   | sin(q_i)     | -1.0 | 1.0 |
    | 4-7   | cos(q_i)     | -1.0 | 1.0 |

    ## Rewards

    +1 for every step after which the end-effector is inside the goal disc
    (`‖f(q) − goal‖ ≤ 0.5`), 0 otherwise. The return of an episode is therefore in `[0, 300]`.

    ## Starting State

    The goal is uniform by area over the reachable disc (radius 4 = sum of the link lengths):
    radius `4·sqrt(U)`, angle uniform. The initial joint configuration is uniform over
    `[-π, π)^4`. Both are drawn once per trial (see Description); `reset(options=...)` may
    override them with `{"goal": (x, y), "q0": (q1, .., q4)}`, and `{"new_trial": True}` draws the
    next trial from the environment's random generator without reseeding. An override becomes
    part of the trial: later `reset()` calls restart from it.

    ## Episode End

    The episode never terminates. It is truncated after 300 steps by the `TimeLimit` wrapper that
    `gymnasium.make("taskexp/PlanarReach-v0")` adds (`max_episode_steps=300`); the raw class does
    not count steps.

    ## Arguments

    - `goal_radius`: radius of the goal disc (default 0.5).
    - `link_lengths`: link lengths of the arm (default `(1, 1, 1, 1)`).
    - `action_limit`: symmetric joint-velocity limit in rad/s (default π).
    - `control_dt`: control period in s (default 0.1, i.e. 10 Hz).
    - `fixed_goal`: a goal used for every trial instead of a random one (default `None`).
    - `fixed_q0`: an initial configuration used for every trial instead of a random one (default `None`).
    - `render_mode`: only `None` is supported.

    ```python
    >>> import gymnasium as gym, taskexp
    >>> env = gym.make("taskexp/PlanarReach-v0")
    >>> obs, info = env.reset(seed=0)
    >>> sorted(info)
    ['distance', 'ee_position', 'goal', 'in_goal', 'q']

    ```

    The info of `reset` and `step` holds `ee_position` (2,), `goal` (2,), `q` (4,), the
    end-effector's `distance` to the goal and `in_goal` (whether it lies inside the disc).
    `env.unwrapped.robot` is the :class:`taskexp.robots.planar.PlanarArm` (kinematics, Jacobians).
    """

    metadata: dict[str, Any] = {"render_modes": [], "render_fps": 10}  # noqa: RUF012 - gymnasium's Env declares it

    def __init__(
        self,
        goal_radius: float = DEFAULT_GOAL_RADIUS,
        link_lengths: Sequence[float] = DEFAULT_LINK_LENGTHS,
        action_limit: float = DEFAULT_ACTION_LIMIT,
        control_dt: float = DEFAULT_CONTROL_DT,
        fixed_goal: Sequence[float] | None = None,
        fixed_q0: Sequence[float] | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise TaskexpError(f"PlanarReachEnv does not render; render_mode must be None, got {render_mode!r}")
        self.render_mode = render_mode
        self.robot = build_planar_arm(link_lengths, action_limit, control_dt)
        self.goal_radius = validated_goal_radius(goal_radius)
        self.fixed_goal = None if fixed_goal is None else validated_point(fixed_goal, 2, "fixed_goal")
        self.fixed_q0 = None if fixed_q0 is None else wrap_angles(validated_point(fixed_q0, self.robot.n, "fixed_q0"))
        self.observation_space, self.action_space = planar_spaces(self.robot)
        # The current trial (None until the first reset) and the current joint configuration.
        self.goal: np.ndarray | None = None
        self.q0: np.ndarray | None = None
        self.q: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Restart the current trial, or start a new one when a seed is given (see class docstring)."""
        super().reset(seed=seed)
        options = options or {}
        if seed is not None or self.goal is None or self.q0 is None or options.get("new_trial", False):
            goal, initial_q = sample_trial(self.np_random, self.robot)
            self.goal = goal if self.fixed_goal is None else self.fixed_goal.copy()
            self.q0 = wrap_angles(initial_q) if self.fixed_q0 is None else self.fixed_q0.copy()
        if options.get("goal") is not None:
            self.goal = validated_point(options["goal"], 2, "options['goal']")
        if options.get("q0") is not None:
            self.q0 = wrap_angles(validated_point(options["q0"], self.robot.n, "options['q0']"))
        self.q = self.q0.copy()
        return observe(self.q), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Move ``q ← wrap(q + Δt·clip(u))``; reward +1 if the end-effector is then in the goal disc."""
        q, _ = self._trial()
        velocity = np.asarray(action, dtype=float).reshape(self.robot.n)
        self.q = wrap_angles(self.robot.step(q, velocity))
        info = self._info()
        reward = float(in_goal_reward(info["distance"], self.goal_radius))
        return observe(self.q), reward, False, False, info

    def _trial(self) -> tuple[np.ndarray, np.ndarray]:
        """The current configuration and goal."""
        if self.q is None or self.goal is None:
            raise TaskexpError("PlanarReachEnv.step() called before reset()")
        return self.q, self.goal

    def _info(self) -> dict[str, Any]:
        q, goal = self._trial()
        ee_position = self.robot.fk(q)
        distance = distance_to_goal(ee_position, goal)
        return {
            "ee_position": ee_position,
            "goal": goal.copy(),
            "q": q.copy(),
            "distance": float(distance),
            "in_goal": bool(distance <= self.goal_radius),
        }
