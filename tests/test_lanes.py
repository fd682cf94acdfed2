"""The lane kernel (clegg.simulation.lanes) against its oracle, the scalar kernel, bit for bit:
the branch-free step functions against the scalar ones, whole batches over random orders and
settings (noise, quantizer modes, hold, delay, reset coordinates, reference and disturbance
tables, divergence, mixed and resumed run lengths, time budgets), and the S_sigma driver end
to end. Equality is exact (np.array_equal, or equal bit patterns): both kernels evaluate the
same sums in the same order with fastmath off, so any difference is a defect."""
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_kernel import random_loop

import clegg
from clegg import systems
from clegg.simulation import batch, lanes, step
from clegg.simulation import pack as K
from clegg.simulation.pack import Layout, Packed, loop_arrays


def bits(*values):
    """Exact bit patterns (signed zeros and NaN payloads included)."""
    return [np.float64(v).view(np.int64) if isinstance(v, float) else v for v in values]


# ----------------------------------------------------------------------------- step pairs

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 0.5, -0.5, 2.5e-6, -2.5e-6]))


@settings(max_examples=300, deadline=None)
@given(v=floats, q=st.sampled_from([0.0, 1e-6, 9.765625e-06, 3e-7, 1.0]), mode=st.sampled_from([0, 1]))
def test_branch_free_quantizer_equals_the_scalar_one(v, q, mode):
    assert bits(step.quantize_sel(v, q, mode)) == bits(step.quantize(v, q, mode))


@settings(max_examples=300, deadline=None)
@given(v=floats, last=st.sampled_from([-1.0, 0.0, 1.0]), k=st.integers(0, 10**6),
       dk=st.integers(-5, 40), hold=st.integers(0, 30), law=st.sampled_from([0, 1, 2, 3]),
       delta=st.sampled_from([0.0, 2.5e-6, 0.5]), w=floats, armed=st.sampled_from([0.0, 1.0]))
def test_branch_free_reset_decision_equals_the_scalar_one(v, last, k, dk, hold, law, delta, w, armed):
    """Every reset law (step.LAW_*), its parameter and state."""
    k_last = k - dk if dk >= 0 else K.NO_RESET_YET
    args = (v, w, law, delta, last, armed, k, k_last, hold)
    assert bits(*step.reset_decision_sel(*args)) == bits(*step.reset_decision(*args))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), last=st.sampled_from([-1.0, 0.0, 1.0]), hold=st.integers(0, 3),
       zero_trigger=st.booleans(), law=st.sampled_from([0, 1, 2, 3]), armed=st.sampled_from([0.0, 1.0]))
def test_branch_free_controller_step_equals_the_scalar_one(seed, last, hold, zero_trigger, law, armed):
    """Random matrices and state: the same (u, x, reset, last sign, armed, k_last) under every
    reset law, also when the trigger is exactly 0 (e = 0, x = 0)."""
    rng = np.random.default_rng(seed)
    n = 4
    M = [tuple(rng.standard_normal(n * n)) for _ in range(2)]
    v = [tuple(rng.standard_normal(n)) for _ in range(4)]
    x = (0.0,) * n if zero_trigger else tuple(rng.standard_normal(n))
    e = 0.0 if zero_trigger else float(rng.standard_normal())
    args = (M[0], v[0], v[1], float(rng.standard_normal()), M[1], v[2], v[3], float(rng.standard_normal()),
            tuple(rng.standard_normal(n)), float(rng.standard_normal()), law, 0.3, x, e, last, armed, 10,
            int(rng.integers(0, 10)), hold)
    a = step.controller_step(*args)
    b = step.controller_step_sel(*args)
    assert bits(a[0], *a[1], *a[2:]) == bits(b[0], *b[1], *b[2:])


def test_sine_by_rotation_and_resync_is_the_reference():
    """sine_reference = rotation + exact re-synchronisation at multiples of SINE_RESYNC: the
    rotated sine stays within 1e-12 of sin(2 pi fT k) over 3 resync blocks (round-off of about
    1e-16 per rotation, 1024 rotations at most), and equals it at the resync samples."""
    fT, sn, cs = 0.01234567, 0.0, 1.0
    cw, sw = math.cos(2 * math.pi * fT), math.sin(2 * math.pi * fT)
    for k in range(3 * step.SINE_RESYNC + 5):
        r, sn, cs = step.sine_reference(k, fT, 1.0, sn, cs, cw, sw)
        exact = math.sin(2 * math.pi * ((fT * k) % 1.0))
        assert abs(r - exact) < 1e-12
        if k % step.SINE_RESYNC == 0:
            assert r == step.sine_resync(k, fT)[0]


@settings(max_examples=200, deadline=None)
@given(k=st.integers(0, 10**7), f=st.floats(1e-5, 0.5), rec0=st.integers(0, 500))
def test_next_period_start_is_the_first_sample_of_the_next_period(k, f, rec0):
    """Against the definition, sample by sample (the kernel's own period index)."""
    j = lanes.next_period_start(k, f, rec0)
    p = lanes.period(k, f, rec0)
    assert j > k and lanes.period(j, f, rec0) != p
    assert all(lanes.period(i, f, rec0) == p for i in range(max(k + 1, j - 50), j))
    assert lanes.next_period_start(k, 0.0, rec0) == lanes.NEVER


@pytest.mark.parametrize("npl, nc", [(1, 4), (2, 4), (3, 7)])
def test_lane_rows_follow_the_packed_layout(npl, nc):
    L = Layout(npl, nc)
    nf, cw, sw, state, gy, ge, gsn, gcs, n = lanes.float_rows(npl, nc)
    assert nf == L.n_float and (cw, sw, state) == (nf, nf + 1, nf + 2) and gy == state + L.n_state
    assert (ge, gsn, gcs, n) == (gy + 1, gy + 2, gy + 3, gy + 4)


# ----------------------------------------------------------------------------- whole batches

#: Specialisations exercised: (plant order, lead stages, pre-filter) x (noise, tables). Few,
#: because each compiles once (then cached): the paper's orders (2, 4) with every feature
#: combination, and the largest random orders (3, 7) with both.
CASES = [((2, 0, False), False, False), ((2, 0, False), True, False), ((2, 0, False), False, True),
         ((2, 0, False), True, True), ((3, 2, True), True, True)]


def random_batch(rng, orders, noisy, tables, n):
    """``n`` random loops of one order pair with random sensors, TR, delay, coordinates,
    sinusoid or table references, disturbances, divergence thresholds and recording windows."""
    npl, n_lead, pre = orders
    arrays = []
    for _ in range(n):
        loop = random_loop(rng, npl, n_lead, float(rng.choice([-0.5, 0.0, 0.5])),
                           float(rng.choice([0.0, 1e-8, 1e-7])), 5e-9 if noisy and rng.random() < 0.6 else 0.0,
                           float(rng.choice([0.0, 3e-4, 1.3e-3])), int(rng.integers(0, 2)),
                           str(rng.choice(["tustin", "physical"])), pre)
        a = loop_arrays(loop)
        if noisy and a.noise_kind and rng.random() < 0.3:
            a = dataclasses.replace(a, noise_kind=2)          # uniform noise too
        if rng.random() < 0.3:
            a = dataclasses.replace(a, quant_mode=1)          # truncating quantizer
        arrays.append(a)
    N = 6000
    fs = 10e3
    f = rng.uniform(2, 400, size=n)
    r_rows = np.where(rng.random(n) < 0.4, np.arange(n), -1) if tables else None
    d_rows = np.where(rng.random(n) < 0.4, np.arange(n), -1) if tables else None
    # thresholds from 0.3 A (diverges in the transient) to never
    thresh = np.where(rng.random(n) < 0.3, rng.uniform(3e-6, 1e-4, size=n), K.OVERFLOW_BOUND)
    pk = Packed(arrays, amp=np.full(n, 30e-6), fT=f / fs, thresh=thresh, rec_from=rng.integers(0, 4, size=n),
                capacity=int(rng.integers(1, 60)), r_rows=r_rows, d_rows=d_rows)
    if tables:
        t = np.arange(N) / fs
        pk.r_tab = np.ascontiguousarray(30e-6 * np.sin(2 * np.pi * f[:, None] * t) + 1e-6 * rng.standard_normal((n, N)))
        pk.d_tab = np.ascontiguousarray(1e-3 * rng.standard_normal((n, N)))
    return pk, N


def copy_packed(pk):
    new = Packed.__new__(Packed)
    new.__dict__.update({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in pk.__dict__.items()})
    return new


def assert_same(a, b):
    for name in ("S", "IS", "stats"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), case=st.sampled_from(CASES), n=st.integers(1, 45),
       threads=st.sampled_from([1, 2]))
def test_lanes_equal_the_scalar_kernel_bit_for_bit(seed, case, n, threads):
    """Random batches, run in three rounds as the S_sigma driver does (a first round of mixed
    lengths, then extensions of a random subset from wherever each loop stopped, unaligned with
    the sine's re-synchronisation), with a small time budget so that the lane kernel also stops
    and resumes mid-run: states, statistics and divergence records are identical."""
    orders, noisy, tables = case
    rng = np.random.default_rng(seed)
    pk, N = random_batch(rng, orders, noisy, tables, n)
    scalar_pk, lanes_pk, auto_pk = pk, copy_packed(pk), copy_packed(pk)
    idx = np.arange(n)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch, "STEPS_PER_CALL", int(rng.integers(3000, 60000)))
        for _ in range(3):
            sub = idx[rng.random(n) < 0.8] if n > 1 else idx
            k0 = scalar_pk.k[sub]
            target = np.minimum(N, k0 + rng.integers(0, 2500, size=sub.size))
            batch.advance(scalar_pk, sub, target, lanes=False, threads=threads)
            batch.advance(lanes_pk, sub, target, lanes=True, threads=threads)
            batch.advance(auto_pk, sub, target, threads=threads)
            assert_same(scalar_pk, lanes_pk)
            assert_same(scalar_pk, auto_pk)
    assert (scalar_pk.k > 0).any()


def test_lanes_handle_diverging_loops_and_refill():
    """A batch much wider than the lanes in which a third of the loops are unstable (gain x 30):
    they stop where the scalar kernel stops them (index, value), the others go on in their lanes,
    and the lanes are refilled from the rest of the batch."""
    base = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)), clegg.TimeRegularization(5e-4))
    loops = [base if i % 3 else base.with_(plant=30 * systems.mass_plant()) for i in range(70)]
    arrs = [loop_arrays(lp) for lp in loops]
    f = np.geomspace(5, 500, 70)
    pk = Packed(arrs, amp=[1e-3] * 70, fT=f / 1e4, thresh=[1e-1] * 70, rec_from=[2] * 70, capacity=30)
    other = copy_packed(pk)
    stop = np.full(70, 20_000)
    batch.advance(pk, np.arange(70), stop, lanes=False)
    batch.advance(other, np.arange(70), stop, lanes=True)
    assert_same(pk, other)
    assert pk.diverged.sum() == 24 and (pk.div_k[pk.diverged] < 20_000).all()
    np.testing.assert_array_equal(pk.div_v, other.div_v)


def test_advance_refuses_lanes_where_there_are_none():
    pk = Packed([loop_arrays(clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4))], record_steps=10)
    with pytest.raises(ValueError, match="lanes"):
        batch.advance(pk, [0], 10, lanes=True)
    with pytest.raises(ValueError, match="lanes"):
        batch.advance(Packed([loop_arrays(clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4))]),
                      [0], 10, lanes=True, generic=True)
    with pytest.raises(TypeError, match="lanes"):
        batch.advance(pk, [0], 10, lanes="yes")


# ----------------------------------------------------------------------------- the S_sigma driver

def _fields(ps):
    return {k: v for k, v in vars(ps).items() if k not in ("settings", "label")}


@pytest.mark.parametrize("sensor", ["quantizer", "noise"])
def test_pseudo_sensitivity_is_the_same_with_and_without_lanes(sensor, monkeypatch):
    """The S_sigma driver end to end (first round, extensions resumed from the saved states,
    steady-state detection, a diverging point): every field identical whether the batches go
    through the lane kernel or only through the scalar kernel; and the lanes did run."""
    s = (clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)) if sensor == "quantizer"
         else clegg.Sensor(clegg.Quantizer(q=2e-7), clegg.white_noise(3e-7, seed=11)))
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3, s, clegg.TimeRegularization(7e-4))
    f = np.geomspace(20, 800, 24)
    calls = []
    real = lanes.run_lanes
    monkeypatch.setattr(lanes, "run_lanes", lambda *a: calls.append(a[7].size) or real(*a))
    old = clegg.simulation.kernel_policy("fast")      # the lane kernel whatever its compile costs
    try:
        with_lanes = clegg.pseudo_sensitivity(loop, f, 1e-3)
    finally:
        clegg.simulation.kernel_policy(old)
    assert calls, "the lane kernel was not used"
    monkeypatch.setattr(lanes, "MIN_ACTIVE", 10**9)     # the scalar kernel only
    calls.clear()
    without = clegg.pseudo_sensitivity(loop, f, 1e-3)
    assert not calls
    a, b = _fields(with_lanes), _fields(without)
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], k
    assert np.isfinite(with_lanes.s_meas).all()


def test_a_diverging_sweep_is_the_same_with_and_without_lanes():
    """An unstable loop (gain x 30) in the S_sigma driver: diverged points, their reasons and
    n_steps identical through both kernels."""
    loop = clegg.Loop(30 * systems.mass_plant(), systems.mass_controller(), 10e3)
    pts = [clegg.simulation.metrics.SigmaPoint(loop, float(x), 1e-3) for x in np.geomspace(10, 500, 20)]
    a = clegg.simulation.metrics.s_sigma_points(pts, lanes=True)
    b = clegg.simulation.metrics.s_sigma_points(pts, lanes=False)
    assert a["diverged"].all()
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], k


def test_lane_kernel_can_run_without_the_jit(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the lane kernel as plain Python (the stubs of its overloads):
    the same numbers as compiled."""
    import os
    import subprocess
    import sys
    code = ("import numpy as np, clegg\nfrom clegg import systems\nfrom clegg.simulation import batch\n"
            "from clegg.simulation.pack import Packed, loop_arrays\n"
            "lp = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4,"
            " clegg.Sensor(clegg.Quantizer(q=1e-5), clegg.white_noise(1e-6, seed=2)), clegg.TimeRegularization(5e-4))\n"
            "a = loop_arrays(lp)\n"
            "pk = Packed([a] * 5, amp=[1e-3] * 5, fT=[3e-3, 4e-3, 5e-3, 6e-3, 7e-3], rec_from=[1] * 5, capacity=4)\n"
            "batch.advance(pk, np.arange(5), [300, 250, 200, 150, 100], lanes=True)\n"
            "np.savez(r'%s', S=pk.S, IS=pk.IS, stats=pk.stats)\n")
    outs = []
    for flag in ("0", "1"):
        path = tmp_path / f"out{flag}.npz"
        env = {**os.environ, "NUMBA_DISABLE_JIT": flag}
        subprocess.run([sys.executable, "-c", code % path], check=True, env=env, timeout=600)
        outs.append(np.load(path))
    for name in ("S", "IS", "stats"):
        np.testing.assert_array_equal(outs[0][name], outs[1][name], err_msg=name)


def test_a_run_past_the_end_of_its_table_is_refused():
    # the kernels read column k of a loop's table at sample k without a bound check: the driver refuses
    rng = np.random.default_rng(3)
    pk, N = random_batch(rng, (2, 0, False), False, True, 6)
    with_table = np.flatnonzero((pk.IP[:, K.I_R_ROW] >= 0) | (pk.IP[:, K.I_D_ROW] >= 0))
    assert with_table.size, "the batch has no table loop"
    with pytest.raises(ValueError, match=r"k_target: loop \d+ would run to sample 6001, but its (reference|"
                                         r"disturbance) table holds 6000 samples"):
        batch.advance(pk, np.arange(6), N + 1)
    without = np.setdiff1d(np.arange(6), with_table)
    batch.advance(pk, without, N + 1, lanes=False)   # loops on the sinusoid have no such end
    batch.advance(pk, with_table, N, lanes=False)    # to the table's last sample is fine
    assert np.all(pk.IS[with_table, K.J_K] == N) or np.any(pk.diverged[with_table])
