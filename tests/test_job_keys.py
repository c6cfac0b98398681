"""Job keys are a contract: the runs stored in the committed databases keep their keys.

A job's key is the SHA-256 of its stored configuration (:func:`~taskexp.storage.provenance.config_key`);
a sweep finds a finished run by it. A change to :meth:`RunConfig.to_config` (a new field, a new option,
a renamed default) that changes the key of a stored run makes every sweep of it run again and every
report count it twice, so these tests pin the keys: literally for known configurations, and for every
training job of the committed reproduction databases.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from taskexp.agents.config import RunConfig
from taskexp.storage.provenance import config_key

REPRODUCTION = Path(__file__).resolve().parent.parent / "results" / "reproduction"

#: Schema-2 databases of committed reproductions (``planar.sqlite`` is schema 1: its keys hash the
#: schema-1 configuration, which a sweep migrates; see docs/runs-and-sweeps.md).
DATABASES = ("planar_equivalence", "planar_full", "tiago_reach", "tiago_shelf")

#: Known configurations and their keys (computed when the key contract was pinned; each is a run stored
#: in the database named).
PINNED = [
    (("planar-reach", "taas", 1.0, 0, 500_000, {"nsr": 50.0}), "planar_full",
     "265ec887f98eb93dfbd89f24423f653bd52870037111d21182b9b657f9af6354"),
    (("planar-reach", "ppo", 0.3, 24, 500_000, {}), "planar_full",
     "bb2ae365301c0dad675521322f2ab8d8aaa32cad4f0941634e0a6c0f3824104b"),
    (("tiago-reach", "taas", 1.0, 3, 1_000_000, {"nsr": 90.0}), "tiago_reach",
     "f6e4de705ce2e53a53ea782eeb5c322fa4952c34989164bc53e5e22e5c9d5547"),
    (("tiago-shelf", "rrl", 1.0, 0, 1_000_000, {}), "tiago_shelf",
     "25b23a41084a6436e99eabdc2ea09cefc551a45e2b5672362dfd71293a1d8e66"),
    (("tiago-shelf", "tsb", 1.0, 2, 1_000_000, {"bias_init": "shifted"}), "tiago_shelf",
     "0a33ee4864186b9c7157729671ac26a0a1323ba0b443b7d6809eedca100b490c"),
]


def _stored(name: str) -> list[tuple[str, dict]]:
    """``(key, config)`` of every training job of a committed database, read without writing anything."""
    connection = sqlite3.connect(f"file:{REPRODUCTION / name}.sqlite?mode=ro&immutable=1", uri=True)
    try:
        rows = connection.execute("SELECT key, config FROM jobs").fetchall()
    finally:
        connection.close()
    return [(key, config) for key, text in rows if (config := json.loads(text)).get("kind") == "train"]


@pytest.mark.parametrize(("args", "database", "key"), PINNED, ids=[p[1] + ":" + p[0][1] for p in PINNED])
def test_pinned_keys(args, database, key):
    env, method, std, seed, steps, options = args
    assert config_key(RunConfig(env, method, std, seed, steps, **options).to_config()) == key
    assert key in {stored for stored, _ in _stored(database)}


@pytest.mark.parametrize("database", DATABASES)
def test_every_stored_run_keeps_its_key(database):
    stored = _stored(database)
    assert stored, f"no training jobs in {database}"
    changed = [key for key, config in stored if config_key(RunConfig.from_config(config).to_config()) != key]
    assert not changed, f"{len(changed)} of {len(stored)} runs of {database} would get a new key"


def test_later_options_are_stored_only_where_set():
    """An option added after the key freeze (``controller_gain``) is absent from the configuration of a
    run that does not set it, so it changes no stored key; a run that sets it gets a key of its own."""
    plain = RunConfig("tiago-shelf", "rrl", 1.0, 0, 1_000_000)
    assert "controller_gain" not in plain.to_config()
    thesis_gain = RunConfig("tiago-shelf", "rrl", 1.0, 0, 1_000_000, controller_gain=1.0)
    assert thesis_gain.controller_gain is None and thesis_gain.to_config() == plain.to_config()
    gained = RunConfig("tiago-shelf", "rrl", 1.0, 0, 1_000_000, controller_gain=3.0)
    assert gained.to_config()["controller_gain"] == 3.0
    assert config_key(gained.to_config()) != config_key(plain.to_config())
    assert RunConfig.from_config(gained.to_config()) == gained
    # the options stored before the freeze stay in every configuration, None included
    assert {"nsr": None, "power": None, "bias_init": None}.items() <= plain.to_config().items()


def test_versioned_environments_have_keys_of_their_own():
    old = RunConfig("tiago-shelf", "ppo", 1.0, 0, 3_000_000).to_config()
    new = RunConfig("tiago-shelf-v1", "ppo", 1.0, 0, 3_000_000).to_config()
    assert old["env"] == "tiago-shelf" and new["env"] == "tiago-shelf-v1"
    assert config_key(old) != config_key(new)


def test_every_field_added_after_the_freeze_defaults_to_none():
    """The rule that keeps keys stable: a field outside the frozen lists must default to ``None`` (so a run
    that does not set it stores no trace of it)."""
    from dataclasses import fields

    from taskexp.agents.config import KEYED_FIELDS
    from taskexp.hyperparameters import PPOHyperparameters

    later = [f for f in fields(RunConfig) if f.name not in KEYED_FIELDS]
    assert later and all(f.default is None for f in later), [f.name for f in later]
    assert all(f.default is None for f in fields(PPOHyperparameters) if f.name not in PPOHyperparameters.KEYED)


def test_beta_and_sde_sample_freq_are_stored_only_for_their_methods():
    """``beta`` (colored) and ``sde_sample_freq`` (gsde), added after the freeze, leave every other run's
    configuration as it was; a colored run stores its β (1.0 by default), one key per β."""
    pinned = PINNED[1]
    env, method, std, seed, steps, options = pinned[0]
    plain = RunConfig(env, method, std, seed, steps, **options).to_config()
    assert "beta" not in plain and "sde_sample_freq" not in plain and config_key(plain) == pinned[2]
    colored = [RunConfig(env, "colored", std, seed, steps, beta=beta).to_config() for beta in (None, 1, 0, 2)]
    assert colored[0] == colored[1] and colored[0]["beta"] == 1.0
    assert len({config_key(c) for c in colored[1:]}) == 3
    gsde = RunConfig(env, "gsde", std, seed, steps).to_config()
    assert gsde["sde_sample_freq"] == -1 and "beta" not in gsde


def test_physics_is_keyed_only_where_it_is_not_the_default():
    """``physics`` (issue 17) came after the key freeze: PyBullet (``None``, also when named) is stored as
    nothing, so every stored TIAGo run keeps its key; a MuJoCo run gets a key of its own."""
    args = ("tiago-reach", "taas", 1.0, 3, 1_000_000)
    key = "f6e4de705ce2e53a53ea782eeb5c322fa4952c34989164bc53e5e22e5c9d5547"  # PINNED's tiago_reach run
    assert config_key(RunConfig(*args, nsr=90.0).to_config()) == key
    assert config_key(RunConfig(*args, nsr=90.0, physics="pybullet").to_config()) == key
    mujoco = RunConfig(*args, nsr=90.0, physics="mujoco")
    assert mujoco.to_config()["physics"] == "mujoco" and config_key(mujoco.to_config()) != key
    assert RunConfig.from_config(mujoco.to_config()) == mujoco
