"""One description of a loop: every field of every component is in ``Loop.fingerprint()`` and
``Loop.describe()``, every sweep setting keeps the fields it does not set, settings that set the
same thing twice are refused, work budgets are checked before anything is allocated or written,
and a file that cannot be written is one line of the command line."""
import dataclasses
import errno
import json
import os
import time

import control
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg._describe import with_fields
from clegg.cli import main
from clegg.scale.sweeps import SETTINGS, apply_setting, sweep

STAGE_TOML = open("examples/stage.toml").read()


def full_loop(mode="floor"):
    """A loop with every optional part present and every linear block dynamic, so that every field
    of every component has a value to perturb."""
    lead = control.tf([1 / 200.0, 1.0], [1 / 2000.0, 1.0])
    C = clegg.ResetController(clegg.cglp(697.6, 812.1, 9420.0, gamma=0.3), pre=lead,
                              parallel=control.tf([0.05], [1 / 500.0, 1.0]),
                              post=clegg.pid(16.41, 94.25, 529.2, 1679.0),
                              name="test controller", params={"K": 16.41, "gamma": 0.3}, shaping=lead)
    sensor = clegg.Sensor(clegg.Quantizer(full_scale=1e-3, bits=9, mode=mode), clegg.uniform_noise(1e-7, seed=3))
    fixed = clegg.FixedPoint(24, 12, input=(20, 30), states=(24, (30, 31, 32, 33, 34, 35, 36)), output=(24, 8),
                             coefficient_bits=30, coefficient_frac_bits=4, accumulator_bits=48,
                             guard_bits=8)
    return clegg.Loop(systems.stage_plant(), C, 10e3, sensor, clegg.TimeRegularization(1e-3), arithmetic=fixed)


CHOICES = {"mode": ("round", "floor"), "kind": ("gaussian", "uniform"), "reset_coordinates": ("tustin", "physical"),
           "rounding": ("round", "floor"), "overflow": ("saturate", "wrap")}


def perturbed(name, v):
    """Another valid value of field ``name`` whose value is ``v``."""
    if isinstance(v, str):
        return next(c for c in CHOICES[name] if c != v) if name in CHOICES else v + " (changed)"
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return 1 - v if name == "delay" else v + 1
    if isinstance(v, float):
        return v * 1.25
    if isinstance(v, np.ndarray):
        w = np.array(v, float)
        w.flat[0] += 0.125  # the first entry: a resetting state's own jump in A_rho, a pole in A, ...
        return w
    if isinstance(v, dict):
        return {**v, "perturbed": 1.0}
    if isinstance(v, tuple):   # a fixed-point format (word_bits, frac_bits or one per state)
        return (v[0], tuple(f + 1 for f in v[1]) if isinstance(v[1], tuple) else v[1] + 1)
    if isinstance(v, control.StateSpace):
        A = np.array(v.A, float)
        A[0, 0] += 0.125
        return control.ss(A, v.B, v.C, v.D)
    raise AssertionError(f"no perturbation for field {name} = {v!r}")


def leaf_fields(obj, path=()):
    """``(path, field name)`` of every field of ``obj`` and of the components in it, recursively
    (a component is a dataclass; its fields are read from ``dataclasses.fields``)."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            yield from leaf_fields(v, path + (f.name,))
        else:
            yield path, f.name


def rebuilt(obj, path, name, value):
    """``obj`` with the field at ``path``/``name`` set to ``value``, every level rebuilt with
    ``with_fields`` (every other field kept)."""
    if not path:
        return with_fields(obj, **{name: value})
    head = getattr(obj, path[0])
    return with_fields(obj, **{path[0]: rebuilt(head, path[1:], name, value)})


def component(obj, path):
    for p in path:
        obj = getattr(obj, p)
    return obj


BASE = full_loop()
FIELDS = list(leaf_fields(BASE))


def test_the_walk_sees_every_component():
    kinds = {type(component(BASE, p[:i])).__name__ for p, _ in FIELDS for i in range(len(p) + 1)}
    assert kinds == {"Loop", "ResetController", "ResetElement", "LinearBlock", "Sensor", "Quantizer", "Noise",
                     "TimeRegularization", "FixedPoint"}


@pytest.mark.parametrize("path, name", FIELDS, ids=[".".join(p + (n,)) for p, n in FIELDS])
def test_every_field_is_in_the_fingerprint_and_the_description(path, name):
    old = getattr(component(BASE, path), name)
    loop = rebuilt(BASE, path, name, perturbed(name, old))
    assert component(loop, path).describe() != component(BASE, path).describe()
    assert loop.fingerprint() != BASE.fingerprint()
    assert loop.describe() != BASE.describe()
    # the part that differs is the top-level field the change is under (a folder names it)
    a, b = loop.fingerprint_parts(), BASE.fingerprint_parts()
    assert [k for k in a if a[k] != b[k]] == [(path + (name,))[0]]
    json.dumps(loop.describe())  # plain data


def leaves(d, prefix=""):
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out.update(leaves(v, f"{prefix}{k}."))
        return out if d else {prefix[:-1]: d}
    return {prefix[:-1]: d}


VALUES = {"k": 1.0, "rho": 2e-3, "q": 3e-6, "bits": 7, "noise_level": 2e-7, "noise_seed": 9, "plant_gain": 1.5,
          "gamma": 0.6, "amplitude": 1e-5, "reset_law": "band:1e-06", "reset_delta_q": 2.0}
#: The loop a setting is applied to, where it is not BASE (reset_delta_q sets the delta of a band).
BASES = {"reset_delta_q": BASE.with_(reset_law=clegg.ResetBand(1e-6))}


def test_every_setting_has_a_row():
    assert set(VALUES) == set(SETTINGS)


@pytest.mark.parametrize("name", list(VALUES))
def test_a_setting_keeps_every_field_it_does_not_set(name):
    """The description's leaves that change are those the setting declares (``Setting.sets``);
    the quantizer's mode survives ``q`` and ``bits``, the noise's kind and seed its level, ..."""
    base = BASES.get(name, BASE)
    loop = apply_setting(base, name, VALUES[name], fc_hz=150.0)
    old, new = leaves(base.fingerprint_parts()), leaves(loop.fingerprint_parts())
    changed = [p for p in old if old[p] != new.get(p)] + [p for p in new if p not in old]
    sets = SETTINGS[name].sets
    assert all(any(p == s or p.startswith(s + ".") for s in sets) for p in changed), (name, changed)
    assert bool(changed) == (name != "amplitude")
    assert loop.sensor.quantizer.mode == "floor"


@pytest.mark.parametrize("unc, sets", [
    (clegg.Uncertainty(q=clegg.Distribution.uniform(1e-6, 3e-6)), ("sensor.quantizer", "sensor.noise.seed")),
    (clegg.Uncertainty(noise_level=clegg.Distribution.uniform(1e-7, 2e-7)),
     ("sensor.noise.level", "sensor.noise.seed")),
    (clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2), noise_seed="fixed"), ("plant",)),
], ids=["q", "noise_level", "gain"])
def test_a_monte_carlo_sample_keeps_every_field_it_does_not_draw(unc, sets):
    from clegg.scale.uncertainty import Nominal, draw, sample_loop
    nominal = Nominal.of(BASE, unc)
    loop = sample_loop(unc, nominal, *draw(unc, nominal, 7, 3))
    old, new = leaves(BASE.fingerprint_parts()), leaves(loop.fingerprint_parts())
    changed = [p for p in old if old[p] != new.get(p)]
    assert changed and all(any(p == s or p.startswith(s + ".") for s in sets) for p in changed), changed
    assert (loop.sensor.quantizer.mode, loop.sensor.noise.kind) == ("floor", "uniform")


PAIRS = ({"k", "rho"}, {"q", "bits"}, {"reset_law", "reset_delta_q"})


@pytest.mark.parametrize("a, b, overlap", [(a, b, {a, b} in PAIRS)
                                           for i, a in enumerate(SETTINGS) for b in list(SETTINGS)[i + 1:]])
def test_only_k_rho_q_bits_and_the_law_pair_set_the_same_thing(a, b, overlap):
    assert SETTINGS[a].overlaps(SETTINGS[b]) == overlap


def test_floor_rows_are_the_floor_loop_and_its_folder_is_not_reused(tmp_path):
    """The rows of a q setting on a truncating quantizer are those of that loop (oracle: the direct
    computation of the loop the row describes), not the rounding quantizer's; a folder computed with
    rounding is refused for floor."""
    floor = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3,
                       clegg.Sensor(clegg.Quantizer(q=1e-6, mode="floor")))
    rnd = floor.with_(sensor=clegg.Sensor(clegg.Quantizer(q=1e-6)))
    f, A = [20.0], 30e-6
    row = sweep(floor, {"q": [2e-6]}, f, A, progress=False).rows[0]
    want = clegg.pseudo_sensitivity(floor.with_(sensor=clegg.Sensor(clegg.Quantizer(q=2e-6, mode="floor"))), f, A)
    other = clegg.pseudo_sensitivity(rnd.with_(sensor=clegg.Sensor(clegg.Quantizer(q=2e-6))), f, A)
    assert row["s_true_db"] == want.s_true_db[0]
    assert abs(other.s_true_db[0] - want.s_true_db[0]) > 1.0  # the two quantizers differ by ~3 dB here
    sweep(rnd, {"q": [2e-6]}, f, A, out=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"different sweep \(sensor differs\)"):
        sweep(floor, {"q": [2e-6]}, f, A, out=tmp_path, progress=False)


# ---------------------------------------------------------------- the same thing twice
@pytest.mark.parametrize("grid, names", [
    ({"k": [2.5], "rho": [0.0]}, ("'k' and 'rho'", "time-regularization hold")),
    ({"rho": [1e-3], "k": [2.5]}, ("'rho' and 'k'", "time-regularization hold")),
    ({"bits": [9], "q": [1e-9]}, ("'bits' and 'q'", "quantization step")),
    ({"q": [1e-9], "bits": [9]}, ("'q' and 'bits'", "quantization step")),
    ({"k": [2.5, 2.5]}, ("grid['k']", "2.5 is given twice")),
    ({"q": [0, 0.0]}, ("grid['q']", "given twice")),
])
def test_a_grid_that_sets_a_thing_twice_is_refused(grid, names):
    with pytest.raises(ValueError) as e:
        sweep(BASE, grid, [20.0], 30e-6, progress=False)
    assert all(n in str(e.value) for n in names), str(e.value)


def stage_file(tmp_path, text=STAGE_TOML, **repl):
    text = text.replace("freqs_hz = [1.0, 1000.0, 40]", "freqs_hz = [100.0, 200.0, 2]")
    for a, b in repl.items():
        text = text.replace(a, b)
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


DESIGN = '[controller]\ntype = "design"\nfc_hz = 150.0\npm_deg = 40.0\n'
CTRL = STAGE_TOML[STAGE_TOML.index("[controller]"):STAGE_TOML.index("[sensor]")]


@pytest.mark.parametrize("repl, names", [
    ({"tr_k = [0, 2.5, 1.0]": "tr_k = [2.5, 2.5]"}, ("study.tr_k", "given twice")),
    ({"tr_k = [0, 2.5, 1.0]": "tr_k = [0, 0.0]"}, ("study.tr_k", "given twice")),
    ({CTRL: DESIGN + "wf = 9000.0\nwf_factor = 5.0\n\n"}, ("controller.wf", "controller.wf_factor")),
    ({CTRL: DESIGN + "a = 2.0\ncglp_share = 0.9\n\n"}, ("controller.a", "controller.cglp_share")),
    ({CTRL: DESIGN + "wr = 800.0\ncglp_share = 0.9\n\n"}, ("controller.wr", "controller.cglp_share")),
    ({"q = 80e-9": 'q = 80e-9\nnoise = "uniform"\nnoise_level = 1e-7',
      "tr_k = [0, 2.5, 1.0]": 'tr_k = [0]\n[uncertainty]\nn = 2\nnoise_level = {dist = "uniform", low = 1e-7, '
                              'high = 2e-7}\nnoise_kind = "gaussian"'}, ("sensor.noise", "uncertainty.noise_kind")),
])
def test_a_study_file_that_sets_a_thing_twice_is_refused(tmp_path, capsys, repl, names):
    p = stage_file(tmp_path, **repl)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(n in err for n in names), err


@pytest.mark.parametrize("call, names", [
    (lambda: clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0, wf=9000.0, wf_factor=5.0),
     ("wf_factor", "wf")),
    (lambda: clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0, a=2.0, cglp_share=0.9), ("cglp_share", "a")),
    (lambda: clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0, wr=800.0, cglp_share=0.9),
     ("cglp_share", "wr")),
    (lambda: clegg.monte_carlo(BASE, clegg.Uncertainty(noise_level=clegg.Distribution.uniform(1e-7, 2e-7),
                                                       noise_kind="gaussian"), [20.0], 30e-6, n=2, progress=False),
     ("noise_kind", "sensor noise")),
    (lambda: clegg.Quantizer(full_scale=1.0, bits=3).with_(q=0.1, bits=4), ("q", "bits")),
])
def test_a_python_call_that_sets_a_thing_twice_is_refused(call, names):
    with pytest.raises(ValueError) as e:
        call()
    assert all(n in str(e.value) for n in names), str(e.value)


# ---------------------------------------------------------------- cost before bookkeeping
# The refusals are O(1) in n: a few probe samples are estimated, nothing of size n is built (a
# regression would allocate gigabytes or run for minutes); 10 s bounds the numba-free estimate
# generously on a loaded 2-core machine (measured 0.3-0.6 s).
HUGE = 10**9
GAIN = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.9, 1.1))


@pytest.mark.parametrize("case", ["monte_carlo", "sweep grid", "study uncertainty.n", "study freqs_hz"])
def test_a_huge_run_is_refused_at_once(tmp_path, capsys, case):
    t0 = time.perf_counter()
    if case == "monte_carlo":
        with pytest.raises(ValueError, match=rf"max_steps: .*n = {HUGE}\)"):
            clegg.monte_carlo(BASE, GAIN, [20.0], 30e-6, n=HUGE, progress=False)
    elif case == "sweep grid":  # 10^9 combinations, not built
        grid = {"gamma": list(np.linspace(0, 0.9, 1000)), "noise_seed": list(range(1000)),
                "noise_level": list(np.linspace(0, 1e-7, 1000))}
        with pytest.raises(ValueError, match="max_steps: .* loop-steps"):
            sweep(BASE, grid, [20.0], 30e-6, progress=False)
    else:
        repl = ({"tr_k = [0, 2.5, 1.0]": 'tr_k = [0]\n[uncertainty]\nn = 1000000000\ngain = {dist = "uniform", '
                                         'low = 0.9, high = 1.1}'} if case == "study uncertainty.n" else
                {"freqs_hz = [100.0, 200.0, 2]": "freqs_hz = [100.0, 200.0, 1000000000]"})
        assert main(["run", str(stage_file(tmp_path, **repl)), "--out", str(tmp_path / "o"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and case.split()[1] in err and "max_steps" in err, err
    # not a speed test: building 10^9 combinations or samples would take hours, checking each
    # setting's values a few seconds (2-10 s on a loaded 2-core machine); the bound separates the two
    assert time.perf_counter() - t0 < 120.0


@pytest.mark.parametrize("what", ["sweep", "monte_carlo"])
def test_a_refused_run_leaves_its_folder_as_it_was(tmp_path, what):
    """Over the budget with resume=False: refused before the folder's finished chunks are removed."""
    f = [100.0]
    if what == "sweep":
        def run(**kw):
            return sweep(BASE, {"q": [1e-6]}, f, 30e-6, out=tmp_path, progress=False, **kw)
    else:
        def run(**kw):
            return clegg.monte_carlo(BASE, GAIN, f, 30e-6, n=2, out=tmp_path, progress=False, **kw)
    run()
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert any(n.startswith("chunk_") for n in before)
    with pytest.raises(ValueError, match="max_steps"):
        run(resume=False, max_steps=10)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


# ---------------------------------------------------------------- disks and exports
ERRNOS = [errno.ENOSPC, errno.EACCES, errno.EROFS, errno.EDQUOT]


def failing_open(code):
    real = open

    def fake(file, mode="r", *a, **k):
        if any(c in mode for c in "wax+"):
            raise OSError(code, os.strerror(code), str(file))
        return real(file, mode, *a, **k)
    return fake


@pytest.mark.parametrize("code", ERRNOS, ids=[errno.errorcode[c] for c in ERRNOS])
@pytest.mark.parametrize("cmd", ["run", "export"])
def test_a_file_that_cannot_be_written_is_one_line(tmp_path, capsys, monkeypatch, cmd, code):
    import clegg.fileio
    p = stage_file(tmp_path, **{"tr_k = [0, 2.5, 1.0]": "tr_k = [2.5]"})
    out = tmp_path / "o"
    monkeypatch.setattr(clegg.fileio, "open", failing_open(code), raising=False)  # every file clegg writes
    argv = ["run", str(p), "--out", str(out), "--quiet"] if cmd == "run" else ["export", str(p), "--out", str(out)]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("clegg: failed: cannot write ") and os.strerror(code) in err, err
    assert not [q for q in out.rglob("*") if q.is_file()]  # nothing half-written


def test_the_write_check_writes_and_syncs(tmp_path, monkeypatch):
    from clegg.fileio import PROBE_BYTES, OutputFolderError, ensure_folder
    written, synced = [], []
    real_write, real_fsync = os.write, os.fsync
    monkeypatch.setattr(os, "write", lambda fd, b: written.append(len(b)) or real_write(fd, b))
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real_fsync(fd))
    ensure_folder(tmp_path / "a")
    assert sum(written) >= PROBE_BYTES and synced

    def full(fd, b):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(os, "write", full)
    with pytest.raises(OutputFolderError, match="cannot write there \\(No space left on device\\)"):
        ensure_folder(tmp_path / "b")
    assert not list((tmp_path / "b").iterdir())  # the probe file is removed


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_write_to_a_full_device_names_the_file(tmp_path, monkeypatch):
    """/dev/full: every write fails with ENOSPC, on a real file descriptor."""
    import clegg.fileio
    from clegg.fileio import OutputWriteError, atomic_write
    real = open
    monkeypatch.setattr(clegg.fileio, "open", lambda f, mode="r", *a, **k:
                        (real("/dev/full", mode.replace("rb+", "wb"), *a, **k) if "w" in mode
                         else real(f, mode, *a, **k)),
                        raising=False)
    with pytest.raises(OutputWriteError) as e:
        atomic_write(tmp_path / "x.json", "{}" * 10000)
    assert e.value.errno == errno.ENOSPC
    assert str(e.value) == f"cannot write {tmp_path / 'x.json'}: No space left on device"
    assert not list(tmp_path.iterdir())


def export(tmp_path, capsys, *args, **repl):
    out = tmp_path / "o"
    rc = main(["export", str(stage_file(tmp_path, **repl)), "--out", str(out), *args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err, out


def test_export_refuses_a_k_the_study_did_not_run(tmp_path, capsys):
    rc, _, err, out = export(tmp_path, capsys, "--k", "3.7")
    assert rc == 2 and err.count("\n") == 1 and "tr_k = [0.0, 1.0, 2.5] only" in err and "add 3.7 to study.tr_k" in err
    assert not out.exists()


def test_export_uses_the_studys_design_crossover(tmp_path, capsys):
    """rho = 1/(2 k f_c) with the study's tr_fc_hz, as the study simulated it."""
    rc, stdout, _, _ = export(tmp_path, capsys, "--k", "2.5", **{"tr_k = [0, 2.5, 1.0]": "tr_k = [0, 2.5, 1.0]\n"
                                                                                        "tr_fc_hz = 100.0"})
    assert rc == 0
    rho = float(stdout.split("rho = ")[1].split(" s")[0])
    assert rho == pytest.approx(1 / (2 * 2.5 * 100.0), rel=1e-6)  # printed to 6 digits


def test_export_refuses_an_unstable_sampled_loop_unless_asked(tmp_path, capsys):
    """At 400 Hz the stage's sampled base-linear loop is unstable (max |z| = 1.753; clegg check: not
    certified): refused in one line; --allow-unstable exports with a warning in the header."""
    slow = {"fs = 10000.0": "fs = 400.0", "freqs_hz = [100.0, 200.0, 2]": "freqs_hz = [10.0, 100.0, 2]"}
    rc, _, err, out = export(tmp_path, capsys, "--k", "0", **slow)
    assert rc == 2 and err.count("\n") == 1 and "UNSTABLE, max |z| = 1.753" in err and "--allow-unstable" in err
    assert not out.exists()
    rc, _, err, out = export(tmp_path, capsys, "--k", "0", "--allow-unstable", **slow)
    assert rc == 0 and "clegg: warning: exporting a controller whose sampled base-linear loop" in err
    header = (out / "reset_ctrl.h").read_text()
    assert "WARNING: with the simulated plant, the sampled base-linear closed loop is UNSTABLE at fs = 400 Hz" in header
    rc, _, _, out = export(tmp_path, capsys, "--k", "0")
    assert rc == 0 and "closed loop is stable (max |z| = 0." in (out / "reset_ctrl.h").read_text()


def test_settings_json_records_the_whole_loop(tmp_path):
    """A truncating quantizer in a study file is in the run's settings.json and its sweep's key."""
    from clegg.studyfile.study_file import run_study
    p = stage_file(tmp_path, **{"q = 80e-9": 'q = 80e-9\nmode = "floor"', "tr_k = [0, 2.5, 1.0]": "tr_k = [0]"})
    out, _ = run_study(p, tmp_path / "o", quiet=True)
    s = json.loads((out / "settings.json").read_text())
    assert s["study_file"]["sensor"]["mode"] == "floor"
    assert s["loop"]["sensor"]["quantizer"] == {"q": 80e-9, "full_scale": None, "bits": None, "mode": "floor"}
    assert json.loads((out / "sweep" / "sweep.json").read_text())["sensor"]["quantizer"]["mode"] == "floor"
