"""One API shape. The analyses of a loop take ``(plant, controller, ...)`` or ``(loop, ...)``; the
order of earlier releases, ``(controller, plant, ...)``, still gives the same numbers, with a
DeprecationWarning. Parallelism has one meaning everywhere: ``threads`` (kernel threads in this
process), ``workers`` (processes), ``executor``; the old ``jobs`` (threads in one place, processes
in another) is deprecated, with its old meaning kept."""
import warnings

import numpy as np
import pytest

import clegg
from clegg import systems

P, C = systems.stage_plant(), systems.stage_controller()
LOOP = clegg.Loop(P, C, 10e3)
W = np.geomspace(10.0, 1e5, 50)
F = [150.0, 1200.0]

# name -> (call with (plant, controller), call with a Loop, the same with the old order, the result's numbers)
CASES = {
    "open_loop": (lambda: clegg.open_loop(P, C, W), lambda: clegg.open_loop(LOOP, W),
                  lambda: clegg.open_loop(C, P, W), lambda r: r),
    "loop_grid": (lambda: clegg.loop_grid(P, C), lambda: clegg.loop_grid(LOOP), lambda: clegg.loop_grid(C, P),
                  lambda r: r),
    "loop_margins": (lambda: clegg.loop_margins(P, C), lambda: clegg.loop_margins(LOOP),
                     lambda: clegg.loop_margins(C, P), lambda r: [r.wc, r.pm_deg, r.gm, r.ms]),
    "closed_loop_matrix": (lambda: clegg.closed_loop_matrix(P, C), lambda: clegg.closed_loop_matrix(LOOP),
                           lambda: clegg.closed_loop_matrix(C, P), lambda r: r[0]),
    "theta_n_test": (lambda: clegg.theta_n_test(P, C, W), lambda: clegg.theta_n_test(LOOP, W),
                     lambda: clegg.theta_n_test(C, P, W), lambda r: [r.spread_deg]),
    "closed_loop_hosidf": (lambda: clegg.closed_loop_hosidf(P, C, F, 9), lambda: clegg.closed_loop_hosidf(LOOP, F, 9),
                           lambda: clegg.closed_loop_hosidf(C, P, F, 9), lambda r: r.s_inf),
    "hbeta": (lambda: clegg.hbeta(P, C), None, lambda: clegg.hbeta(C, P), lambda r: [r.verdict == "certified"]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_plant_first_loop_and_deprecated_order_agree(name):
    new, with_loop, old, numbers = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the new shapes never warn
        ref = np.asarray(numbers(new()), complex)
        if with_loop is not None:
            np.testing.assert_array_equal(np.asarray(numbers(with_loop()), complex), ref)
    with pytest.warns(DeprecationWarning, match=rf"{name}\(controller, plant\) is deprecated: the plant goes first"):
        got = old()
    np.testing.assert_array_equal(np.asarray(numbers(got), complex), ref)  # same arithmetic: bit for bit


@pytest.mark.parametrize("name", ["loop_margins", "hbeta", "theta_n_test", "open_loop"])
def test_deprecated_order_with_the_plant_by_keyword(name):
    # f(controller, plant=...) was a valid call of the earlier signatures (controller, plant, ...):
    # the same numbers bit for bit, one DeprecationWarning at the caller's line
    new, _, _, numbers = CASES[name]
    omega = {"omega": W} if name in ("theta_n_test", "open_loop") else {}
    with pytest.warns(DeprecationWarning, match=rf"{name}\(controller, plant\) is deprecated") as ws:
        got = getattr(clegg, name)(C, plant=P, **omega)
    assert [w.filename for w in ws] == [__file__]
    np.testing.assert_array_equal(np.asarray(numbers(got), complex), np.asarray(numbers(new()), complex))


def test_loop_margins_of_a_loop_records_its_hold():
    tr = clegg.Loop(P, C, 10e3, time_regularization=clegg.TimeRegularization(1e-3))
    assert clegg.loop_margins(tr).w_df_max == pytest.approx(np.pi / 1e-3)
    assert clegg.loop_margins(tr).wc == clegg.loop_margins(P, C).wc
    assert clegg.loop_margins(LOOP).w_df_max == np.inf


def test_hbeta_of_a_loop_adds_the_sampled_check():
    assert clegg.hbeta(LOOP).sampled is not None
    assert clegg.hbeta(P, C).sampled is None


@pytest.mark.parametrize("call, match", [
    (lambda: clegg.loop_margins(C), r"loop_margins: plant is required: .* got only a ResetController"),
    (lambda: clegg.loop_margins(P), r"loop_margins: controller is required: .* got only TransferFunction"),
    (lambda: clegg.hbeta(LOOP, P), r"hbeta: plant and controller must not be given with a clegg.Loop"),
    (lambda: clegg.loop_margins(LOOP, C), r"plant and controller must not be given .* ResetController beside it"),
    (lambda: clegg.loop_margins(P, LOOP), r"a clegg.Loop goes first, alone"),
    (lambda: clegg.theta_n_test(LOOP, W, W),
     r"theta_n_test\(loop, \.\.\.\) takes the arguments after the controller, theta_n_test\(loop, omega=None\): "
     r"too many positional"),
    # an argument after the loop given twice, or a keyword-only one by position: no word of plant or controller
    (lambda: clegg.loop_margins(LOOP, W, omega=W),
     r"^loop_margins: loop_margins\(loop, \.\.\.\) .*loop_margins\(loop, omega=None, rho=None\): multiple values for argument 'omega'$"),
    (lambda: clegg.hbeta(LOOP, "SCS"), r"^hbeta: hbeta\(loop, \.\.\.\) .*hbeta\(loop, \*, solver=.*too many positional"),
    (lambda: clegg.loop_margins(LOOP, W, plant=P), r"must not be given with a clegg.Loop .*, got a keyword beside it"),
    (lambda: clegg.open_loop(LOOP), r"open_loop: omega \(rad/s\) is required"),
    (lambda: clegg.closed_loop_hosidf(P, C), r"closed_loop_hosidf: freqs_hz \(Hz\) is required"),
])
def test_wrong_shapes_say_what_is_expected(call, match):
    with pytest.raises(TypeError, match=match):
        call()


def test_deprecated_jobs_keeps_its_old_meaning(monkeypatch):
    from clegg import executors
    from clegg.metrics import pseudo_sensitivity
    f = [20.0, 200.0]
    with pytest.warns(DeprecationWarning, match=r"pseudo_sensitivity: jobs= is deprecated: use threads="):
        old = pseudo_sensitivity(LOOP, f, 30e-6, jobs=2)
    assert old.s_meas.tolist() == pseudo_sensitivity(LOOP, f, 30e-6, threads=2).s_meas.tolist()
    # sweep, monte_carlo, tune_time_regularization: jobs=1 was one thread here, jobs=N > 1 N processes
    for jobs, want in ((1, (1, None, None)), (3, (None, 3, None))):
        with pytest.warns(DeprecationWarning, match=r"sweep: jobs= is deprecated: use threads= .* or workers="):
            assert executors.parallelism("sweep", jobs=jobs) == want
    seen = {}
    real = executors.run_stored
    monkeypatch.setattr("clegg.sweeps.run_stored", lambda *a, **k: seen.update(k) or real(*a, **k))
    with pytest.warns(DeprecationWarning):
        clegg.sweep(LOOP, {"k": [0.0]}, f, 30e-6, progress=False, jobs=1)
    assert (seen["threads"], seen["workers"]) == (1, None)


@pytest.mark.parametrize("call", [
    lambda: clegg.sweep(LOOP, {"k": [0.0]}, [150.0], 30e-6, jobs=1, threads=1),
    lambda: clegg.monte_carlo(LOOP, clegg.Uncertainty(gain=clegg.Distribution.uniform(0.9, 1.1)), [150.0], 30e-6,
                              n=2, jobs=1, threads=1),
    lambda: clegg.tune_time_regularization(LOOP, [1.0], [150.0], 30e-6, jobs=1, threads=1),
    lambda: clegg.pseudo_sensitivity(LOOP, [150.0], 30e-6, jobs=1, threads=1),
], ids=["sweep", "monte_carlo", "tune_time_regularization", "pseudo_sensitivity"])
def test_deprecated_jobs_warns_at_the_callers_line(call):
    # the warning names the user's line, not clegg's (Python shows a DeprecationWarning by default
    # only when it is attributed to __main__); jobs with threads is refused right after it, before any work
    with pytest.warns(DeprecationWarning, match="jobs= is deprecated") as ws, \
            pytest.raises(ValueError, match="not both"):
        call()
    assert [w.filename for w in ws] == [__file__]


@pytest.mark.parametrize("module, call", [
    ("sweeps", lambda **kw: clegg.sweep(LOOP, {"k": [0.0]}, [150.0], 30e-6, progress=False, **kw)),
    ("robustness", lambda **kw: clegg.monte_carlo(LOOP, clegg.Uncertainty(gain=clegg.Distribution.fixed(1.0)),
                                                  [150.0], 30e-6, n=2, progress=False, **kw)),
], ids=["sweep", "monte_carlo"])
def test_workers_never_run_more_than_one_kernel_thread_each(module, call, monkeypatch):
    # one chunk to do (one setting, two samples of one chunk) or workers=1 runs in this process,
    # and then with one kernel thread, as a worker would (it was all cores)
    import importlib
    mod = importlib.import_module(f"clegg.{module}")
    seen, real = [], mod.s_sigma_points
    monkeypatch.setattr(mod, "s_sigma_points", lambda *a, **k: seen.append(k["threads"]) or real(*a, **k))
    for kw, want in (({"workers": 2}, 1), ({"workers": 1}, 1), ({"workers": 1, "threads": 2}, 2), ({}, None)):
        seen.clear()
        call(**kw)
        assert seen == [want], kw


def test_executor_with_the_deprecated_jobs_names_jobs():
    from concurrent.futures import ThreadPoolExecutor

    from clegg import executors
    with ThreadPoolExecutor(1) as ex:
        for jobs in (1, 3):  # it named the threads=1 / workers=3 that jobs stands for, which were not given
            with pytest.warns(DeprecationWarning), \
                    pytest.raises(ValueError, match=rf"^sweep: give executor or jobs, not both \(got jobs={jobs} and"):
                executors.parallelism("sweep", executor=ex, jobs=jobs)
        with pytest.raises(ValueError, match=r"^sweep: give executor or threads, not both \(got threads=2 and"):
            executors.parallelism("sweep", executor=ex, threads=2)


def test_cli_jobs_is_deprecated_but_still_runs(tmp_path, capsys):
    from clegg.cli import build_parser, _counts
    paper = build_parser().parse_args(["paper", "--jobs", "2"])
    _counts(paper)
    assert (paper.threads, paper.jobs) == (2, 2)
    run = build_parser().parse_args(["run", "s.toml", "--jobs", "2"])
    _counts(run)
    assert (run.threads, run.workers) == (None, 2)
    one = build_parser().parse_args(["run", "s.toml", "--jobs", "1"])
    _counts(one)
    assert (one.threads, one.workers) == (1, None)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "clegg: warning: --jobs is deprecated: use --threads"
    assert err[1] == "clegg: warning: --jobs is deprecated: use --threads N (kernel threads) or --workers N (processes)"
    assert "--jobs" not in build_parser().format_help()
