"""The batched kernel: the fast (tuple-specialised, unrolled) path against the generic
(array) path over random orders and settings, bit for bit; resumable runs; time slicing."""
import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import clegg
from clegg import systems
from clegg.simulation import batch
from clegg.simulation.pack import Packed, loop_arrays
from clegg.simulation.sinusoid import first_sample_of_period


def random_loop(rng, npl, n_lead, gamma, q, noise, rho, delay, coords, shaped_pre):
    """A stable-ish random loop: plant of order npl (resonances), a CgLp-PID behind extra lead
    stages (controller order 4 + n_lead), random sensor and TR settings."""
    wn = rng.uniform(20, 200, size=npl)
    den = np.poly(np.concatenate([-rng.uniform(0.5, 5, size=npl - 2 if npl > 2 else 0),
                                  [0.0] * min(npl, 2)]))
    plant = control.tf([float(wn[0] ** 2 if npl < 3 else np.prod(wn[:1]) * 10)], den)
    C = systems.stage_controller(gamma=gamma)
    post = C.post
    for _ in range(n_lead):
        a = rng.uniform(2, 5)
        w = rng.uniform(100, 2000)
        post = post * control.tf([1 / (w / a), 1], [1 / (w * a), 1])
    pre = control.tf([1 / 300.0, 1], [1 / 3000.0, 1]) if shaped_pre else 1.0
    ctrl = clegg.ResetController(C.reset, pre=pre, post=post)
    sensor = clegg.Sensor(clegg.Quantizer(q=q) if q else None,
                          clegg.white_noise(noise, seed=int(rng.integers(1 << 30))) if noise else None)
    for _ in range(12):  # Loop refuses a crossover above fs/2: lower the plant's gain until it is below
        try:
            return clegg.Loop(plant, ctrl, 10e3, sensor, clegg.TimeRegularization(rho) if rho else None,
                              reset_coordinates=coords, delay=delay)
        except ValueError as exc:
            if "twice the loop's crossover" not in str(exc):
                raise
            plant = plant * 0.25
    raise AssertionError("no gain of the random plant keeps the crossover below fs/2")


#: (plant order, extra lead stages, pre-filter): controller orders 4-7 with plant orders 1-4.
#: Few pairs, because each compiles its own specialisation once (cached afterwards).
ORDERS = [(1, 0, False), (2, 1, False), (3, 2, True), (4, 0, True)]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), orders=st.sampled_from(ORDERS),
       gamma=st.sampled_from([-0.5, 0.0, 0.5]), q=st.sampled_from([0.0, 1e-8, 1e-7]),
       noise=st.sampled_from([0.0, 5e-9]), rho=st.sampled_from([0.0, 3e-4, 1.3e-3]), delay=st.integers(0, 1),
       coords=st.sampled_from(["tustin", "physical"]))
def test_fast_path_equals_generic_oracle_bit_for_bit(seed, orders, gamma, q, noise, rho, delay, coords):
    """The unrolled specialisation and the generic array code evaluate the same sums in the
    same order: identical outputs (np.array_equal), also when a loop diverges."""
    rng = np.random.default_rng(seed)
    npl, n_lead, shaped_pre = orders
    loop = random_loop(rng, npl, n_lead, gamma, q, noise, rho, delay, coords, shaped_pre)
    a = loop_arrays(loop)
    N = 3000
    r = 30e-6 * np.sin(2 * np.pi * rng.uniform(2, 200) * np.arange(N) / loop.fs)
    d = 1e-3 * rng.standard_normal(N) if rng.random() < 0.5 else None
    fast = batch.simulate_traces(a, r, d, thresh=1.0, generic=False)
    gen = batch.simulate_traces(a, r, d, thresh=1.0, generic=True)
    for x, y in zip(fast, gen):
        np.testing.assert_array_equal(x, y)


def _eight_state_mass_loop(law):
    """The paper's mass loop behind three lightly damped resonances (an 8-state plant), its
    CgLp-PID (4 states), a quantizer, sensor noise and time regularization."""
    P = systems.mass_plant()
    for i in range(3):
        w = 2e3 * (i + 1) * 2 * np.pi
        P = P * control.tf([w * w], [1.0, 0.04 * w, w * w])
    sensor = clegg.Sensor(clegg.Quantizer(q=2e-8), clegg.white_noise(5e-9, seed=11))
    return clegg.Loop(P, systems.mass_controller(), 10e3, sensor, clegg.TimeRegularization(3e-4), reset_law=law)


@pytest.mark.parametrize("law", [clegg.ZeroCrossing(), clegg.ResetBand(2e-8), clegg.SectorReset(0.1)])
def test_generic_equals_unrolled_on_an_eight_state_plant(law):
    """The generic kernel updates its state vectors in place through work buffers (views of
    the packed buffers): on an 8-state plant it still evaluates the unrolled kernel's sums,
    bit for bit (np.array_equal) -- traces, resets, a divergence record, and the state and
    statistics of a run continued in slices on the generic kernel against one unrolled run."""
    loop = _eight_state_mass_loop(law)
    a = loop_arrays(loop)
    assert a.orders == (8, 4)
    N = 4000
    t = np.arange(N) / loop.fs
    r = 1e-6 * np.sin(2 * np.pi * 37.0 * t)
    d = 1e-2 * np.sin(2 * np.pi * 3.0 * t)
    fast = batch.simulate_traces(a, r, d, thresh=1.0, generic=False)
    gen = batch.simulate_traces(a, r, d, thresh=1.0, generic=True)
    assert fast[4] == -1 and fast[3].sum() > 10   # ran to the end, with resets
    for x, y in zip(fast, gen):
        np.testing.assert_array_equal(x, y)
    # a threshold the output crosses: the same divergence sample and value
    fast = batch.simulate_traces(a, r, d, thresh=0.5e-6, generic=False)
    gen = batch.simulate_traces(a, r, d, thresh=0.5e-6, generic=True)
    assert 0 < fast[4] < N
    for x, y in zip(fast, gen):
        np.testing.assert_array_equal(x, y)
    one, stop = _sine_batch([loop, loop.with_(delay=1)], 37.0, 12, 14)
    batch.advance(one, np.arange(2), stop, generic=False)
    many, _ = _sine_batch([loop, loop.with_(delay=1)], 37.0, 12, 14)
    batch.advance(many, np.arange(2), stop // 3, generic=True)
    batch.advance(many, np.arange(2), stop, generic=True)
    for name in ("S", "IS", "stats"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))
    assert (one.stats[:, :12, 2] >= 0).all() and one.stats[:, :12, 1].min() > 0


def _sine_batch(loops, f, n_periods, cap):
    arrs = [loop_arrays(lp) for lp in loops]
    fT = np.array([f / lp.fs for lp in loops])
    pk = Packed(arrs, amp=[1e-3] * len(loops), fT=fT, rec_from=[3] * len(loops), capacity=cap)
    return pk, first_sample_of_period(np.full(len(loops), 3 + n_periods), fT)


def test_a_run_continued_in_slices_equals_one_run(monkeypatch):
    """State carried across kernel calls: statistics and state after many small slices equal
    those of one uninterrupted call (the S_sigma driver extends runs this way)."""
    base = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(q=1e-6), clegg.white_noise(2e-7, seed=3)),
                      clegg.TimeRegularization(7e-4))
    loops = [base, base.with_(delay=1), base.with_(sensor=clegg.Sensor())]
    one, stop = _sine_batch(loops, 37.0, 30, 40)
    batch.advance(one, np.arange(3), stop)
    monkeypatch.setattr(batch, "STEPS_PER_CALL", 997)
    monkeypatch.setattr(batch, "MIN_SLICE", 131)
    many, _ = _sine_batch(loops, 37.0, 30, 40)
    batch.advance(many, np.arange(3), stop // 3)       # stop mid-period, go on later
    batch.advance(many, [1], stop[1] // 2)
    batch.advance(many, np.arange(3), stop)
    for name in ("S", "IS", "stats"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))
    assert (one.stats[:, :30, 1] > 0).all() and (one.stats[:, 30:, 1] == 0).all()


def test_resets_per_period_and_maxima_match_a_trace():
    """The kernel's per-period statistics equal what the full trace of simulate() gives."""
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    f = 23.0
    pk, stop = _sine_batch([loop], f, 10, 10)
    batch.advance(pk, [0], stop)
    t = np.arange(int(stop[0])) / loop.fs
    res = clegg.simulate(loop, t, 1e-3 * np.sin(2 * np.pi * f * t))
    period = np.floor(f / loop.fs * np.arange(t.size)).astype(int) - 3
    reset = np.isin(t, res.reset_times)
    for p in range(10):
        m = period == p
        # the kernel's reference is the rotation of the same sine: equal to ~1e-15 of A
        assert pk.stats[0, p, 1] == pytest.approx(np.max(np.abs(res.e_meas[m])), rel=1e-9)
        assert pk.stats[0, p, 0] == pytest.approx(np.max(np.abs(res.e_true[m])), rel=1e-9)
        assert pk.stats[0, p, 2] == reset[m].sum()


def test_first_sample_of_period_is_exact():
    fT = np.array([147.38 / 1e4, 0.5 / 1e4, 1 / 3, 0.1])
    for p in (0, 1, 7, 123, 4001):
        k = first_sample_of_period(np.full(4, p), fT)
        assert np.all(np.floor(fT * k) >= p) and np.all(np.floor(fT * (k - 1)) < p)


def test_kernel_can_run_without_the_jit(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same kernel as plain Python (debugger, coverage): same numbers."""
    import subprocess
    import sys
    code = ("import numpy as np, clegg\nfrom clegg import systems\n"
            "loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4,"
            " clegg.Sensor(clegg.Quantizer(q=1e-5)), clegg.TimeRegularization(5e-4))\n"
            "t = np.arange(400) / 1e4\nres = clegg.simulate(loop, t, 1e-3 * np.sin(2 * np.pi * 30 * t))\n"
            "np.save(r'%s', np.concatenate([res.y, res.u, res.reset_times]))\n")
    outs = []
    for flag in ("0", "1"):
        path = tmp_path / f"out{flag}.npy"
        env = {**__import__("os").environ, "NUMBA_DISABLE_JIT": flag}
        subprocess.run([sys.executable, "-c", code % path], check=True, env=env, timeout=300)
        outs.append(np.load(path))
    np.testing.assert_array_equal(outs[0], outs[1])


@pytest.mark.slow
def test_a_damaged_kernel_cache_is_rebuilt_with_one_warning(tmp_path):
    """A truncated or garbage numba cache file (e.g. a kill during its write) would make every
    later run fail: it is detected, deleted, recompiled, with one KernelCacheWarning."""
    import os
    import subprocess
    import sys
    code = ("import warnings, numpy as np, clegg\nfrom clegg import systems\n"
            "loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4)\n"
            "t = np.arange(200) / 1e4\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    n = clegg.simulate(loop, t, 1e-3 * np.sin(2 * np.pi * 30 * t)).n_resets\n"
            "print(n, sum('cache was damaged' in str(x.message) for x in w))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr
        return out.stdout.split()
    first = run()
    assert first[1] == "0"
    index = sorted((tmp_path / "cache").rglob("scalar.run_batch-*.nbi"))
    assert index
    index[0].write_bytes(b"")                         # truncated index
    again = run()
    assert again == [first[0], "1"]
    data = sorted((tmp_path / "cache").rglob("scalar.run_batch-*.nbc"))
    data[0].write_bytes(os.urandom(64))               # garbage data file
    assert run() == [first[0], "1"]
    assert run() == [first[0], "0"]                   # rebuilt: quiet again


def test_the_kernel_cache_is_purged_when_the_kernel_sources_change(tmp_path):
    """numba keys a cached function on its own file only; a kernel also freezes in the constants
    and inlined helpers of pack.py, step.py, ... So a stamp of those sources is kept beside the
    cache files: an unchanged tree reuses the cache (a hit, files untouched), an edit of pack.py
    (which defines none of the function compiled here) or a stamp of other sources deletes the
    cache and numba compiles afresh (a miss). Run in a copy of the package with its own
    NUMBA_CACHE_DIR; the compiled function is a cheap one of step.py, entered as every kernel
    call is (cache.call_rebuilding with batch's dispatchers)."""
    import json
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    src = tmp_path / "src"
    shutil.copytree(Path(clegg.__file__).parent, src / "clegg", ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import json\nfrom clegg.simulation import batch, cache, step\n"
            "v = cache.call_rebuilding(step.quantize, batch._DISPATCHERS, 0.3, 0.25, 0)\n"
            "st = step.quantize.stats\n"
            "print(json.dumps([v, sum(st.cache_hits.values()), sum(st.cache_misses.values()), "
            "cache.sources_stamp()]))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(src)}

    def run():
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        value, hits, misses, stamp = json.loads(out.stdout)
        assert value == 0.25        # 0.25 * floor(0.3 / 0.25 + 1/2): the function ran
        return hits, misses, stamp

    def files():
        return {f: f.stat().st_mtime_ns for f in (tmp_path / "cache").rglob("step.quantize-*.nb[ic]")}

    def stamp_file():
        found = sorted((tmp_path / "cache").rglob("step.clegg-sources"))
        assert len(found) == 1
        return found[0]

    hits, misses, stamp = run()
    assert (hits, misses) == (0, 1)                     # cold: compiled
    cached = files()
    assert len(cached) == 2 and stamp_file().read_text() == stamp
    assert run() == (1, 0, stamp) and files() == cached  # unchanged sources: reused, not purged
    pack_py = src / "clegg" / "simulation" / "pack.py"
    pack_py.write_text(pack_py.read_text() + "\n# an edit\n")
    hits, misses, edited = run()
    assert (hits, misses) == (0, 1) and edited != stamp  # pack.py changed: purged, compiled afresh
    assert stamp_file().read_text() == edited and files() != cached
    stamp_file().write_text("a stamp of other sources")
    assert run()[:2] == (0, 1)                          # a stamp that differs: purged, compiled afresh
    assert stamp_file().read_text() == edited
