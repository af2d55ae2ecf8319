"""The simulation's commands end to end, in seconds."""

import json

import pytest

from sadem.cli import main


def test_check_physics_json_has_the_documented_shape(capsys):
    assert main(["check-physics", "--seeds", "1", "--json"]) == 0
    rates = json.loads(capsys.readouterr().out)
    assert set(rates) == {"rigid", "soft"}
    for row in rates.values():
        assert set(row) == {"poke", "flip"}
        assert all(0.0 <= r <= 1.0 for r in row.values())


def test_check_physics_table(capsys):
    assert main(["check-physics", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    assert "rigid" in out and "soft" in out and "poke" in out


def test_check_physics_takes_objects_layout_and_soft_model(capsys):
    argv = ["check-physics", "--seeds", "1", "--objects", "can", "--layout", "random"]
    assert main([*argv, "--soft-model", "contact", "--json"]) == 0
    assert set(json.loads(capsys.readouterr().out)) == {"rigid", "soft"}


def test_check_physics_prints_a_table_per_object_when_there_are_several(capsys, monkeypatch):
    import sadem.evaluation.physics_check as physics_check

    cell = {"rigid": {"poke": 1.0, "flip": 0.5}, "soft": {"poke": 0.0, "flip": 0.25}}
    calls = []

    def fake(seeds, progress, objects, layout, soft_model):
        calls.append((seeds, objects, layout, soft_model))
        return {**cell, "objects": {"box": cell, "tall_can": cell}}

    monkeypatch.setattr(physics_check, "check_physics", fake)
    assert main(["check-physics", "--seeds", "3", "--objects", "train"]) == 0
    assert calls == [(3, "train", "fixed", "contact")]
    lines = capsys.readouterr().out.splitlines()
    assert lines[-3].split() == "object rigid poke rigid flip soft poke soft flip".split()
    assert lines[-1].split() == ["tall_can", "1.00", "0.50", "0.00", "0.25"]


@pytest.mark.parametrize(
    "flag, value", [("--soft-model", "foam"), ("--layout", "tilted"), ("--objects", "rocks")]
)
def test_check_physics_names_a_bad_value(flag, value, capsys):
    assert main(["check-physics", "--seeds", "1", flag, value]) == 2
    assert f"{value!r}" in capsys.readouterr().err


def test_bench_env_takes_a_soft_model(capsys):
    argv = ["bench", "env", "--steps", "5", "--resets", "2", "--repeats", "1"]
    assert main([*argv, "--soft-model", "both", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["env_steps_per_s"] > 0


def test_bench_env_json_keys(capsys):
    assert main(["bench", "env", "--steps", "10", "--resets", "5", "--repeats", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert set(figures) == {"env_steps_per_s", "overhead_vs_physics", "resets_per_s"}
    assert figures["overhead_vs_physics"] >= 1.0
    assert figures["env_steps_per_s"] > 0 and figures["resets_per_s"] > 0


def test_bad_seed_count_is_a_clean_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["check-physics", "--seeds", "0"])
    assert exc.value.code == 2
    assert "--seeds: expected a positive integer, got '0'" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["check-physics", "--seeds", "x"], ["bench", "nothing"]])
def test_bad_arguments_exit_with_usage(argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2


def test_check_physics_takes_overrides_of_the_world(capsys):
    argv = ["check-physics", "--seeds", "1", "--soft-model", "contact", "--json"]
    argv += ["--set", "scene.finger_friction=0.5", "--set", "primitive.relative_strides=true"]
    argv += ["--k-range", "100", "1000", "--bands", "2", "--forces"]
    assert main(argv) == 0
    rates = json.loads(capsys.readouterr().out)
    assert set(rates) == {"rigid", "soft", "peak_force", "bands"}


@pytest.mark.parametrize(
    "item, match",
    [
        ("finger_friction=1", "scene.NAME=VALUE or primitive.NAME=VALUE"),
        ("scene.finger_friction", "scene.NAME=VALUE or primitive.NAME=VALUE"),
        ("scene.fingers=1", "SceneConfig has no field 'fingers'"),
        ("scene.finger_friction=high", "cannot read 'high' as float"),
        ("primitive.relative_strides=maybe", "cannot read 'maybe' as bool"),
    ],
)
def test_check_physics_refuses_a_bad_override_by_name(item, match, capsys):
    assert main(["check-physics", "--seeds", "1", "--set", item]) != 0
    assert match in capsys.readouterr().err
