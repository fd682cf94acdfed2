"""The choice of kernel (``clegg.simulation.paths``): a loop whose unrolled kernels are not
compiled runs on the generic kernel, with the same numbers, and says so; a run long enough to
pay for the compile compiles them; the lane kernel only where it pays."""
from __future__ import annotations

import logging

import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.simulation import batch, compile_notice, metrics, paths


@pytest.fixture
def fresh(monkeypatch):
    """A process that has compiled nothing and whose disk cache holds the generic kernel only
    (``paths.is_ready``), with the kernels actually run recorded as ``(path, n loops)``."""
    for name, value in (("_ready", set()), ("_on_disk", {}), ("_steps", {}), ("_compiled", []),
                        ("_policy", ["auto"])):
        monkeypatch.setattr(paths, name, value)
    monkeypatch.setattr(compile_notice, "_checked", set())
    monkeypatch.setattr(paths, "is_ready", lambda key, dispatcher, args: key[0] == paths.GENERIC or key in paths._ready)
    ran = []
    real = batch.call_rebuilding

    def spy(fn, dispatchers, *args):
        if fn is batch.scalar.run_batch:
            ran.append((paths.GENERIC if isinstance(args[-1], np.ndarray) else paths.UNROLLED, args[9].size))
        else:
            ran.append((paths.LANES, args[7].size))
        return real(fn, dispatchers, *args)
    monkeypatch.setattr(batch, "call_rebuilding", spy)
    return ran


def mass_loop(**kw):
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3, **kw)


def traces(res):
    return res.y, res.y_meas, res.u, res.reset_times


def test_an_uncompiled_order_runs_the_generic_kernel_with_the_same_numbers(fresh, caplog):
    loop = mass_loop(sensor=clegg.Sensor(clegg.Quantizer(q=1e-7)))
    t = np.arange(3000) / loop.fs
    r = 30e-6 * np.sin(2 * np.pi * 40 * t)
    with caplog.at_level(logging.INFO, logger="clegg.simulation"):
        auto = clegg.simulate(loop, t, r)
    assert fresh == [(paths.GENERIC, 1)]
    brk = paths.compile_steps(paths.UNROLLED, 2, 4) / (paths.GENERIC_COST - 1)
    assert [r.getMessage() for r in caplog.records] == [
        "running the generic simulation kernel for a 2-state plant and a 4-state controller: its unrolled kernel "
        f"runs {paths.GENERIC_COST:.1f}x faster per step but is not compiled; worth it from ~{brk:.2g} loop-steps "
        f"(clegg.simulation.compile_kernels(loop) compiles it, ~{compile_notice.estimate_s(2, 4):.0f} s)"]
    fresh.clear()
    old = clegg.simulation.kernel_policy("fast")
    try:
        fast = clegg.simulate(loop, t, r)
    finally:
        clegg.simulation.kernel_policy(old)
    assert fresh == [(paths.UNROLLED, 1)]
    assert auto.n_resets > 10
    for a, b in zip(traces(auto), traces(fast)):   # the same arithmetic in the same order: bit for bit
        np.testing.assert_array_equal(a, b)


def test_runs_that_pay_for_the_compile_compile_the_unrolled_kernel(fresh, monkeypatch, caplog):
    """Rent or buy: short runs stay on the generic kernel until the loop-steps run on it in this
    process (with the next run's) would have paid for the compile; then one notice, the unrolled
    kernel, the same numbers."""
    # a compile of the unrolled 2 + 4-state kernel worth 5,000 generic-minus-unrolled loop-steps
    rate = 5000 * (paths.GENERIC_COST - 1) / compile_notice.estimate_s(2, 4)
    monkeypatch.setattr(paths, "UNROLLED_STEPS_PER_S", rate)
    brk = paths.compile_steps(paths.UNROLLED, 2, 4) / (paths.GENERIC_COST - 1)
    assert 4000 < brk < 6000
    loop = mass_loop()
    t = np.arange(2000) / loop.fs
    r = 30e-6 * np.sin(2 * np.pi * 40 * t)
    with caplog.at_level(logging.INFO, logger="clegg.simulation"):
        runs = [clegg.simulate(loop, t, r) for _ in range(4)]
    assert [p for p, _ in fresh] == [paths.GENERIC, paths.GENERIC, paths.UNROLLED, paths.UNROLLED]
    compiling = [r.getMessage() for r in caplog.records if r.getMessage().startswith("compiling")]
    assert compiling == ["compiling the simulation kernel for a 2-state plant and a 4-state controller, once "
                         f"(~{compile_notice.estimate_s(2, 4):.0f} s): the run's ~6e+03 loop-steps pay for it"]
    for res in runs[1:]:
        for a, b in zip(traces(runs[0]), traces(res)):
            np.testing.assert_array_equal(a, b)


def test_a_small_sweep_skips_an_uncompiled_lane_kernel(fresh):
    """Many points (lane-eligible) but little work: the generic scalar kernel, not a lane compile;
    the forced lane kernel gives the same S_sigma bit for bit."""
    loop = mass_loop(sensor=clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    pts = [metrics.SigmaPoint(loop, float(f), 1e-3) for f in np.geomspace(100, 800, 8)]
    auto = metrics.s_sigma_points(pts, threads=2)
    assert {p for p, _ in fresh} == {paths.GENERIC} and max(n for _, n in fresh) == 8
    fresh.clear()
    forced = metrics.s_sigma_points(pts, threads=2, lanes=True)
    assert paths.LANES in {p for p, _ in fresh}
    assert auto["converged"].all()
    for k in auto:
        if isinstance(auto[k], np.ndarray):
            np.testing.assert_array_equal(auto[k], forced[k], err_msg=k)


def test_choose_weighs_the_compile_against_the_work():
    """The rule by itself: least compile + steps x cost per step, in unrolled loop-steps."""
    c_u = paths.compile_steps(paths.UNROLLED, 6, 5)
    assert c_u == compile_notice.estimate_s(6, 5) * paths.UNROLLED_STEPS_PER_S
    brk = c_u / (paths.GENERIC_COST - 1)
    cands = {paths.GENERIC: True, paths.UNROLLED: False}
    assert paths.choose(cands, 6, 5, int(0.9 * brk))[0] == paths.GENERIC
    best, why = paths.choose(cands, 6, 5, int(1.1 * brk))
    assert best == paths.UNROLLED and why.endswith("loop-steps pay for it")
    assert paths.choose({paths.GENERIC: True, paths.UNROLLED: True}, 6, 5, 1) == (paths.UNROLLED, "")
    # the generic kernel itself not compiled either: it is still the cheaper first compile here
    assert paths.choose({paths.GENERIC: False, paths.UNROLLED: False}, 6, 5, 1) == (
        paths.GENERIC, "once for every plant and controller order")
    # lanes: compiled only when their saving per step pays for their (longer) compile
    c_l = paths.compile_steps(paths.LANES, 6, 5)
    assert c_l == pytest.approx(compile_notice.LANES_FACTOR * c_u, rel=1e-12)
    if paths.lanes_cost() < 1:
        lane_brk = c_l / (1 - paths.lanes_cost())
        lc = {paths.UNROLLED: True, paths.LANES: False}
        assert paths.choose(lc, 6, 5, int(0.9 * lane_brk))[0] == paths.UNROLLED
        assert paths.choose(lc, 6, 5, int(1.1 * lane_brk))[0] == paths.LANES
    old = paths.kernel_policy("fast")
    try:
        assert paths.choose(cands, 6, 5, 1)[0] == paths.UNROLLED
    finally:
        paths.kernel_policy(old)


def test_compile_kernels_reports_what_it_compiled(fresh):
    loop = mass_loop()
    assert clegg.simulation.compile_kernels(loop, lanes=False) == [
        "the simulation kernel for a 2-state plant and a 4-state controller"]
    assert clegg.simulation.compile_kernels(loop, lanes=False) == []      # once
    assert fresh == [(paths.UNROLLED, 1)] * 2


def test_bad_arguments_are_refused():
    with pytest.raises(TypeError, match="loop must be a clegg.Loop"):
        clegg.simulation.compile_kernels("loop")
    with pytest.raises(TypeError, match="lanes"):
        clegg.simulation.compile_kernels(mass_loop(), lanes="yes")
    with pytest.raises(ValueError, match="policy must be one of"):
        clegg.simulation.kernel_policy("fastest")
    with pytest.raises(TypeError, match="generic"):
        batch.simulate_traces(batch.loop_arrays(mass_loop()), np.zeros(10), generic="yes")


def test_the_notice_names_the_generic_kernel_when_it_compiles():
    text = compile_notice.message(6, 5, "scalar", "generic", "once for every plant and controller order")
    assert text == (f"compiling the generic simulation kernel, once for every plant and controller order "
                    f"(~{compile_notice.GENERIC_COMPILE_S:.0f} s), for a 6-state plant and a 5-state controller: "
                    f"their unrolled kernel (~{compile_notice.estimate_s(6, 5):.0f} s to compile) is not compiled; "
                    "clegg.simulation.compile_kernels(loop) compiles it")
