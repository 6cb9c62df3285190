"""Every numeric flag is checked as itself, before anything is derived from it.

For each built-in scene and each of its numeric flags (enumerated from its parser, so that
a new flag is covered without a line here), 0, a negative number, nan, inf and a
non-number are given on the command line: a value the flag's declared validity refuses
(:mod:`hpm_rs.flags`) ends in exit 2, one ``hpm-rs: error:`` line naming the flag, no
traceback and no folder; a value it accepts (0 for ``--t-end``, ``--core-radius`` …) is not
refused there. The same holds for the flags of ``stress``, ``resume``, ``sweep`` and a scene
file's run, for values set by a script or a sweep, and for a run its scene refuses at
set-up (no folder left behind, a user's folder kept as it was).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from hpm_rs import RunFailed, cli, flags, run_scene, scenes
from hpm_rs.cli.run import scene_parser
from hpm_rs.cli.stress import _parser as stress_parser

VALUES = ("0", "-1", "nan", "inf", "abc")


def _numeric(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The parser's flags that take a number: a :class:`~hpm_rs.flags.Number`, or numeric
    choices (``--dim``)."""
    found = []
    for action in parser._actions:
        if not action.option_strings or action.nargs == 0:
            continue
        choices = action.choices or ()
        if isinstance(action.type, flags.Number) or (
            choices and all(isinstance(c, (int, float)) for c in choices)
        ):
            found.append(action)
    return found


def _accepts(action: argparse.Action, text: str) -> bool:
    if isinstance(action.type, flags.Number):
        value = action.type.parse(text)
        return value is not None and action.type.accepts(value)
    try:
        return int(text) in (action.choices or ())
    except ValueError:
        return False


def _cases(
    make: Callable[[scenes.SceneSpec], argparse.ArgumentParser],
) -> list[tuple[str, str, str]]:
    out = []
    for name in sorted(scenes.SCENES):
        parser = make(scenes.SCENES[name])
        out += [(name, a.option_strings[0], v) for a in _numeric(parser) for v in VALUES]
    return out


RUN_CASES = _cases(scene_parser)


def _refused(capsys: pytest.CaptureFixture[str], argv: list[str], flag: str, out: Path) -> None:
    """``argv`` exits 2 with one error line naming ``flag``, no traceback, no ``out``."""
    code = cli.main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, (argv, captured.err)
    assert len(lines) == 1 and lines[0].startswith("hpm-rs: error:"), lines
    assert flag in lines[0], lines[0]
    assert "Traceback" not in captured.out + captured.err
    assert not out.exists()


def test_every_numeric_flag_declares_its_validity() -> None:
    # A flag of plain int or float (without choices) would be checked by nothing: each
    # built-in scene's flags, and those of stress, take a Number.
    for spec in scenes.SCENES.values():
        for parser in (scene_parser(spec), stress_parser("hpm-rs stress", spec)):
            plain = [
                a.option_strings[0]
                for a in parser._actions
                if a.type in (int, float) and not a.choices
            ]
            assert plain == [], (spec.name, plain)
    # The enumeration sees the flags it must (a vacuous list would pass everything).
    flags_of = {(s, f) for s, f, _ in RUN_CASES}
    for name, flag in [
        ("standing-wave", "--dx"),
        ("standing-wave", "--dt"),
        ("standing-wave", "--amplitude"),
        ("standing-wave", "--core-radius"),
        ("dam-break", "--tank-ratio"),
        ("colliding-rings", "--gap"),
        ("spinning-plate", "--dim"),
        ("incompressible-block", "--stretch"),
    ]:
        assert (name, flag) in flags_of
    assert len(flags_of) >= 80  # 85 numeric flags over the six scenes


@pytest.mark.parametrize(("scene", "flag", "value"), RUN_CASES)
def test_a_bad_value_is_refused_by_its_flag_and_a_valid_one_is_not(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], scene: str, flag: str, value: str
) -> None:
    spec = scenes.SCENES[scene]
    parser = scene_parser(spec)
    action = next(a for a in parser._actions if flag in a.option_strings)
    out = tmp_path / "out"
    if not _accepts(action, value):
        _refused(capsys, ["run", scene, f"{flag}={value}", "--quiet", "--out", str(out)], flag, out)
        return
    # Documented valid (0 for an end time or "off", a signed amplitude): it passes the
    # flag's check and everything derived from it is computed.
    params = spec.run_parameters(parser.parse_args([f"{flag}={value}"]))
    assert params["dt"] > 0.0
    if action.dest in params:
        assert params[action.dest] == float(value)


# Which of the five values each kind of flag takes: the declarations are what the rest
# of this file trusts, so they are pinned here.
@pytest.mark.parametrize(
    ("scene", "flag", "valid"),
    [
        ("standing-wave", "--dx", set()),
        ("standing-wave", "--dt", set()),
        ("standing-wave", "--t-end", {"0"}),
        ("standing-wave", "--amplitude", {"0", "-1"}),
        ("standing-wave", "--core-radius", {"0"}),
        ("standing-wave", "--core-pressure", {"0"}),
        ("standing-wave", "--skin", set()),
        ("standing-wave", "--threads", {"0"}),
        ("standing-wave", "--slab-layers", set()),
        ("standing-wave", "--relax-time", {"0"}),
        ("dam-break", "--output-every", {"0"}),
        ("dam-break", "--tank-ratio", set()),
        ("oscillating-plate", "--v-f", {"0", "-1"}),
        ("colliding-rings", "--speed", set()),
        ("colliding-rings", "--gap", {"0"}),
        ("spinning-plate", "--hourglass", {"0"}),
        ("spinning-plate", "--dim", set()),
    ],
)
def test_what_each_kind_of_flag_accepts(scene: str, flag: str, valid: set[str]) -> None:
    action = next(
        a for a in scene_parser(scenes.SCENES[scene])._actions if flag in a.option_strings
    )
    assert {v for v in VALUES if _accepts(action, v)} == valid


OTHER_CASES = [
    (["stress", "standing-wave", "--dx", "0"], "--dx"),
    (["stress", "standing-wave", "--dt", "nan"], "--dt"),
    (["stress", "spinning-plate", "--reverse-steps", "0"], "--reverse-steps"),
    (["stress", "standing-wave", "--long-t", "inf"], "--long-t"),
    (["stress", "standing-wave", "--probe-t", "-1"], "--probe-t"),
    (["stress", "standing-wave", "--energy-threshold", "abc"], "--energy-threshold"),
    (["stress", "standing-wave", "--threads", "-1"], "--threads"),
    (["resume", "OUT", "--t-end", "nan"], "--t-end"),
    (["resume", "OUT", "--threads", "abc"], "--threads"),
    (["resume", "OUT", "--checkpoint-every", "-1"], "--checkpoint-every"),
    (["sweep", "standing-wave", "--param", "dx=0.1", "--workers", "-1"], "--workers"),
    (
        ["sweep", "standing-wave", "--param", "dx=0.1", "--threads-per-run", "-1"],
        "--threads-per-run",
    ),
    (
        ["sweep", "standing-wave", "--param", "dx=0.1", "--connect-timeout", "0"],
        "--connect-timeout",
    ),
    (["sweep", "standing-wave", "--param", "dx=0,0.1"], "--dx"),
    (["sweep", "dam-break", "--param", "dt=1e-3,-1e-3"], "--dt"),
    (["run", "scene.toml", "--threads", "-2"], "--threads"),
]


@pytest.mark.parametrize(("argv", "flag"), OTHER_CASES)
def test_the_other_commands_check_their_flags_alike(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str
) -> None:
    out = tmp_path / "out"
    argv = [str(out) if a == "OUT" else a for a in argv]
    if argv[0] in ("stress", "sweep", "run"):
        argv += ["--out", str(out)]
    _refused(capsys, argv, flag, out)


def test_values_set_by_a_script_or_a_scene_file_are_checked_as_the_flags_are(
    tmp_path: Path,
) -> None:
    with pytest.raises(ValueError, match="--dx must be a positive"):
        run_scene("standing-wave", tmp_path / "a", dx=0.0)
    with pytest.raises(ValueError, match="--dt must be a positive"):
        run_scene("standing-wave", tmp_path / "b", dt=float("nan"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    text = scenes.scene_toml("dam-break").replace("\ndx = 0.01", "\ndx = -0.01")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(scenes.SceneFileError, match=r"dx.*must be a positive"):
        scenes.load_scene(path)


def test_a_run_its_scene_refuses_at_set_up_leaves_nothing_behind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Each flag is valid alone; together the 3D slab (8 layers, given) is thinner than
    # the interaction radius, which the core refuses while the scene is built (after the
    # folder is made).
    argv = ["run", "standing-wave", "--dim", "3", "--dx", "0.1", "--slab-layers", "8"]
    argv += ["--quiet", "--out"]
    out = tmp_path / "made" / "here"
    assert cli.main([*argv, str(out)]) == 2
    assert "interaction radius" in capsys.readouterr().err
    assert not (tmp_path / "made").exists()  # the parents it made too
    # A folder that was there is the user's: it stays, as it was.
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    assert cli.main([*argv, str(mine)]) == 2
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    # A script is told why.
    with pytest.raises(RunFailed, match="interaction radius") as info:
        run_scene("standing-wave", tmp_path / "script", dim=3, dx=0.1, slab_layers=8)
    assert info.value.code == 2 and "interaction radius" in info.value.summary["error"]
    assert not (tmp_path / "script").exists()


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--dx", "0"], "--dx"),
        (["--dx", "nan"], "--dx"),
        (["--dt", "0"], "--dt"),
        (["--amplitude", "nan"], "--amplitude"),
    ],
)
def test_the_installed_command_refuses_bad_flags_in_one_line(
    tmp_path: Path, argv: list[str], flag: str
) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "hpm_rs", "run", "standing-wave", *argv, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"hpm-rs: error: {flag} must be"), lines
    assert "Traceback" not in proc.stdout + proc.stderr
    assert not out.exists()
