"""Method options are declared once, on their methods (issue 18): validation, CLI options, labels follow."""

from __future__ import annotations

from dataclasses import fields

import pytest

from taskexp.agents.config import RunConfig
from taskexp.cli.common import sweep_option_values
from taskexp.errors import ConfigError, TaskexpError
from taskexp.methods import METHODS, OPTIONS, Method, Option, _declared, get_method, option_users, resolve_options
from taskexp.methods.controller import CONTROLLER_GAIN


def test_every_declared_option_is_a_run_field_and_every_run_option_is_declared():
    run_fields = {field.name for field in fields(RunConfig)}
    assert set(OPTIONS) <= run_fields
    assert set(OPTIONS) == {"nsr", "power", "bias_init", "controller_gain", "bias_sigma", "beta", "sde_sample_freq"}
    assert [method.name for method in option_users("controller_gain")] == ["rrl", "tsb"]
    assert get_method("tsb").defaults == {"bias_init": "well-informed", "bias_sigma": None, "controller_gain": None}
    assert get_method("taas").axes == ("nsr",) and get_method("tsb").axes == ()


def test_a_shared_option_is_one_declaration_and_two_differing_ones_are_refused():
    assert get_method("rrl").declared_options[0] is get_method("tsb").declared_options[2] is CONTROLLER_GAIN
    other = Option("controller_gain", float, None, float, "another help", str, shown_default="1")

    class Twin(Method):
        name, label, help = "twin", "Twin", "a method declaring controller_gain its own way"
        declared_options = (other,)

    with pytest.raises(TypeError, match="declared twice"):
        _declared([*METHODS.values(), Twin()])


def test_an_option_of_another_kind_or_name_is_refused_when_declared():
    with pytest.raises(TypeError, match="kind"):
        Option("steps", list, None, list, "help", str, shown_default="none")
    with pytest.raises(TypeError, match="identifier"):
        Option("bias-init", str, None, str, "help", str, shown_default="none")


def test_options_resolve_to_their_canonical_values_and_foreign_ones_name_their_methods():
    resolved = resolve_options(get_method("tsb"), {"controller_gain": 1, "bias_sigma": "covering"})
    assert resolved == {"nsr": None, "power": None, "controller_gain": None, "bias_init": "well-informed",
                        "bias_sigma": None, "beta": None, "sde_sample_freq": None}
    assert resolve_options(get_method("gsde"), {"sde_sample_freq": 0})["sde_sample_freq"] == -1
    with pytest.raises(ConfigError, match=r"^controller_gain does not apply to method taas \(only to rrl, tsb\)$"):
        resolve_options(get_method("taas"), {"controller_gain": 2.0})
    with pytest.raises(ConfigError, match="nsr must be a percentage"):
        resolve_options(get_method("taas"), {"nsr": 101})
    with pytest.raises(TaskexpError, match="unknown method option 'gamma'"):
        resolve_options(get_method("ppo"), {"gamma": 0.9})


@pytest.mark.parametrize(("method", "options", "label"), [
    ("ppo", {}, "PPO"),
    ("taas", {"nsr": 50.0, "power": 0.0}, "TAAS, NSR 50 %"),
    ("taas", {"nsr": 99.9, "power": -1.0}, "TAAS, NSR 99.9 %, p = -1"),
    ("rrl", {"controller_gain": 3.0}, "RRL, gain 3"),
    ("tsb", {"bias_init": "shifted", "bias_sigma": "half-extent", "controller_gain": 2.0},
     "TSB, shifted, σ half-extent, gain 2"),
    ("colored", {"beta": 2.0}, "colored noise, β = 2"),
    ("gsde", {}, "gSDE"),
    ("gsde", {"sde_sample_freq": 8}, "gSDE, resampled every 8 steps"),
])
def test_labels_come_from_the_declarations(method, options, label):
    assert get_method(method).describe(options) == label


def test_every_option_is_a_cli_option_of_train_and_sweep_with_its_declared_help(cli, monkeypatch):
    monkeypatch.setenv("COLUMNS", "1000")  # one line per option
    for command in ("train", "sweep"):
        code, out, _ = cli(command, "--help")
        assert code == 0
        for option in OPTIONS.values():
            line = next(line for line in out.splitlines() if f" {option.flag} " in line)
            users = ", ".join(method.name for method in option_users(option.name))
            assert f"{users}: {option.help};" in line, (command, line)
    code, out, _ = cli("sweep", "--help")
    assert "taas: Null Space Reduction in percent; a list or range, default 0,50,90,99.9,100." in out


def test_a_sweep_reads_lists_and_ranges_and_takes_the_sweep_default_only_for_methods_that_use_it():
    texts = {"nsr": None, "bias_init": "shifted, wide", "beta": "0..2:1"}
    values = sweep_option_values(texts, [get_method("taas"), get_method("tsb")])
    assert values["nsr"] == [0.0, 50.0, 90.0, 99.9, 100.0] and values["bias_init"] == ["shifted", "wide"]
    assert values["beta"] == [0.0, 1.0, 2.0] and values["power"] is None
    assert sweep_option_values({}, [get_method("ppo")])["nsr"] is None
    with pytest.raises(ConfigError, match="sde_sample_freq has a malformed value list"):
        sweep_option_values({"sde_sample_freq": "1,x"}, [get_method("gsde")])


def test_train_passes_each_option_as_its_kind(cli, tmp_path):
    code, _, err = cli("train", "--method", "gsde", "--sde-sample-freq", "2.5", "--steps", "10",
                       "--db", str(tmp_path / "x.sqlite"))
    assert code == 2 and "--sde-sample-freq" in err and not (tmp_path / "x.sqlite").exists()
    code, _, err = cli("train", "--method", "tsb", "--bias-sigma", "narrow", "--steps", "10",
                       "--db", str(tmp_path / "x.sqlite"))
    assert code == 2 and err.startswith("error: --bias-sigma must be one of covering, half-extent"), err
