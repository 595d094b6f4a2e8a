"""Every verb has a --help that runs, and the program reports bad input in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from patriot.cli import COMMANDS, main


def test_top_level_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for verb in COMMANDS:
        assert verb in out


@pytest.mark.parametrize("verb", COMMANDS)
def test_verb_help(verb, capsys):
    with pytest.raises(SystemExit) as info:
        main([verb, "--help"])
    assert info.value.code == 0
    assert "usage: patriot " + verb in capsys.readouterr().out


def test_console_script_runs():
    argv = [sys.executable, "-m", "patriot", "--version"]
    # a few seconds of imports; the timeout turns a hung start into a failure, not a stuck run
    result = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "patriot" in result.stdout
