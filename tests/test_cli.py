import json

import pytest

from clegg.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert "clegg" in capsys.readouterr().out


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "paper" in capsys.readouterr().out


def test_bad_jobs_one_line(capsys):
    assert main(["paper", "--threads", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--threads must be >= 1, got 0" in err
    assert main(["run", "examples/stage.toml", "--workers", "2", "--threads", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "with --workers 2 each worker runs one kernel thread" in err
    assert main(["run", "examples/stage.toml", "--jobs", "2", "--workers", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--jobs is deprecated" in err
    assert main(["paper", "--jobs", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--jobs" in err
