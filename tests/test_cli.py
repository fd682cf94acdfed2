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


def test_bad_threads_or_workers_one_line(capsys):
    assert main(["paper", "--threads", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--threads must be >= 1, got 0" in err
    assert main(["run", "examples/stage.toml", "--workers", "2", "--threads", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "with --workers 2 each worker runs one kernel thread" in err
    assert main(["run", "examples/stage.toml", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--workers must be >= 1, got 0" in err


def test_check_of_a_study_checks_the_loop_as_it_runs(tmp_path, capsys):
    """``clegg check STUDY.toml`` checks the study's sampled loop: at fs = 400 Hz the stage's sampled
    base-linear loop is unstable (max |z| = 1.753), so the continuous-time certificate alone is not enough."""
    slow = tmp_path / "slow.toml"
    slow.write_text(open("examples/stage.toml").read().replace("fs = 10000.0", "fs = 400.0")
                    .replace("freqs_hz = [1.0, 1000.0, 40]", "freqs_hz = [1.0, 150.0, 10]"))
    assert main(["check", str(slow)]) == 1
    cap = capsys.readouterr()
    assert "H_beta: not certified" in cap.out and "fs = 400 Hz (delay 0): UNSTABLE" in cap.out
    assert cap.err == f"clegg: failed: {slow} is unstable: its sampled base-linear loop\n"
    assert main(["check", "examples/stage.toml"]) == 0
    out = capsys.readouterr().out
    assert "H_beta: certified" in out and "fs = 10000 Hz (delay 0): stable" in out
