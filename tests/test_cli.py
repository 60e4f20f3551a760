"""The command line: every DESIGN.md subcommand is there and documents itself."""
import subprocess
import sys

import pytest

from discoforcing.cli import build_parser, main

SUBCOMMANDS = ["studio", "generate", "train", "eval", "bench", "data", "robot", "music"]


def test_every_subcommand_is_registered():
    choices = build_parser()._subparsers._group_actions[0].choices
    assert set(SUBCOMMANDS) <= set(choices)


@pytest.mark.parametrize("cmd", SUBCOMMANDS)
def test_subcommand_help(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "discoforcing", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "generate" in out.stdout


def test_bad_input_is_one_clear_line(tmp_path, capsys):
    rc = main(["generate", "--music", str(tmp_path / "missing.wav"), "--seconds", "2", "--out", str(tmp_path / "o.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and "missing.wav" in err and "Traceback" not in err
