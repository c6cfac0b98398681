"""``taskexp show --job`` (issue 19): an episode of a stored policy rendered into a GIF or a PNG grid, the
episode ``taskexp evaluate --episodes 1`` evaluates with the same seed and mode."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from taskexp.storage import Database
from jobs_helpers import rows_of

PLANAR = ["--env", "planar-reach", "--steps", "3000"]
#: Job 1: batched PPO; job 2: SB3 TAAS (the two policy formats).
RUNS = [["--method", "ppo", "--seed", "1", "--trainer", "batched"],
        ["--method", "taas", "--nsr", "50", "--seed", "2", "--trainer", "sb3"]]


def invoke(*argv) -> tuple[int, str, str]:
    """``taskexp`` in-process for module fixtures (the ``cli`` fixture is per test)."""
    from taskexp.cli.main import main

    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        return int(exc.code or 0), "", ""
    raise AssertionError("main() did not exit")


@pytest.fixture(scope="module")
def planar_db(tmp_path_factory) -> str:
    """Two tiny planar runs (3,000 steps each) with stored policies."""
    db = str(tmp_path_factory.mktemp("show") / "runs.sqlite")
    for run in RUNS:
        assert invoke("train", *PLANAR, *run, "--db", db)[0] == 0
    return db


def shown(cli, *argv) -> dict:
    """Run ``taskexp show`` and parse its report line: frames and the episode's return and seed."""
    code, out, err = cli("show", *argv)
    assert code == 0, err
    match = re.search(r"episode of seed (\d+): return (\S+) in (\d+) steps; (\d+) frames", out)
    assert match, out
    return {"seed": int(match[1]), "return": float(match[2]), "steps": int(match[3]), "frames": int(match[4])}


def evaluated(cli, db: str, job: int, *extra) -> dict:
    code, out, err = cli("evaluate", "--job", job, "--db", db, "--episodes", "1", "--json", *extra)
    assert code == 0, err
    return json.loads(out)


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as image:
        assert image.format == "GIF" and getattr(image, "is_animated", False)
        frames = []
        for index in range(getattr(image, "n_frames", 1)):
            image.seek(index)
            frames.append(np.asarray(image.convert("RGB")))
        return frames


@pytest.mark.parametrize("job", [1, 2])
def test_a_gif_of_the_episode_evaluate_scores(cli, planar_db, tmp_path, job):
    jobs_before = len(Database(planar_db, create=False).jobs())
    out = tmp_path / "sub" / "episode.gif"
    default = shown(cli, "--job", job, "--db", planar_db, "--out", out)
    frames = gif_frames(out)
    assert len(frames) == default["frames"] == 301 and default["steps"] == 300  # the start and every step
    assert frames[0].shape == (360, 480, 3) and not np.array_equal(frames[0], frames[-1])
    with Image.open(out) as image:
        assert image.info["duration"] == 100  # real time: the planar arm's 0.1 s control period
    assert len(Database(planar_db, create=False).jobs()) == jobs_before  # show stores nothing
    # the default is the run's evaluation seed; deterministically, every copy of the final evaluation
    # faces that episode, so its stored mean is this episode's return
    stored = next(row for row in rows_of(Database(planar_db, create=False), job)["eval"]
                  if row["mode"] == "deterministic")
    assert default["seed"] == job + 1_000_003 and default["return"] == stored["mean_return"]
    for mode, seed in (("deterministic", 7), ("stochastic", 7), ("stochastic", 1_000_003 + job)):
        episode = shown(cli, "--job", job, "--db", planar_db, "--out", tmp_path / "first-and-last.gif", "--mode", mode,
                        "--episode-seed", seed, "--stride", 300, "--width", 64, "--height", 64)
        again = evaluated(cli, planar_db, job, "--mode", mode, "--seed", seed)
        assert episode["return"] == again["mean_return"] and episode["seed"] == again["seed"] == seed


def test_the_recorded_episode_is_the_evaluation_and_draws_its_states(planar_db):
    from taskexp.jobs.evaluate import evaluation_request
    from taskexp.reporting.episodes import record_episode

    request = evaluation_request(Database(planar_db, create=False), 2, 1, "stochastic", 11)
    episode, evaluation = record_episode(request.run, request.blob, request.policy["format"], False, 11)
    assert episode.q.shape == (301, 4) and episode.rewards.shape == (300,)
    assert episode.returns[-1] == evaluation.mean_return
    from taskexp.envs.planar import PlanarReachEnv

    _, trial = PlanarReachEnv().reset(seed=2)  # every copy of run 2 faces the trial of its seed
    assert np.array_equal(episode.q[0], trial["q"]) and np.array_equal(episode.goal, trial["goal"])
    # each step moves the arm by at most the action limit times the control period (per joint, wrapped)
    moves = np.angle(np.exp(1j * np.diff(episode.q, axis=0)))
    assert np.abs(moves).max() <= episode.robot.action_limits.max() * episode.robot.control_dt + 1e-6
    assert (episode.rewards > 0).tolist() == episode.in_goal[1:].tolist()  # the reward is the goal indicator


def test_a_png_grid_and_a_stride(cli, planar_db, tmp_path):
    grid = tmp_path / "episode.png"
    assert shown(cli, "--job", 1, "--db", planar_db, "--out", grid)["frames"] == 6  # steps 0, 60, …, 300
    with Image.open(grid) as image:
        assert image.format == "PNG" and image.size == (6 * 480, 360)
    strided = tmp_path / "strided.gif"
    result = shown(cli, "--job", 1, "--db", planar_db, "--out", strided, "--stride", 7, "--width", 200,
                   "--height", 150, "--fps", 25)
    assert result["frames"] == len(gif_frames(strided)) == 44  # 0, 7, …, 294 and the last step, 300
    with Image.open(strided) as image:
        assert image.size == (200, 150) and image.info["duration"] == 40


def test_bad_input_is_refused_in_one_line_writing_nothing(cli, planar_db, tmp_path):
    old = tmp_path / "old.sqlite"
    shutil.copy(Path(__file__).parent / "data" / "schema1.sqlite", old)  # runs stored before policies
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    locked = Path(planar_db).read_bytes()

    def refused(*argv, message: str, database: str = planar_db) -> None:
        out = tmp_path / "out.gif"
        code, stdout, err = cli("show", *argv, "--db", database, *([] if "--out" in argv else ["--out", out]))
        assert code == 2 and stdout == "", (code, stdout, err)
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1 and message in err, err
        assert not out.exists(), argv

    refused("--job", 99, message="no job 99")
    refused("--job", 1, message="has no stored policy", database=str(old))
    refused("--job", 7, message="is not a training run (it is a job of kind entropy)", database=str(old))
    refused("--job", 19, message="is failed, not done", database=str(old))
    refused("--job", 1, "--out", tmp_path / "episode.jpg", message="--out must name a .gif, .png file")
    refused("--job", 1, "--out", tmp_path, message="--out names a directory")
    refused("--job", 1, "--out", blocker / "episode.gif", message="is not a writable folder")
    refused("--job", 1, "--mode", "greedy", message="--mode must be one of stochastic, deterministic")
    refused("--job", 1, "--episode-seed", -1, message="--episode-seed must be a whole number")
    refused("--job", 1, "--stride", 0, message="--stride must be a whole number")
    refused("--job", 1, "--fps", 0, message="--fps must be a number in (0, 50]")
    refused("--job", 1, "--width", 10, message="--width must be a whole number")
    refused("--job", 1, "--stride", 1, "--out", tmp_path / "x.png", message="a PNG grid holds at most 60")
    refused("--job", 1, "--env", "tiago-shelf", "--seed", 3, message="--env, --seed cannot be combined with --job")
    refused("--mode", "stochastic", message="--mode needs --job")
    assert Path(planar_db).read_bytes() == locked and old.read_bytes() == (
        Path(__file__).parent / "data" / "schema1.sqlite").read_bytes()
    assert sorted(path.name for path in tmp_path.rglob("*")) == ["a-file", "old.sqlite", "work"]  # work: the cwd


@pytest.mark.slow
def test_a_tiago_reach_episode(cli, tmp_path):
    """A TIAGo++ reaching run of one update: its episode rendered by PyBullet's TinyRenderer."""
    db = str(tmp_path / "tiago.sqlite")
    code, _, err = cli("train", "--env", "tiago-reach-v1", "--method", "ppo", "--steps", "5000", "--seed", "0",
                       "--db", db)
    assert code == 0, err
    out = tmp_path / "reach.gif"
    episode = shown(cli, "--job", 1, "--db", db, "--out", out, "--width", 160, "--height", 120, "--stride", 50)
    frames = gif_frames(out)
    assert len(frames) == episode["frames"] == 11 and episode["steps"] == 500
    assert frames[0].shape == (120, 160, 3) and not np.array_equal(frames[0], frames[-1])  # the arm moves
    assert episode["return"] == evaluated(cli, db, 1, "--mode", "deterministic")["mean_return"]
    stochastic = shown(cli, "--job", 1, "--db", db, "--out", tmp_path / "reach.png", "--mode", "stochastic",
                       "--episode-seed", 5, "--width", 160, "--height", 120)
    with Image.open(tmp_path / "reach.png") as image:
        assert image.size == (6 * 160, 120) and stochastic["frames"] == 6
    assert stochastic["return"] == evaluated(cli, db, 1, "--mode", "stochastic", "--seed", 5)["mean_return"]
