"""Env steps per second of the MuJoCo TIAGo backend against PyBullet's, measured in one run (issue 17).

One control step = ``drive`` (velocity servo with joint-limit clamping over all substeps) plus the
end-effector position of every world (URDF kinematics, as the task layer computes it). Commands:
uniform random within the action limits from the middle of the joint ranges, worlds restored every
500 steps (contacts with torso, base and shelf included). Sections: one world stepped in a Python
loop; N worlds in lock-step through one ``drive`` call. ``mujoco.rollout`` is not used: the servo's
bias feed-forward needs a hook between ``mj_step1`` and ``mj_step2`` and the limit clipping a
round trip per substep, so rollout would run one substep per call with different physics.

    .venv/bin/python benchmarks/bench_mujoco.py [--steps 3000] [--worlds 10] [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from taskexp.envs.tiago.geometry import ShelfGeometry
from taskexp.envs.tiago.mujoco_sim import MujocoTiagoSim
from taskexp.envs.tiago.mujoco_sim import drive as mujoco_drive
from taskexp.envs.tiago.sim import PhysicsSettings, TiagoSim
from taskexp.envs.tiago.sim import drive as pybullet_drive
from taskexp.robots.urdf import tiago

TASKS = {"reaching (25 Hz)": (25.0, False), "shelf (100 Hz)": (100.0, True)}


def rate(sims, drive, robot, steps: int, seed: int = 0) -> float:
    """Control steps per second per world (env steps/s summed over the worlds)."""
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-1, 1, (steps, len(sims), robot.n)) * robot.action_limits
    q0 = (robot.joint_limits.lower + robot.joint_limits.upper) / 2
    start = time.perf_counter()
    for t in range(steps):
        if t % 500 == 0:
            for sim in sims:
                sim.restore()
                sim.set_joint_angles(q0)
        robot.fk(drive(sims, commands[t]))
    return steps * len(sims) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--worlds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}; best of {args.repeats}; {args.steps} control steps")
    print(f"  {'task':<18} {'worlds':>6} {'PyBullet steps/s':>17} {'MuJoCo steps/s':>15} {'ratio':>6}")
    for task, (frequency, with_shelf) in TASKS.items():
        robot = tiago(control_dt=1 / frequency)
        obstacles = ShelfGeometry().obstacles() if with_shelf else []
        for worlds in (1, args.worlds):
            pb = [TiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            mj = [MujocoTiagoSim(robot, frequency, PhysicsSettings(frequency), obstacles) for _ in range(worlds)]
            steps = max(args.steps // worlds, 500)
            pb_rate = max(rate(pb, pybullet_drive, robot, steps) for _ in range(args.repeats))
            mj_rate = max(rate(mj, mujoco_drive, robot, steps) for _ in range(args.repeats))
            print(f"  {task:<18} {worlds:>6} {pb_rate:>17,.0f} {mj_rate:>15,.0f} {mj_rate / pb_rate:>5.2f}×")
            for sim in pb + mj:
                sim.close()


if __name__ == "__main__":
    main()
