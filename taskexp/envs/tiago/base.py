"""What both TIAGo tasks share: a Gymnasium environment holding one :class:`TiagoSim`.

:class:`TiagoEnv` is the task layer over the simulator: action and observation spaces,
reset and step, the +1 reward inside the goal ball, ``info`` and pictures. A task
(:class:`~taskexp.envs.tiago.reach.TiagoReachEnv`,
:class:`~taskexp.envs.tiago.shelf.TiagoShelfEnv`) fills in the abstract methods: its
obstacles, its observation (a function of joint angles and goal, batched over a leading
axis so that :class:`~taskexp.envs.tiago.vec.TiagoVecEnv` uses the same code) and how an
episode starts.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from taskexp.envs.physics import PHYSICS_ENGINES
from taskexp.envs.tiago.geometry import GoalRegion, StaticBox, check_version
from taskexp.envs.tiago.sim import CONTACT_ERP, SOLVER_ITERATIONS, Camera, PhysicsSettings, TiagoSim, drive
from taskexp.errors import TaskexpError
from taskexp.robots.profile import ArmProfile
from taskexp.robots.tiago_model import MODELS, TiagoModel
from taskexp.robots.urdf import UrdfRobot

if TYPE_CHECKING:  # pragma: no cover
    from taskexp.envs.tiago.mujoco_sim import MujocoTiagoSim

#: Goal radius in m (thesis, Tables A.9 and A.11).
GOAL_RADIUS = 0.1

#: Fraction of each joint range the start configuration is drawn from (Tables A.9, A.11).
START_RANGE_FRACTION = 0.8

#: The robot of each task version: v0 the single-arm TIAGo's frames, v1 the TIAGo++ right arm
#: (the thesis' robot; docs/tiago.md).
ROBOT_MODELS: dict[int, TiagoModel] = {model.version: model for model in MODELS.values()}


def goal_distances(ee_positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Euclidean end-effector–goal distances over a leading batch axis (reward test, §4.6)."""
    return np.linalg.norm(np.asarray(ee_positions) - np.asarray(goals), axis=-1)


class TiagoEnv(gym.Env, ABC):
    """A velocity-controlled 7-DoF arm in PyBullet or MuJoCo rewarded +1 per step inside a goal ball.

    :param version: the task version (``taskexp/Tiago…-v<version>``): its robot
        (:data:`ROBOT_MODELS`) and scene.
    :param goal_radius: radius of the rewarded ball around the goal, m.
    :param physics_frequency: physics rate in Hz, a multiple of the control rate (default:
        the task's :attr:`default_physics_frequency`).
    :param motor_force: maximum force of every arm joint's velocity motor, N·m (default: the profile's,
        :data:`~taskexp.envs.tiago.sim.MOTOR_FORCE` for TIAGo).
    :param solver_iterations: PyBullet constraint-solver iterations per physics step.
    :param contact_erp: PyBullet contact error-reduction parameter (``None``: PyBullet's default).
    :param preset_velocities: start every physics step from the motor targets (see
        :class:`~taskexp.envs.tiago.sim.PhysicsSettings`).
    :param physics: the physics engine, ``"pybullet"`` (:class:`~taskexp.envs.tiago.sim.TiagoSim`, the
        default) or ``"mujoco"`` (:class:`~taskexp.envs.tiago.mujoco_sim.MujocoTiagoSim`, built from the
        PyBullet settings by :meth:`~taskexp.envs.tiago.mujoco_sim.MujocoPhysicsSettings.from_pybullet`:
        its own rate, 4 substeps per control step; ``solver_iterations`` and ``contact_erp`` do not apply).
        Pictures are PyBullet's either way.
    :param render_mode: ``None`` or ``"rgb_array"``.
    :param render_size: ``(width, height)`` of rendered images in pixels.
    :param profile: the simulated arm (:class:`~taskexp.robots.profile.ArmProfile`, docs/arms.md); default
        the TIAGo model of ``version`` (:data:`ROBOT_MODELS`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012 (gymnasium's convention)

    #: Control rate in Hz (Δt = 1 / control_frequency).
    control_frequency: ClassVar[float]
    #: Physics rate in Hz used unless the constructor is given another one.
    default_physics_frequency: ClassVar[float]
    #: Camera of :meth:`render_image`.
    camera: ClassVar[Camera]
    #: Where goals are drawn from.
    goal_region: GoalRegion

    def __init__(self, version: int = 0, goal_radius: float = GOAL_RADIUS, physics_frequency: float | None = None,
                 motor_force: float | None = None, solver_iterations: int = SOLVER_ITERATIONS,
                 contact_erp: float | None = CONTACT_ERP, preset_velocities: bool = True, physics: str = "pybullet",
                 render_mode: str | None = None, render_size: tuple[int, int] = (640, 480),
                 profile: ArmProfile | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise TaskexpError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not np.isfinite(goal_radius) or goal_radius <= 0:
            raise TaskexpError(f"goal_radius must be a positive number of m, got {goal_radius!r}")
        check_version(version)
        if physics not in PHYSICS_ENGINES:
            raise TaskexpError(f"physics must be one of {', '.join(PHYSICS_ENGINES)}, got {physics!r}")
        frequency = self.default_physics_frequency if physics_frequency is None else physics_frequency
        model: TiagoModel | ArmProfile = ROBOT_MODELS[int(version)] if profile is None else profile
        #: The simulated arm (docs/arms.md).
        self.profile: ArmProfile = model.profile if isinstance(model, TiagoModel) else model
        if motor_force is None:
            motor_force = self.profile.motor_force
        settings = PhysicsSettings(float(frequency), solver_iterations, contact_erp, motor_force, preset_velocities)
        #: The physics engine (``pybullet`` or ``mujoco``).
        self.physics: str = physics
        self.version = int(version)
        self.goal_radius = float(goal_radius)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.metadata = {**self.metadata, "render_fps": round(self.control_frequency)}
        #: Kinematic model of the same URDF (Jacobian methods, TAAS, TSB, batched task outcomes).
        self.robot: UrdfRobot = self.profile.robot(1.0 / self.control_frequency)
        #: The simulated world (:class:`TiagoSim` or :class:`MujocoTiagoSim`) and its backend's lock-step
        #: ``drive(sims, commands)``.
        self.sim: TiagoSim | MujocoTiagoSim
        if physics == "mujoco":
            from taskexp.envs.tiago import mujoco_sim

            self.sim = mujoco_sim.MujocoTiagoSim(self.robot, self.control_frequency, settings, self._obstacles(),
                                                 self.goal_radius, model=model)
            self.drive: Callable[..., np.ndarray] = mujoco_sim.drive
        else:
            self.sim = TiagoSim(self.robot, self.control_frequency, settings, self._obstacles(), self.goal_radius,
                                model=model)
            self.drive = drive
        limits = self.robot.action_limits.astype(np.float32)
        self.action_space = spaces.Box(-limits, limits, dtype=np.float32)
        self.observation_space = self._observation_space()
        self.goal = np.zeros(3)

    @property
    def physics_frequency(self) -> float:
        return self.sim.physics.frequency

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return self.sim.substeps

    # ---- the task (abstract) ---------------------------------------------------------

    @abstractmethod
    def _obstacles(self) -> Sequence[StaticBox]:
        """Static obstacles of the scene besides floor and robot."""

    @abstractmethod
    def _observation_space(self) -> spaces.Box:
        """The observation space."""

    @abstractmethod
    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Observations (float32) of joint angles ``q`` ``(..., 7)`` and goals ``(..., 3)``."""

    @abstractmethod
    def _episode_start(self, seeded: bool, options: dict) -> tuple[np.ndarray, np.ndarray]:
        """``(start configuration, goal)`` of the episode being reset.

        :param seeded: whether ``reset`` was given a seed.
        :param options: the ``reset`` options.
        """

    # ---- episode start helpers -------------------------------------------------------

    def _sample_start_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform over the central 80 % of each joint range, collision-free draws only (Tables A.9, A.11)."""
        return self.sim.sample_free_configuration(rng, START_RANGE_FRACTION)

    def _override(self, q0: np.ndarray, goal: np.ndarray, options: dict) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``options["q0"]`` (clipped to the joint limits) and ``options["goal"]``."""
        if options.get("q0") is not None:
            q0 = self.robot.joint_limits.clip(_validated("q0", options["q0"], (self.robot.n,)))
        if options.get("goal") is not None:
            goal = _validated("goal", options["goal"], (3,))
        return q0, goal

    # ---- gymnasium API ---------------------------------------------------------------

    def _info(self, q: np.ndarray, ee_position: np.ndarray) -> dict[str, Any]:
        """``ee_position``, ``goal``, ``q``, ``distance``, ``in_goal`` (the keys of the planar environment).

        The end-effector position comes from the URDF kinematics of ``q`` (double precision;
        PyBullet's ``getLinkState`` reports the same point in single precision, to ~3e-8 m), the
        same function :class:`~taskexp.envs.tiago.vec.TiagoVecEnv` applies to all copies at once.
        """
        distance = float(goal_distances(ee_position, self.goal))
        return {"ee_position": ee_position, "goal": self.goal.copy(), "q": np.array(q, dtype=float),
                "distance": distance, "in_goal": distance <= self.goal_radius}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        self.sim.restore()
        q0, goal = self._episode_start(seed is not None, options)
        self.goal = np.asarray(goal, dtype=float).copy()
        q0 = np.asarray(q0, dtype=float)
        self.sim.set_joint_angles(q0)
        return self.observe(q0, self.goal), self._info(q0, self.robot.fk(q0))

    def step(self, action):
        q = self.drive([self.sim], np.asarray(action, dtype=float).reshape(1, self.robot.n))[0]
        info = self._info(q, self.robot.fk(q))
        reward = 1.0 if info["in_goal"] else 0.0
        return self.observe(q, self.goal), reward, False, False, info

    # ---- pictures --------------------------------------------------------------------

    def render_image(self, width: int | None = None, height: int | None = None, show_goal: bool = True) -> np.ndarray:
        """An RGB image ``(height, width, 3)`` of the scene from :attr:`camera`, with the goal
        ball as a translucent red sphere."""
        return self.sim.render_image(width or self.render_size[0], height or self.render_size[1], self.camera,
                                     self.goal if show_goal else None)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.render_image()
        return None

    def close(self) -> None:
        self.sim.close()
        super().close()


def _validated(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = np.full(0, np.nan)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise TaskexpError(f"options[{name!r}] must be {shape[0]} finite numbers, got {value!r}")
    return array
