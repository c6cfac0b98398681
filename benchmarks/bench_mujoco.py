"""Env steps per second of the MuJoCo TIAGo backend against PyBullet's, measured in one run (issue 17).

One control step = ``drive`` (velocity servo with joint-limit clamping over all substeps) plus the
end-effector position of every world as the vector environment gets it (PyBullet: URDF kinematics;
MuJoCo: the sites its batch computed, ``mujoco_sim.end_effectors``). Commands: uniform random within
the action limits from the middle of the joint ranges, worlds restored every 500 steps (contacts with
torso, base and shelf included). Sections: one world stepped in a Python loop; N worlds in lock-step
through one ``drive`` call. MuJoCo runs the native servo (one ``mujoco.batch.Batch.step`` per control
step for all worlds); ``--python-servo`` adds a column for the python servo (the hook between
``mj_step1`` and ``mj_step2`` of every substep, the backend before issue 17's speed work).

Second part (``--copies``): training-like stepping of 10/20/40 copies of ``tiago-reach-v1`` through
:class:`~taskexp.envs.tiago.vec.TiagoVecEnv` (``make_group_vec_env``: the batched trainer's environment,
one copy per seed, random actions in the action box, resets at the horizon), env steps per CPU-second
(``time.process_time``: the other processes on a loaded machine do not count) on either backend, the
ratio against PyBullet measured in the same run. ``--rollout`` adds one rollout of the batched trainer
(``BatchedPPO.collect_rollout``: policy forward passes included) for a group of 10 PPO agents.
``--substeps N`` sets the native servo's physics steps per reaching control step
(``mujoco_sim.SUBSTEPS_FREE``, default 1), ``--threads N`` the batch's threads (``mujoco_sim.THREADS``;
threads cannot raise steps per CPU-second, so the wall-clock rate is printed as well).

    .venv/bin/python benchmarks/bench_mujoco.py [--steps 3000] [--worlds 10] [--repeats 2] [--python-servo]
    .venv/bin/python benchmarks/bench_mujoco.py --copies 10,20,40 --vec-steps 1000 [--rollout] [--python-servo]
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

from taskexp.envs.tiago import mujoco_sim
from taskexp.envs.tiago.geometry import ShelfGeometry
from taskexp.envs.tiago.mujoco_sim import MujocoPhysicsSettings, MujocoTiagoSim
from taskexp.envs.tiago.mujoco_sim import drive as mujoco_drive
from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
from taskexp.envs.tiago.sim import drive as pybullet_drive
from taskexp.robots.urdf import tiago

TASKS = {"reaching (25 Hz)": (25.0, False), "shelf (100 Hz)": (100.0, True)}


def rate(sims, drive, end_effectors, robot, steps: int, seed: int = 0) -> tuple[float, float]:
    """Control steps per CPU-second and per wall-clock second, per world (env steps summed over the worlds).

    :param sims: the worlds.
    :param drive: the backend's lock-step drive.
    :param end_effectors: ``end_effectors(sims, q)`` of the backend.
    :param robot: the kinematic model.
    :param steps: control steps.
    :param seed: seed of the random commands.
    """
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-1, 1, (steps, len(sims), robot.n)) * robot.action_limits
    q0 = (robot.joint_limits.lower + robot.joint_limits.upper) / 2
    start, wall = time.process_time(), time.perf_counter()
    for t in range(steps):
        if t % 500 == 0:
            for sim in sims:
                sim.restore()
                sim.set_joint_angles(q0)
        end_effectors(sims, drive(sims, commands[t]))
    return steps * len(sims) / (time.process_time() - start), steps * len(sims) / (time.perf_counter() - wall)


def urdf_end_effectors(sims, q: np.ndarray) -> np.ndarray:
    """End-effector positions from the URDF kinematics (PyBullet's path in TiagoVecEnv).

    :param sims: the worlds (their first one's robot is used).
    :param q: joint angles, shape ``(N, 7)``.
    """
    return sims[0].robot.fk(q)


def vec_rate(env: str, copies: int, physics: str | None, steps: int, seed: int = 0,
             servo: str = "native") -> tuple[float, float]:
    """Env steps per CPU-second and per wall-clock second of ``copies`` copies in one TiagoVecEnv
    (the batched trainer's).

    :param env: the task.
    :param copies: copies (one seed each).
    :param physics: ``None`` (PyBullet) or ``"mujoco"``.
    :param steps: steps per copy.
    :param seed: seed of the random actions.
    :param servo: the MuJoCo servo (``python``: every copy's simulator rebuilt with the python servo).
    """
    from taskexp.agents.environments import make_group_vec_env

    vec = make_group_vec_env(env, list(range(copies)), 1, physics=physics)
    if physics == "mujoco" and servo == "python":
        vec = python_servo_copies(vec)
    rng = np.random.default_rng(seed)
    space = vec.action_space
    assert isinstance(space, gym.spaces.Box)
    low, high = space.low, space.high
    actions = rng.uniform(low, high, (steps, copies, low.size)).astype(np.float32)
    vec.reset()
    start, wall = time.process_time(), time.perf_counter()
    for t in range(steps):
        vec.step(actions[t])
    elapsed, wall_elapsed = time.process_time() - start, time.perf_counter() - wall
    vec.close()
    return steps * copies / elapsed, steps * copies / wall_elapsed


def python_servo_copies(vec):
    """The same TiagoVecEnv with every copy's MuJoCo simulator rebuilt on the python servo (4 substeps)."""
    from taskexp.envs.tiago.vec import TiagoVecEnv

    for env in vec.envs:
        old = env.sim
        settings = MujocoPhysicsSettings(mujoco_sim.SUBSTEPS * old.control_frequency, servo="python")
        env.sim = MujocoTiagoSim(old.robot, old.control_frequency, settings, old.obstacles, old.marker_radius,
                                 model=old.tiago_model)
        env.sim.set_joint_angles(old.joint_angles())
        old.close()
    return TiagoVecEnv(vec.envs, vec.horizon)


def rollout_rate(env: str, agents: int, physics: str | None) -> float:
    """Env steps per CPU-second of one batched-trainer rollout (policy forward passes included)."""
    from taskexp.agents.config import RunConfig
    from taskexp.trainers.batched import BatchedPPO

    configs = [RunConfig(env, "ppo", 1.0, seed, 10**6, trainer="batched", physics=physics) for seed in range(agents)]
    group = BatchedPPO(configs)
    start = time.process_time()
    rollout = group.collect_rollout()
    elapsed = time.process_time() - start
    group.env.close()
    return rollout.rewards.numel() / elapsed


def vec_main(args: argparse.Namespace) -> None:
    print(f"load average {os.getloadavg()[0]:.1f}; best of {args.repeats}; {args.vec_steps} steps per copy; "
          f"{args.env}, env steps per CPU-second (MuJoCo wall-clock: per second); native servo "
          f"{mujoco_sim.SUBSTEPS_FREE} substep(s) without obstacles, {mujoco_sim.THREADS} thread(s)")
    extra = f" {'python servo':>12} {'ratio':>6}" if args.python_servo else ""
    print(f"  {'copies':>6} {'PyBullet':>10} {'MuJoCo':>10} {'ratio':>6} {'MuJoCo wall':>11}{extra}")
    for copies in args.copies:
        pb = max(vec_rate(args.env, copies, None, args.vec_steps)[0] for _ in range(args.repeats))
        mj, mj_wall = max(vec_rate(args.env, copies, "mujoco", args.vec_steps) for _ in range(args.repeats))
        line = f"  {copies:>6} {pb:>10,.0f} {mj:>10,.0f} {mj / pb:>5.2f}× {mj_wall:>11,.0f}"
        if args.python_servo:
            py = max(vec_rate(args.env, copies, "mujoco", args.vec_steps, servo="python")[0]
                     for _ in range(args.repeats))
            line += f" {py:>12,.0f} {py / pb:>5.2f}×"
        print(line)
    if args.rollout:
        rates = [(rollout_rate(args.env, 10, None), rollout_rate(args.env, 10, "mujoco")) for _ in range(args.repeats)]
        pb, mj = max(pb for pb, _ in rates), max(mj for _, mj in rates)  # interleaved, best of --repeats
        print(f"  batched rollout, 10 agents × 10 copies: PyBullet {pb:,.0f}, MuJoCo {mj:,.0f} env steps per "
              f"CPU-second ({mj / pb:.2f}×)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--worlds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--copies", type=lambda text: [int(part) for part in text.split(",")], default=None,
                        help="TiagoVecEnv section instead: copy counts, e.g. 10,20,40")
    parser.add_argument("--vec-steps", type=int, default=500, help="steps per copy of the TiagoVecEnv section")
    parser.add_argument("--env", default="tiago-reach-v1")
    parser.add_argument("--rollout", action="store_true", help="also one batched-trainer rollout per backend")
    parser.add_argument("--python-servo", action="store_true", help="also MuJoCo's python servo (4 substeps)")
    parser.add_argument("--substeps", type=int, default=mujoco_sim.SUBSTEPS_FREE,
                        help="native servo: physics steps per control step without obstacles (reaching)")
    parser.add_argument("--threads", type=int, default=mujoco_sim.THREADS, help="native servo: batch threads")
    args = parser.parse_args()
    mujoco_sim.SUBSTEPS_FREE, mujoco_sim.THREADS = args.substeps, args.threads
    if args.copies:
        vec_main(args)
        return
    print(f"load average {os.getloadavg()[0]:.1f}; best of {args.repeats}; {args.steps} control steps; native servo "
          f"{mujoco_sim.SUBSTEPS_FREE} / {mujoco_sim.SUBSTEPS_OBSTACLES} substeps, {mujoco_sim.THREADS} thread(s)")
    extra = f" {'python servo':>12} {'ratio':>6}" if args.python_servo else ""
    print(f"  {'task':<18} {'worlds':>6} {'PyBullet steps/CPU-s':>21} {'MuJoCo steps/CPU-s':>19} {'ratio':>6} "
          f"{'MuJoCo wall':>11}{extra}")
    for task, (frequency, with_shelf) in TASKS.items():
        robot = tiago(control_dt=1 / frequency)
        obstacles = ShelfGeometry().obstacles() if with_shelf else []
        for worlds in (1, args.worlds):
            pb = [TiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            mj = [MujocoTiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            steps = max(args.steps // worlds, 500)
            pb_rate = max(rate(pb, pybullet_drive, urdf_end_effectors, robot, steps)[0] for _ in range(args.repeats))
            mj_rate, mj_wall = max(rate(mj, mujoco_drive, mujoco_sim.end_effectors, robot, steps)
                                   for _ in range(args.repeats))
            line = (f"  {task:<18} {worlds:>6} {pb_rate:>21,.0f} {mj_rate:>19,.0f} {mj_rate / pb_rate:>5.2f}× "
                    f"{mj_wall:>11,.0f}")
            if args.python_servo:
                settings = MujocoPhysicsSettings(mujoco_sim.SUBSTEPS * frequency, servo="python")
                py = [MujocoTiagoSim(robot, frequency, settings, obstacles) for _ in range(worlds)]
                py_rate = max(rate(py, mujoco_drive, mujoco_sim.end_effectors, robot, steps)[0]
                              for _ in range(args.repeats))
                line += f" {py_rate:>12,.0f} {py_rate / pb_rate:>5.2f}×"
                mj += py
            print(line)
            for sim in pb + mj:
                sim.close()


if __name__ == "__main__":
    main()
