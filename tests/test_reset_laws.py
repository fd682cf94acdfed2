"""Reset laws (clegg.reset_law): ZeroCrossing, ResetBand, Hysteresis, SectorReset.

Oracles: today's zero crossing (the parameter-free laws must equal it bit for bit in every mode:
scalar kernel, lanes, generic specialisation, stepper, C); the independent python-control
reference (clegg.simulation.reference, the laws written from their statements); trigger
sequences checked against the rules on paper; the analytic reset instants of a Clegg integrator
driven by a sine in continuous mode; the sampled mode converging to the continuous one as fs grows;
the describing functions under a law against the harmonics of the continuous simulation and a
closed form."""
import dataclasses
import re
import warnings

import control
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.export import build, c99
from clegg.reset_law import LAWS, law_spec, make_law
from clegg.simulation import batch, step
from clegg.simulation import pack as K
from clegg.simulation.pack import Packed, loop_arrays
from clegg.simulation.reference import reference_simulate

ZC, BAND, HYST, SECTOR = step.LAW_ZERO_CROSSING, step.LAW_BAND, step.LAW_HYSTERESIS, step.LAW_SECTOR
Q = 5000e-6 / 2**9  # the paper's mass sensor: 9 bits over 5 mm, 9.77 um
FS = 10e3

try:
    CC = build.find_compiler()
except build.CompilerNotFound:
    CC = None
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler: the exported C cannot be compared")


def mass(law=None, tr=False, noise=False, **kw):
    """The paper's mass loop with its 9-bit quantizer (and TR 5/2 at 150 Hz, sensor noise)."""
    sensor = clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9), clegg.white_noise(Q / 5, seed=7) if noise
                          else None)
    tr_ = clegg.TimeRegularization.from_crossover(150.0, 2.5) if tr else None
    extra = {} if law is None else {"reset_law": law}
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), FS, sensor, tr_, **kw, **extra)


def sine(n=6000, f=10.0, amp=1e-3):
    t = np.arange(n) / FS
    return t, amp * np.sin(2 * np.pi * f * t)


# ----------------------------------------------------------------------------- laws as values

def test_laws_are_frozen_values_with_a_description():
    assert clegg.ResetBand(2e-6) == clegg.ResetBand(2e-6) and clegg.ResetBand(2e-6) != clegg.Hysteresis(2e-6)
    assert clegg.ResetBand(1).delta == 1.0 and isinstance(clegg.ResetBand(1).delta, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        clegg.ResetBand(1e-6).delta = 2e-6
    assert clegg.ZeroCrossing().describe() == {"law": "zero_crossing"}
    assert clegg.ResetBand(1e-6).describe() == {"law": "band", "delta": 1e-6}
    assert clegg.Hysteresis(1e-6).describe() == {"law": "hysteresis", "delta": 1e-6}
    assert clegg.SectorReset().describe() == {"law": "sector", "eps": 0.0}
    assert set(LAWS) == set(step.LAW_CODES)
    for law in (clegg.ZeroCrossing(), clegg.ResetBand(3e-6), clegg.Hysteresis(0.0), clegg.SectorReset(0.25)):
        assert make_law(law_spec(law)) == law


def test_the_default_is_the_zero_crossing_and_the_law_is_in_the_description():
    loop = mass()
    assert loop.reset_law == clegg.ZeroCrossing()
    assert loop.describe()["reset_law"] == {"law": "zero_crossing"}
    # ResetBand(0) and Hysteresis(0) run as the zero crossing but are other settings
    prints = {mass(law).fingerprint() for law in (None, clegg.ResetBand(0.0), clegg.Hysteresis(0.0))}
    assert len(prints) == 3
    assert "reset law" not in repr(loop) and "reset band delta = 2e-06" in repr(mass(clegg.ResetBand(2e-6)))
    assert mass(clegg.ResetBand(2e-6)).with_(fs=20e3).reset_law == clegg.ResetBand(2e-6)


# ----------------------------------------------------------------------------- the rules on paper

def decide(law, delta, vs, ws=None, hold=0):
    """``step.reset_decision`` over a trigger sequence (and R's output ``ws``): the samples that
    reset. Its branch-free twin ``reset_decision_sel`` runs beside it and must agree at every sample."""
    ws = np.zeros(len(vs)) if ws is None else ws
    a = b = (0.0, 0.0)  # (last sign, armed)
    ka = kb = K.NO_RESET_YET
    out = []
    for k, (v, w) in enumerate(zip(vs, ws)):
        ra, *a = step.reset_decision(float(v), float(w), law, delta, *a, k, ka, hold)
        rb, *b = step.reset_decision_sel(float(v), float(w), law, delta, *b, k, kb, hold)
        assert (ra, a) == (rb, b), k
        if ra:
            out.append(k)
            ka = k
        if rb:
            kb = k
    return out


ZC_SEQ = [0, 0, 2, 1, 0, -1, 0, -2, 3, 0, 0, 4]


def test_zero_crossing_rule():
    # a zero sample neither triggers nor replaces the last nonzero sign
    assert decide(ZC, 0.0, ZC_SEQ) == [5, 8]
    assert decide(BAND, 0.0, ZC_SEQ) == [5, 8] == decide(HYST, 0.0, ZC_SEQ)


def test_reset_band_rule():
    """delta = 1.5: a reset where v enters |v| < 1.5 from the side last seen outside it; the edge
    |v| = 1.5 is neither inside nor outside; a jump across the band resets."""
    v = [3, 2, 1, 0.5, 2, 1.5, 1, -3, -1, -2, 0]
    assert decide(BAND, 1.5, v) == [2, 6, 8, 10]
    assert decide(BAND, 1.5, [3, -3, 3]) == [1, 2]
    assert decide(BAND, 1.5, [1, 0.5, -1, 0]) == []          # never outside: never armed
    # inside the hold an entry is skipped, not postponed (hold 2 samples)
    assert decide(BAND, 1.5, [3, 1, 3, 1, 0.5, 3, 1], hold=2) == [1, 6]


def test_hysteresis_suppresses_the_chatter_of_a_quantized_trigger():
    """A quantized trigger chattering between -1 and 1 around its crossings, with real excursions
    to +-2 and +-3: the zero crossing resets at every chatter, Hysteresis(1.5) only at the first
    crossing after |v| > 1.5."""
    v = [3, 1, 0, -1, 0, 1, -1, 1, -2, -1, 1, 2, 0, -1]
    assert decide(ZC, 0.0, v) == [3, 5, 6, 7, 8, 10, 13]
    assert decide(HYST, 1.5, v) == [3, 10, 13]
    # a crossing skipped by the hold does not disarm it (hold 1 sample, delta 2)
    assert decide(HYST, 2.0, [3, -3, 1, -1], hold=1) == [1, 3]
    assert decide(HYST, 5.0, v) == []


def test_sector_rule():
    assert decide(SECTOR, 0.0, [1, 1, -1, -1], [1, -1, -1, 1]) == [1, 3]
    assert decide(SECTOR, 0.5, [1, 1], [-1, -3]) == [0]      # -3 < -0.5 * 9 is false
    assert decide(SECTOR, 0.0, [1, 1], [-1, -3]) == [0, 1]
    assert decide(SECTOR, 0.0, [1, 1, 1], [-1, -1, -1], hold=1) == [0, 2]   # level-triggered: again after the hold


def test_the_stepper_follows_the_rules_through_the_whole_controller():
    """A Clegg integrator (its trigger is e): the samples at which the stepper resets."""
    loop = clegg.Loop(control.tf([1.0], [1.0, 1.0]), clegg.clegg_integrator(), 1e3)
    v = [3, 1, 0, -1, 0, 1, -1, 1, -2, -1, 1, 2, 0, -1]

    def resets(law):
        st = clegg.ControllerStepper(loop.with_(reset_law=law))
        out = []
        for k, e in enumerate(v):
            st.step(float(e))
            if st.state.k_last == k:
                out.append(k)
        return out, st.state

    assert resets(clegg.ZeroCrossing())[0] == [3, 5, 6, 7, 8, 10, 13]
    hy, state = resets(clegg.Hysteresis(1.5))
    assert hy == [3, 10, 13] and state.armed is False and state.last_sign == -1.0
    assert resets(clegg.ResetBand(1.5))[0] == decide(BAND, 1.5, v)


# ----------------------------------------------------------------------------- bit identity of today's law

IDENTITY = [clegg.ZeroCrossing(), clegg.ResetBand(0.0), clegg.Hysteresis(0.0)]


@pytest.mark.parametrize("tr", [False, True], ids=["no-tr", "tr"])
def test_zero_parameter_laws_are_todays_loop_bit_for_bit(tr):
    """Scalar kernel, generic specialisation and stepper: the loop without reset_law and the
    three parameter-free laws give identical traces (np.array_equal)."""
    t, r = sine()
    ref = clegg.simulate(mass(None, tr), t, r)
    assert ref.n_resets > 20
    for law in IDENTITY:
        lp = mass(law, tr)
        res = clegg.simulate(lp, t, r)
        for name in ("y", "y_meas", "u", "reset_times"):
            np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=f"{law} {name}")
        gen = batch.simulate_traces(loop_arrays(lp), r, generic=True)
        np.testing.assert_array_equal(gen[0], ref.y)
        np.testing.assert_array_equal(gen[2], ref.u)
        np.testing.assert_array_equal(clegg.ControllerStepper(lp).run(ref.e_meas), ref.u)


def _batch(loops, f=23.0, periods=12, cap=20):
    arrs = [loop_arrays(lp) for lp in loops]
    fT = np.array([f / lp.fs for lp in loops])
    pk = Packed(arrs, amp=[1e-3] * len(loops), fT=fT, rec_from=[2] * len(loops), capacity=cap)
    from clegg.simulation.sinusoid import first_sample_of_period
    return pk, first_sample_of_period(np.full(len(loops), 2 + periods), fT)


def test_zero_parameter_laws_in_the_lane_kernel():
    """The lane kernel runs a batch of the four variants (and noise, TR): every loop's
    statistics, integer state and plant/controller state equal the zero-crossing loop's."""
    loops = [mass(law, tr, noise=True) for tr in (False, True) for law in [None] + IDENTITY] * 2
    pk, stop = _batch(loops)
    batch.advance(pk, np.arange(len(loops)), stop, lanes=True)
    ss = pk.layout.SS
    for i, lp in enumerate(loops):
        j = 0 if lp.time_regularization is None else 4
        np.testing.assert_array_equal(pk.stats[i], pk.stats[j])
        np.testing.assert_array_equal(pk.IS[i], pk.IS[j])
        np.testing.assert_array_equal(pk.S[i, :ss + K.S_ARMED], pk.S[j, :ss + K.S_ARMED])
    assert pk.stats[:, :, K.ST_RESETS].sum() > 100


# ----------------------------------------------------------------------------- every mode, every law

LAWS_MASS = [clegg.ResetBand(Q), clegg.ResetBand(2.5 * Q), clegg.Hysteresis(Q), clegg.Hysteresis(3 * Q),
             clegg.SectorReset(0.0), clegg.SectorReset(0.5)]


def test_lanes_generic_and_slices_equal_the_scalar_kernel_for_every_law(monkeypatch):
    """A mixed batch (every law, with and without TR and noise): the lane kernel, the scalar
    kernel and a run continued in many small slices give the same buffers bit for bit (the law's
    state is saved state); the generic specialisation gives the scalar traces."""
    loops = [mass(law, tr, noise) for law in LAWS_MASS for tr, noise in ((False, False), (True, True))]
    a, stop = _batch(loops)
    b, _ = _batch(loops)
    batch.advance(a, np.arange(len(loops)), stop, lanes=False)
    batch.advance(b, np.arange(len(loops)), stop, lanes=True)
    monkeypatch.setattr(batch, "STEPS_PER_CALL", 997)
    monkeypatch.setattr(batch, "MIN_SLICE", 131)
    c, _ = _batch(loops)
    batch.advance(c, np.arange(len(loops)), stop // 3, lanes=False)
    batch.advance(c, np.arange(0, len(loops), 2), stop[::2] // 2)
    batch.advance(c, np.arange(len(loops)), stop)
    for other in (b, c):
        for name in ("S", "IS", "stats"):
            np.testing.assert_array_equal(getattr(a, name), getattr(other, name), err_msg=name)
    resets = a.stats[:, :, K.ST_RESETS].sum(axis=1)
    assert (resets > 0).all()
    t, r = sine(3000)
    for lp in loops[::3]:
        fast = batch.simulate_traces(loop_arrays(lp), r)
        gen = batch.simulate_traces(loop_arrays(lp), r, generic=True)
        for x, y in zip(fast, gen):
            np.testing.assert_array_equal(x, y)


def test_the_laws_change_the_run():
    """Each law acts: the reset count differs from the zero crossing's on the quantized loop."""
    t, r = sine()
    n0 = clegg.simulate(mass(), t, r).n_resets
    counts = {str(law): clegg.simulate(mass(law), t, r).n_resets for law in LAWS_MASS}
    assert all(n != n0 for n in counts.values()), (n0, counts)


def stage_pid_first(law):
    C = clegg.cglp_pid(**systems.STAGE["controller"], order="pid-first")
    return clegg.Loop(systems.stage_plant(), C, FS, clegg.Sensor(clegg.Quantizer(q=10e-9)),
                      clegg.TimeRegularization(3e-4), reset_law=law)


#: stage with the PID first: the trigger is the PID's output, about 5e-4 at 30 um of error
LAWS_STAGE = [clegg.ResetBand(2e-5), clegg.Hysteresis(5e-5), clegg.SectorReset(0.0), clegg.SectorReset(2.0)]


@pytest.mark.parametrize("make, law", [(mass, law) for law in LAWS_MASS] + [(stage_pid_first, law) for law in
                                                                            LAWS_STAGE],
                         ids=[f"mass-{law}" for law in LAWS_MASS] + [f"stage-pid-first-{law}" for law in LAWS_STAGE])
def test_each_law_equals_the_python_reference(make, law):
    """The same reset decisions at the same samples as the independent reference (the laws
    written there from their statements, the trigger and R's output from block-wise c2d); the
    traces within 1e-9 of their scale (round-off of two realisations of one recursion, as in
    tests/test_reference.py: measured <= 1e-11)."""
    loop = make(law)
    amp = 1e-3 if make is mass else 30e-6
    t = np.arange(3000) / FS
    r = amp * np.sin(2 * np.pi * 40 * t)  # 40 Hz: errors of several Q, so that every law acts
    res = clegg.simulate(loop, t, r)
    y, ym, u, rs = reference_simulate(loop, t, r)
    assert not res.diverged and res.n_resets > 5
    np.testing.assert_array_equal(np.isin(t, res.reset_times), rs)
    assert np.max(np.abs(res.y - y)) <= 1e-9 * np.max(np.abs(y))
    assert np.max(np.abs(res.u - u)) <= 1e-9 * np.max(np.abs(u))


@pytest.mark.parametrize("law", LAWS_MASS + IDENTITY, ids=str)
def test_the_stepper_equals_the_simulation_for_every_law(law):
    t, r = sine(4000)
    loop = mass(law, tr=True, noise=True)
    res = clegg.simulate(loop, t, r)
    st = clegg.ControllerStepper(loop)
    np.testing.assert_array_equal(np.concatenate([st.run(res.e_meas[:1234]), st.run(res.e_meas[1234:])]), res.u)


@needs_cc
@pytest.mark.parametrize("law", LAWS_MASS + IDENTITY + [clegg.ResetBand(1e300)], ids=str)
def test_the_exported_c_equals_the_simulation_for_every_law(law, tmp_path):
    """Compiled with the strict flags of tests/test_export_c.py: the C u equals the simulated u
    bit for bit for the run's e_meas; the header names the law and its parameter exactly; the
    operation count is that of the code."""
    t, r = sine(4000)
    loop = mass(law, tr=True, noise=True)
    res = clegg.simulate(loop, t, r)
    ex = clegg.export_c(loop, tmp_path, name="ctrl")
    c = build.CompiledController(ex)
    np.testing.assert_array_equal(c.run(res.e_meas), res.u)
    c.init()
    np.testing.assert_array_equal([c.step(e) for e in res.e_meas[:500]], res.u[:500])
    header = ex.header.read_text()
    assert "Reset law: " in header and (law.kind == "zero_crossing" or f"{law.parameter:.17g}" in header)
    src = ex.source.read_text()
    body = src[src.index("ctrl_real ctrl_step("):src.index("void ctrl_run(")]
    assert body.count(" * ") == ex.ops.multiplies
    assert len(re.findall(r" [+-] ", body)) == ex.ops.adds
    assert len(re.findall(r" (?:[<>]=?|[!=]=) ", body)) == ex.ops.compares == c99.LAW_COMPARES[law.kind]


def test_zero_crossing_c_is_unchanged_by_the_laws():
    """The zero-crossing step is written as before the laws existed: its compares are
    STEP_COMPARES, and ResetBand(0) / Hysteresis(0) differ from it only in their decision."""
    _, src, info = c99.render(mass(tr=True))
    assert info["ops"].compares == c99.STEP_COMPARES
    assert "if (s->last_sign != 0 && sg != s->last_sign && s->since > RESET_CTRL_HOLD) {" in src


# ----------------------------------------------------------------------------- continuous mode

def test_continuous_band_resets_at_the_analytic_instants():
    """A Clegg integrator driven by A sin(w t) under ResetBand(delta): armed when |e| exceeds
    delta, a reset each time |e| falls back to delta, at w t = k pi - asin(delta/A) (k >= 1);
    Hysteresis(delta < A) resets at the zero crossings k pi / w; Hysteresis(delta > A) never;
    SectorReset(0) resets a full-reset CI at the zero crossings too (its output is 0 after
    each reset and takes the input's sign)."""
    w, A, d = 2 * np.pi, 1.0, 0.3
    t = np.linspace(0.0, 2.2, 4401)
    e = A * np.sin(w * t)
    ci = clegg.clegg_integrator()
    band = clegg.simulate_open_loop(ci, t, e, reset_law=clegg.ResetBand(d)).reset_times
    k = np.arange(1, 5)
    np.testing.assert_allclose(band, (k * np.pi - np.arcsin(d / A)) / w, atol=1e-8)  # Brent to 1e-9 of a step
    zc = clegg.simulate_open_loop(ci, t, e).reset_times
    np.testing.assert_allclose(zc, k * np.pi / w, atol=1e-8)
    np.testing.assert_allclose(clegg.simulate_open_loop(ci, t, e, reset_law=clegg.Hysteresis(0.5)).reset_times, zc,
                               atol=1e-8)
    assert clegg.simulate_open_loop(ci, t, e, reset_law=clegg.Hysteresis(1.5)).reset_times.size == 0
    np.testing.assert_allclose(clegg.simulate_open_loop(ci, t, e, reset_law=clegg.SectorReset()).reset_times, zc,
                               atol=1e-8)
    # ResetBand(0) is the zero crossing in continuous mode as well
    np.testing.assert_array_equal(clegg.simulate_open_loop(ci, t, e, reset_law=clegg.ResetBand(0.0)).reset_times, zc)


def test_sampled_band_converges_to_continuous_as_fs_grows():
    """The stage with ResetBand(3 um) (a tenth of the 30 um amplitude) at 100 Hz, where the error
    leaves the band by far in each half period: the sampled loop resets as often as the continuous
    one and its error approaches the continuous one's as fs grows, each 5x step in fs at least 3x
    closer (the entry instant is resolved to one sample: first order in T; measured 5.3x, 5.2x,
    3.9x), as the zero crossing's does (tests/test_simulate.py)."""
    base = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, reset_law=clegg.ResetBand(3e-6))
    errs = []
    for fs in (2e3, 1e4, 5e4, 2e5):
        lp = base.with_(fs=fs)
        t = np.arange(int(0.1 * fs)) / fs
        r = 30e-6 * np.sin(2 * np.pi * 100 * t)
        a, b = clegg.simulate(lp, t, r), clegg.simulate(lp, t, r, mode="continuous")
        assert a.n_resets == b.n_resets == 20
        errs.append(np.max(np.abs(a.e_true - b.e_true)) / 30e-6)
    assert all(e2 < e1 / 3 for e1, e2 in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-2  # measured 5.6e-3 at 200 kHz


# ----------------------------------------------------------------------------- scale-out, study files

def test_reset_law_is_a_sweep_setting():
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), FS, clegg.Sensor(clegg.Quantizer(q=80e-9)))
    grid = {"reset_law": ["zero_crossing", "band:8e-08", "hysteresis:1.6e-07"]}
    rows = clegg.sweep(loop, grid, [20.0], 30e-6, progress=False).rows
    want = [clegg.pseudo_sensitivity(loop.with_(reset_law=make_law(s)), [20.0], 30e-6) for s in grid["reset_law"]]
    assert [row["reset_law"] for row in rows] == grid["reset_law"]
    assert [row["s_true_db"] for row in rows] == [float(w.s_true_db[0]) for w in want]
    with pytest.raises(ValueError, match="reset_law must be one of"):
        clegg.sweep(loop, {"reset_law": ["bnd:1e-6"]}, [20.0], 30e-6, progress=False)
    with pytest.raises(ValueError, match="needs its parameter"):
        clegg.sweep(loop, {"reset_law": ["band"]}, [20.0], 30e-6, progress=False)
    # k needs a design crossover, by default the SIDF's: not for a loop with another law
    band = loop.with_(reset_law=clegg.ResetBand(8e-8))
    with pytest.raises(ValueError, match="fc_hz: the default design crossover .*ResetBand"):
        clegg.sweep(band, {"k": [2.5]}, [20.0], 30e-6, progress=False)
    row = clegg.sweep(band, {"k": [2.5]}, [20.0], 30e-6, fc_hz=150.0, progress=False).rows[0]
    want = clegg.pseudo_sensitivity(band.with_(time_regularization=clegg.TimeRegularization.from_crossover(150.0)),
                                    [20.0], 30e-6)
    assert row["s_true_db"] == float(want.s_true_db[0])


def test_reset_delta_q_is_a_sweep_setting_in_units_of_q():
    """reset_delta_q sets the delta of the loop's band or hysteresis to reset_delta_q * Q (oracle:
    the same loops built with the law's delta written out, bit for bit), with the Q that q or bits of
    the same grid set; refused for a loop without a quantizer or with another law, and beside
    reset_law."""
    from clegg.scale.sweeps import apply_setting
    q = 80e-9
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), FS, clegg.Sensor(clegg.Quantizer(q=q)))
    band, hyst = loop.with_(reset_law=clegg.ResetBand(0.0)), loop.with_(reset_law=clegg.Hysteresis(1.0))
    assert apply_setting(band, "reset_delta_q", 2.5).reset_law == clegg.ResetBand(2.5 * q)
    assert apply_setting(hyst, "reset_delta_q", 0).reset_law == clegg.Hysteresis(0.0)
    rows = clegg.sweep(band, {"reset_delta_q": [0.0, 1.0, 2.0]}, [20.0], 30e-6, progress=False).rows
    want = [clegg.pseudo_sensitivity(loop.with_(reset_law=clegg.ResetBand(m * q)), [20.0], 30e-6) for m in (0, 1, 2)]
    assert [row["s_true_db"] for row in rows] == [float(w.s_true_db[0]) for w in want]
    assert len({row["s_true_db"] for row in rows}) == 3   # the setting changes the run
    # with q in the same grid, delta follows each Q of the grid whatever the order of the keys
    rows = clegg.sweep(hyst, {"reset_delta_q": [2.0], "q": [40e-9, 160e-9]}, [20.0], 30e-6, progress=False).rows
    want = [clegg.pseudo_sensitivity(loop.with_(sensor=clegg.Sensor(clegg.Quantizer(q=x)),
                                                reset_law=clegg.Hysteresis(2.0 * x)), [20.0], 30e-6)
            for x in (40e-9, 160e-9)]
    assert [row["s_true_db"] for row in rows] == [float(w.s_true_db[0]) for w in want]
    with pytest.raises(ValueError, match=r"reset_delta_q sets delta .* reset_law is ZeroCrossing\(\)"):
        clegg.sweep(loop, {"reset_delta_q": [1.0]}, [20.0], 30e-6, progress=False)
    with pytest.raises(ValueError, match="reset_delta_q: .* Q, which must be > 0; the loop has no quantizer"):
        apply_setting(band.with_(sensor=clegg.Sensor()), "reset_delta_q", 1.0)
    with pytest.raises(ValueError, match="reset_delta_q: .* the loop has Q = 0.0"):
        clegg.sweep(band, {"q": [0.0, q], "reset_delta_q": [1.0]}, [20.0], 30e-6, progress=False)
    with pytest.raises(ValueError, match="reset_delta_q must be >= 0"):
        clegg.sweep(band, {"reset_delta_q": [-1.0]}, [20.0], 30e-6, progress=False)
    with pytest.raises(TypeError, match="reset_delta_q must be a real number"):
        apply_setting(band, "reset_delta_q", "1")
    with pytest.raises(ValueError, match="'reset_law' and 'reset_delta_q' both set the reset law"):
        clegg.sweep(band, {"reset_law": ["band:0"], "reset_delta_q": [1.0]}, [20.0], 30e-6, progress=False)


def test_study_file_reset_law(tmp_path):
    import tomllib

    from clegg.studyfile import study_file as sf
    d = tomllib.loads(open("examples/stage.toml").read())
    d["study"]["tr_fc_hz"] = 150.0  # required with a law other than the zero crossing (next test)
    d["controller"].update(reset_law="band", reset_delta=5e-9)
    loop, _ = sf.build(sf.validate(d))
    assert loop.reset_law == clegg.ResetBand(5e-9)
    d["controller"].update(reset_law="sector")
    d["controller"].pop("reset_delta")
    assert sf.build(sf.validate(d))[0].reset_law == clegg.SectorReset(0.0)
    # every problem at once: a parameter for the zero crossing, a band without one, a bad value
    for ctrl, msg in ((dict(reset_law="zero_crossing", reset_delta=1e-9), "the zero-crossing law has no parameter"),
                      (dict(reset_law="hysteresis"), "controller.reset_delta: missing"),
                      (dict(reset_law="band", reset_delta=-1.0), "controller.reset_delta: must be a number >= 0"),
                      (dict(reset_law="bnd"), 'controller.reset_law: must be one of "zero_crossing"')):
        d2 = {**d, "controller": {**{k: v for k, v in d["controller"].items() if k not in ("reset_law",
                                                                                        "reset_delta")}, **ctrl},
              "sensor": {"q": -1}}
        with pytest.raises(sf.StudyFileError) as e:
            sf.validate(d2)
        assert any(msg in p for p in e.value.problems), e.value.problems
        assert any(p.startswith("sensor.q") for p in e.value.problems)


def test_study_with_a_reset_law_needs_the_tr_crossover_and_runs_without_sidf(tmp_path, capsys):
    """The TR rule's default crossover is the SIDF's, which assumes the zero crossing: a study with
    another law and a nonzero tr_k must give study.tr_fc_hz. `clegg run` then simulates it and
    reports the SIDF margins and H_beta as not covered; `clegg check` refuses it in one line."""
    from clegg.cli import main
    from clegg.studyfile import study_file as sf
    text = open("examples/stage.toml").read().replace("[controller]", '[controller]\nreset_law = "band"\n'
                                                      "reset_delta = 5e-9", 1)
    text = re.sub(r"freqs_hz = .*", "freqs_hz = [100.0, 200.0, 2]", text)
    path = tmp_path / "band.toml"
    path.write_text(re.sub(r"tr_k = .*", "tr_k = [0, 2.5]", text))
    with pytest.raises(sf.StudyFileError, match="study.tr_fc_hz: missing .*reset_law = \"band\""):
        sf.load(path)
    path.write_text(re.sub(r"tr_k = .*", "tr_k = [0, 2.5]\ntr_fc_hz = 150.0", text))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "controller.reset_law: the SIDF margins and H_beta assume" in err
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "SIDF margins: not covered by the reset law; H_beta: not covered" in out
    import json
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["margins"] is None and summary["hbeta"]["verdict"] == "not covered"


# ----------------------------------------------------------------------------- describing functions

def first_harmonics(obj, w, A, law, ns=(1, 3), periods=6, n_per=1000):
    """``H_n`` per unit amplitude of ``obj`` driven by ``A sin(w t)`` under ``law``, from the last of
    ``periods`` periods of the exact continuous simulation (``simulate_open_loop``) with ``n_per``
    samples per period. The input's phase is offset by 0.3 of a step so that no zero crossing
    falls on a grid point; the Fourier integral is the trapezoid rule with the interval holding a
    reset split at the located instant (each side held at its end value), second order in the step."""
    T = 2 * np.pi / w
    N = periods * n_per
    t = np.arange(N + 1) * (T / n_per)
    ph = w * t + 0.3 * w * T / n_per
    res = clegg.simulate_open_loop(obj, t, A * np.sin(ph), reset_law=law)
    tt, u, p = t[N - n_per:], res.u[N - n_per:], ph[N - n_per:]
    h = tt[1] - tt[0]
    out = []
    for n in ns:
        g = u * np.exp(-1j * n * p)   # u = sum Im(H_n e^{j n p}): (1/T) int u e^{-j n p} = H_n / (2 j)
        integral = h * (g[:-1] + g[1:]).sum() / 2
        for tau in res.reset_times[(res.reset_times > tt[0]) & (res.reset_times < tt[-1])]:
            i = int(np.searchsorted(tt, tau)) - 1
            integral += g[i] * (tau - tt[i]) + g[i + 1] * (tt[i + 1] - tau) - h * (g[i] + g[i + 1]) / 2
        out.append(2j * integral / T / A)
    return np.array(out), res.reset_times


SHAPED = clegg.ResetController(clegg.gfore(2.0, 0.3), pre=control.tf([1, 3], [1, 6]),
                               shaping=control.tf([1, 0.5], [1, 5]))
CTRL = clegg.ResetController(clegg.gfore(2.0, 0.3), pre=control.tf([1, 3], [1, 6]), parallel=0.5,
                             post=control.tf([4], [1, 4]))


def trigger_gain(obj, w):
    """|C_pre(jw)| (times |C_s(jw)| when shaped): the trigger's amplitude per unit input amplitude."""
    if isinstance(obj, clegg.ResetElement):
        return 1.0
    g = abs(complex(control.evalfr(obj.pre, 1j * w)))
    return g * (abs(complex(control.evalfr(obj.shaping, 1j * w))) if obj.is_shaped else 1.0)


@pytest.mark.parametrize("obj, law, ratio", [
    (clegg.clegg_integrator(), clegg.ResetBand(0.3), 1.001),
    (clegg.clegg_integrator(), clegg.ResetBand(0.3), 1.01),
    (clegg.clegg_integrator(), clegg.ResetBand(0.3), 2.0),
    (clegg.clegg_integrator(), clegg.ResetBand(0.3), 10.0),
    (clegg.clegg_integrator(), clegg.ResetBand(0.3), 0.8),
    (clegg.gfore(1.0, 0.5), clegg.ResetBand(0.3), 1.01),
    (clegg.gfore(1.0, 0.5), clegg.ResetBand(0.3), 2.0),
    (CTRL, clegg.ResetBand(0.3), 1.2),
    (SHAPED, clegg.ResetBand(0.3), 1.01),
    (SHAPED, clegg.ResetBand(0.3), 2.0),
    (clegg.gfore(1.0, 0.5), clegg.Hysteresis(0.3), 1.01),
    (SHAPED, clegg.Hysteresis(0.3), 2.0),
    (SHAPED, clegg.Hysteresis(0.3), 0.8),
], ids=lambda x: x if isinstance(x, float) else (type(x).__name__ if not isinstance(x, clegg.ResetController)
                                                   else ("shaped" if x.is_shaped else "controller")))
def test_law_sidf_equals_the_first_harmonic_of_a_simulation(obj, law, ratio):
    """SIDF and H_3 under ResetBand / Hysteresis at the trigger amplitude ``ratio * delta``
    (from just above the band, where the entry phase asin(delta/A_t) moves fastest, to 10 delta,
    and below it, where the element never resets) against the harmonics of the exact continuous
    simulation of the element or controller alone. Tolerance 3e-4 of |H_1|: the quadrature errors
    measured at 1000 samples per period are 1e-6 to 9e-5 (largest at ratio 1.001, where the
    piecewise-linear input moves the entry into the band), falling as the step squared; the
    transient (full or partial resets, poles at 1 rad/s and faster) is below 1e-12 after 5 periods.
    Where the law resets, the value differs from the zero crossing's by more than the tolerance
    for the band (so the comparison tells the laws apart), and the simulation resets twice per period."""
    w = 1.0
    A = ratio * law.delta / trigger_gain(obj, w)
    h, resets = first_harmonics(obj, w, A, law)
    df = np.array([clegg.sidf(obj, w, law, amplitude=A)[0], clegg.hosidf(obj, w, 3, law, amplitude=A)[0]])
    tol = 3e-4 * abs(df[0])
    assert abs(h[0] - df[0]) < tol and abs(h[1] - df[1]) < tol, (h, df)
    zc = clegg.sidf(obj, w)[0]
    if ratio > 1:
        assert len(resets) == 12
        if isinstance(law, clegg.ResetBand):
            assert abs(df[0] - zc) > 30 * tol
    else:
        assert len(resets) == 0
        assert abs(df[0] - zc) > 30 * tol   # no reset: the base-linear response, not the SIDF


def test_band_sidf_of_a_clegg_integrator_in_closed_form():
    """A Clegg integrator (x' = v, reset to 0) under ResetBand(delta) at amplitude A resets at
    w t = k pi - a, a = asin(delta / A); integrating cos(a) - cos(w t) over a half period by hand
    gives H_1 = (4 cos^2 a / pi + j (2 sin 2a / pi - 1)) / w (a = 0: the Clegg integrator's
    4/pi - j). Rounding only: rtol 1e-12."""
    w = np.array([0.5, 1.0, 3.0])
    for A in (0.31, 0.5, 1.0, 7.0):
        a = np.arcsin(0.3 / A)
        expected = (4 * np.cos(a) ** 2 / np.pi + 1j * (2 * np.sin(2 * a) / np.pi - 1)) / w
        np.testing.assert_allclose(clegg.sidf(clegg.clegg_integrator(), w, clegg.ResetBand(0.3), amplitude=A),
                                   expected, rtol=1e-12)


@pytest.mark.parametrize("obj", [clegg.clegg_integrator(), clegg.cglp(160, 172, 9420, 0.5), CTRL, SHAPED,
                                 systems.mass_controller()], ids=["ci", "cglp", "controller", "shaped", "mass"])
def test_zero_parameter_laws_give_the_zero_crossing_describing_function_exactly(obj):
    """ResetBand(0) and Hysteresis(0) are the zero crossing: the same SIDF and H_3 bit for bit at
    any amplitude; so is Hysteresis(delta) wherever the trigger's amplitude exceeds delta (armed at
    every half period, it resets at the zero crossings); a trigger at or below delta never resets
    and gives the base-linear response exactly (H_3 = 0)."""
    w = np.geomspace(1.0, 1e4, 9)
    for law in (clegg.ResetBand(0.0), clegg.Hysteresis(0.0)):
        for A in (1e-9, 1.0):
            assert np.array_equal(clegg.sidf(obj, w, law, amplitude=A), clegg.sidf(obj, w))
            assert np.array_equal(clegg.hosidf(obj, w, 3, law, amplitude=A), clegg.hosidf(obj, w, 3))
    gain = np.array([trigger_gain(obj, x) for x in w])
    base = control.ss(*obj.abcd()) if isinstance(obj, clegg.ResetElement) else obj.base_linear()
    bl = np.array([complex(control.evalfr(base, 1j * x)) for x in w])
    delta = 0.3
    seen = set()
    # the trigger below and above delta (a controller: both, over frequency), and an element's exactly on the edge
    for scale in (0.5, 2.0) + ((1.0,) if isinstance(obj, clegg.ResetElement) else ()):
        A = scale * delta / float(np.median(gain))
        over = A * gain > delta
        seen |= set(over.tolist())
        for law in (clegg.Hysteresis(delta), clegg.ResetBand(delta)):
            s1, s3 = clegg.sidf(obj, w, law, amplitude=A), clegg.hosidf(obj, w, 3, law, amplitude=A)
            np.testing.assert_allclose(s1[~over], bl[~over], rtol=1e-9)
            assert np.all(s3[~over] == 0)
            if isinstance(law, clegg.Hysteresis) and over.any():
                assert np.array_equal(s1[over], clegg.sidf(obj, w[over]))
                assert np.array_equal(s3[over], clegg.hosidf(obj, w[over], 3))
    assert seen == {True, False}


# ----------------------------------------------------------------------------- analyses, bad input

@pytest.mark.parametrize("call", [
    lambda lp: clegg.hbeta(lp), lambda lp: clegg.theta_n_test(lp), lambda lp: clegg.loop_margins(lp),
    lambda lp: clegg.closed_loop_hosidf(lp, [10.0]), lambda lp: clegg.open_loop(lp, [10.0]),
    lambda lp: clegg.degraded_band(lp, 1e-3, Q, [1.0, 10.0, 100.0]),
], ids=["hbeta", "theta_n_test", "loop_margins", "closed_loop_hosidf", "open_loop", "degraded_band"])
@pytest.mark.parametrize("law", [clegg.ResetBand(Q), clegg.Hysteresis(Q), clegg.SectorReset()], ids=str)
def test_frequency_domain_analyses_refuse_other_laws(call, law):
    """The describing-function and H_beta analyses assume the zero crossing: a loop with another
    law is refused, naming the law."""
    with pytest.raises(ValueError, match=re.escape(repr(law)) + ".*does not cover"):
        call(mass(law))


def test_law_free_analyses_accept_every_law():
    """The base-linear closed-loop matrix does not depend on the law."""
    A, _ = clegg.closed_loop_matrix(mass(clegg.ResetBand(Q)))
    np.testing.assert_array_equal(A, clegg.closed_loop_matrix(mass())[0])


@pytest.mark.parametrize("call, exc, match", [
    (lambda: clegg.ResetBand(-1e-6), ValueError, "delta must be >= 0, got -1e-06"),
    (lambda: clegg.ResetBand(float("nan")), ValueError, "delta must be a finite number"),
    (lambda: clegg.Hysteresis(float("inf")), ValueError, "delta must be a finite number"),
    (lambda: clegg.Hysteresis("1e-6"), TypeError, "delta must be a real number"),
    (lambda: clegg.ResetBand(True), TypeError, "delta must be a real number"),
    (lambda: clegg.SectorReset(-0.1), ValueError, "eps must be >= 0"),
    (lambda: mass("band"), TypeError, "reset_law must be a reset law"),
    (lambda: mass(clegg.ResetBand), TypeError, "reset_law must be a reset law"),
    (lambda: clegg.Loop(systems.stage_plant(), systems.stage_controller().with_shaping(
        control.tf([1 / 300.0, 1], [1 / 3000.0, 1])), FS, reset_law=clegg.SectorReset()), ValueError,
     "reset_law: SectorReset.*reset-shaping filter"),
    (lambda: clegg.simulate_open_loop(clegg.clegg_integrator(), np.linspace(0, 1, 11), 1.0, reset_law=0.1),
     TypeError, "reset_law must be a reset law"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.1)), ValueError,
     r"amplitude is required for reset_law=ResetBand\(delta=0.1\)"),
    (lambda: clegg.hosidf(clegg.clegg_integrator(), 1.0, 3, clegg.Hysteresis(0.1)), ValueError,
     "amplitude is required"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.1), amplitude=0.0), ValueError,
     "amplitude must be > 0, got 0.0"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.1), amplitude=-1.0), ValueError,
     "amplitude must be > 0"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.1), amplitude=float("inf")), ValueError,
     "amplitude must be a finite number"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.1), amplitude="1"), TypeError,
     "amplitude must be a real number"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, amplitude=-1.0), ValueError, "amplitude must be > 0"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.SectorReset(), amplitude=1.0), ValueError,
     r"reset_law: SectorReset\(eps=0.0\) has no describing function"),
    (lambda: clegg.hosidf(clegg.clegg_integrator(), 1.0, 3, clegg.SectorReset(0.1)), ValueError,
     "SectorReset.*no describing function"),
    (lambda: clegg.sidf(clegg.clegg_integrator(), 1.0, "band", amplitude=1.0), TypeError,
     "reset_law must be a reset law"),
    (lambda: make_law("band:x"), ValueError, "must be a number"),
    (lambda: make_law("zero_crossing:1e-6"), ValueError, "has no parameter"),
    (lambda: make_law(3), TypeError, "must be a string"),
])
def test_bad_input(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_a_law_with_a_huge_parameter_never_arms():
    """Hysteresis far above the signal never resets; ResetBand far above never leaves the band."""
    t, r = sine(3000)
    for law in (clegg.Hysteresis(1e6), clegg.ResetBand(1e6)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert clegg.simulate(mass(law), t, r).n_resets == 0
