"""Where the shelf task starts: the end-effector's start position against the shelf and the goal.

Not a timing: a measurement of the start distribution of ``tiago-shelf`` (goal uniform over the goal
region, start configuration uniform over the central 80 % of each joint range, collision-free;
``TiagoShelfEnv``), over the episodes ``reset(seed=s)`` draws for ``s = 0 … episodes − 1``:

* the end-effector's start position (quantiles of x, y, z) against the shelf's front plane, boards
  and top, and its distance to the goal;
* **blocked**: the share of episodes whose straight end-effector path to the goal crosses a shelf box
  (a lower bound on what the boards and walls cost a controller that moves the end-effector straight
  at the goal: the links behind it can collide where the end-effector does not);
* **at goal height**: the share whose end-effector starts between the boards of the goal's compartment.

Run: ``PYTHONPATH=$PWD .venv/bin/python benchmarks/shelf_starts.py [--episodes 400]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from taskexp.envs.tiago.geometry import Box, ShelfGeometry
from taskexp.envs.tiago.shelf import TiagoShelfEnv


def measure(episodes: int, geometry: ShelfGeometry) -> dict[str, np.ndarray]:
    """End-effector start positions, goals and the blocked flag of ``episodes`` shelf episodes."""
    env = TiagoShelfEnv(geometry)
    starts, goals = [], []
    for seed in range(episodes):
        _, info = env.reset(seed=seed)
        starts.append(info["ee_position"])
        goals.append(info["goal"])
    env.close()
    start, goal = np.array(starts), np.array(goals)
    blocked = np.zeros(episodes, dtype=bool)
    for _, centre, half in geometry.boxes():
        blocked |= Box(tuple(centre - half), tuple(centre + half)).crossed_by(start, goal)
    return {"start": start, "goal": goal, "blocked": blocked}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=400, help="episodes (seeds 0 … episodes − 1)")
    args = parser.parse_args()
    geometry = ShelfGeometry()  # the task's default shelf
    result = measure(args.episodes, geometry)
    start, goal = result["start"], result["goal"]
    boards = np.array(geometry.board_tops)
    print(f"{args.episodes} episodes; shelf front x = {geometry.front_x} m, boards at z = {boards.tolist()} m")
    quantiles = [0.05, 0.25, 0.5, 0.75, 0.95]
    for axis, name in enumerate("xyz"):
        print(f"  end-effector start {name} (5/25/50/75/95 %): {np.quantile(start[:, axis], quantiles).round(2)}")
    distance = np.linalg.norm(goal - start, axis=1)
    print(f"  start distance to goal (5/25/50/75/95 %): {np.quantile(distance, quantiles).round(2)} m")
    print(f"  behind the front plane: {(start[:, 0] >= geometry.front_x).mean():.0%}; "
          f"above the shelf top: {(start[:, 2] > boards[-1]).mean():.0%}; "
          f"below the lowest board: {(start[:, 2] < boards[0]).mean():.0%}")
    compartments = geometry.compartments()  # bottom first; the goal's is the one whose heights hold it
    floor, ceiling = (np.array([box.low[2] for box in compartments]), np.array([box.high[2] for box in compartments]))
    index = np.searchsorted(floor, goal[:, 2]) - 1
    at_height = (start[:, 2] > floor[index]) & (start[:, 2] < ceiling[index])
    print(f"  at goal height: {at_height.mean():.0%}; blocked: {result['blocked'].mean():.0%}")


if __name__ == "__main__":
    main()
