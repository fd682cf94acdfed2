
import pytest

import clegg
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


def _first_order_study(tmp_path):
    """The mass study on ``P = 1000/(s + 1)`` with K = 1: a gain crossover near 420 Hz and no phase
    crossover (a first-order plant and a CgLp-PID stay above -180 deg)."""
    text = (open("examples/mass.toml").read().replace("den = [1.0, 0.0, 0.0]", "den = [1.0, 1.0]")
            .replace("num = [1.0]", "num = [1000.0]").replace("K = 6.0954e5", "K = 1.0").replace("tr_k = [0, 2.5, 1.0]",
                                                                                               "tr_k = [0]"))
    path = tmp_path / "first_order.toml"
    path.write_text(text)
    return path


# What `clegg check` / `clegg export` print: each row's needles are in stdout, its absents are not.
PRINT_ROWS = [
    ("check, no phase crossover", lambda p, tmp: ["check", str(p)], 0,
     ["no phase crossover (gain margin infinite)", "H_beta: not certified (LMI infeasible); sampled base-linear loop"],
     ["nan rad/s", "inf dB", "continuous-time certificate"]),
    ("export --k -0", lambda p, tmp: ["export", str(p), "--out", str(tmp / "c"), "--k", "-0"], 0,
     ["time regularization: k = 0 (none)"], ["k = -0"]),
]


@pytest.mark.parametrize("argv, code, needles, absents", [r[1:] for r in PRINT_ROWS], ids=[r[0] for r in PRINT_ROWS])
def test_check_and_export_print_what_is_known(tmp_path, capsys, argv, code, needles, absents):
    path = _first_order_study(tmp_path)
    # the oracle for the first row: the API finds no phase crossover and no continuous certificate
    from clegg.studyfile.study_file import build, load
    loop, _ = build(load(path))
    assert clegg.loop_margins(loop).gms.size == 0
    assert not clegg.hbeta(loop.plant, loop.controller).certified
    assert main(argv(path, tmp_path)) == code
    out = capsys.readouterr().out
    assert all(n in out for n in needles), (needles, out)
    assert not any(a in out for a in absents), (absents, out)
