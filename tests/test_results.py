"""Every result type: to_dict(), save/load round trip (bit for bit, .npz and .json), to_pandas() for
the tabular ones, plot() where plottable; SimulationResult as python-control's TimeResponseData.

Each result is made by the public function that returns it, on small inputs (a few frequencies,
a few thousand samples), so the module takes a few seconds once the kernels are compiled.
"""
import dataclasses
import json
import sys
import warnings

import control
import matplotlib
import numpy as np
import pytest
from bad_input_cases import stage

import clegg
from clegg import systems
from clegg.results import Result, ResultFileError, TableResult

matplotlib.use("Agg")


def _stage_loop(**kw):
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, **kw)


def _quantized_mass_loop():
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))


def _identification():
    t, u = clegg.chirp(1000.0, 20.0, 0.5, 50.0, tail=10.0)
    y = control.forced_response(control.tf([100.0], [1.0, 10.0, 100.0]), t, u).outputs
    est = clegg.frf_estimate(u, y, 1000.0)
    m = (est.freqs_hz > 0.5) & (est.freqs_hz < 40)
    return est, clegg.fit_tf(est.freqs_hz[m], est.frf[m], 0, 2)


def _make(kind):
    C, P = systems.stage_controller(), systems.stage_plant()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if kind == "PseudoSensitivity":
            return clegg.pseudo_sensitivity(_quantized_mass_loop(), [20.0, 200.0], 1e-3)
        if kind == "SweepResult":
            return clegg.sweep(_stage_loop(), {"gamma": [0.0, 0.5]}, [100.0, 300.0], 30e-6, progress=False)
        if kind == "SimulationResult":
            t = np.arange(2000) / 10e3
            return clegg.simulate(_quantized_mass_loop(), t, r=1e-3 * np.sin(2 * np.pi * 10 * t))
        if kind == "OpenLoopResult":
            t = np.linspace(0.0, 2.0, 501)
            return clegg.simulate_open_loop(clegg.clegg_integrator(), t, np.sin(2 * np.pi * t))
        if kind == "LoopMargins":
            return clegg.loop_margins(P, C)
        if kind == "HBetaResult":
            return clegg.hbeta(_stage_loop())            # with its SampledStability
        if kind == "ThetaNResult":
            return clegg.theta_n_test(P, C)
        if kind == "SampledStability":
            return _stage_loop().sampled_stability()
        if kind == "ClosedLoopHOSIDF":
            return clegg.closed_loop_hosidf(P, C, [150.0, 1200.0], n_harmonics=7)
        if kind == "DescribingResponse":
            return clegg.describing_response(clegg.cglp(160, 172, 9420, 0.5), [100.0, 1000.0, 5000.0])
        if kind == "DesignResult":
            return clegg.design_cglp_pid(P, 150.0, 40.0)    # holds a ResetController and LoopMargins
        if kind == "TRTuning":
            return clegg.tune_time_regularization(_quantized_mass_loop(), [1, 2.5], [5.0, 150.0], 1e-3)
        if kind == "RobustTRChoice":                        # the robust part of a tuning over a spread
            unc = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.9, 1.1))
            tu = clegg.tune_time_regularization(_quantized_mass_loop(), [2.5], [5.0, 150.0], 1e-3, uncertainty=unc,
                                                n=2, seed=3)
            return tu.robust
        if kind == "FRFEstimate":
            return _identification()[0]
        if kind == "TFFit":
            return _identification()[1]                      # holds a control.TransferFunction
        if kind == "DegradedBand":
            return clegg.degraded_band(_quantized_mass_loop(), 1e-3)
        if kind in ("MonteCarloResult", "SampleTable"):
            unc = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2))
            mc = clegg.monte_carlo(_stage_loop(sensor=clegg.Sensor(clegg.Quantizer(q=80e-9))), unc, [20.0, 150.0],
                                   30e-6, n=3, seed=1, spec=clegg.SpecMask((10, 500), (0, 6)), progress=False)
            return mc if kind == "MonteCarloResult" else mc.samples
        if kind == "MultitoneSensitivity":
            return clegg.multitone_sensitivity(_stage_loop(), [10.0, 30.0], 10e-6)
        if kind == "SetPoint":
            return clegg.point_to_point(100e-6, 5e-3, 0.5, 200.0)
        if kind == "SetpointPerformance":
            return clegg.setpoint_performance(_stage_loop(sensor=clegg.Sensor(clegg.Quantizer(q=10e-9))),
                                              clegg.scan(5e-3, 50e-6, 0.5, 200.0), t_after=0.05)
        if kind == "SynthesisResult":                     # one design, no certificate asked: improved=False
            return clegg.synthesize(P, fs=10e3, sensor=clegg.Sensor(clegg.Quantizer(q=80e-9)), amplitude=30e-6,
                                    freqs_hz=[40.0], fc_hz=150.0, pm_deg=40.0, gamma=[0.0], cglp_share=[0.5],
                                    wi_factor=[10.0], wf_factor=[10.0], k=[0.0], n_simulate=1,
                                    require_certificate=False)
        if kind == "CumulativePSD":
            return clegg.error_cpsd(clegg.Loop(systems.stage_plant(), C, 10e3,
                                               clegg.Sensor(noise=clegg.uniform_noise(700e-9, seed=1))), 0.5)
        if kind in ("SignalRanges", "WordLengthChoice"):          # holds a FixedPoint and the ranges
            ch = clegg.choose_fixed_point(_stage_loop(), [150.0], 30e-6, word_bits=24)
            return ch if kind == "WordLengthChoice" else ch.ranges
    raise AssertionError(kind)


RESULT_TYPES = ["PseudoSensitivity", "SweepResult", "SimulationResult", "OpenLoopResult", "LoopMargins",
                "HBetaResult", "ThetaNResult", "SampledStability", "ClosedLoopHOSIDF", "DescribingResponse",
                "DesignResult", "TRTuning", "RobustTRChoice", "FRFEstimate", "TFFit", "DegradedBand", "CumulativePSD",
                "MonteCarloResult", "SampleTable", "MultitoneSensitivity", "SetPoint", "SetpointPerformance",
                "SynthesisResult", "SignalRanges", "WordLengthChoice"]
TABULAR = {"MultitoneSensitivity",
           "PseudoSensitivity", "SweepResult", "SimulationResult", "OpenLoopResult", "LoopMargins", "ThetaNResult",
           "ClosedLoopHOSIDF", "DescribingResponse", "TRTuning", "FRFEstimate", "DegradedBand", "CumulativePSD",
           "MonteCarloResult", "SampleTable", "SynthesisResult"}
PLOTTABLE = (TABULAR - {"SampleTable"}) | {"DesignResult", "SetpointPerformance"}


@pytest.fixture(scope="module")
def results():
    return {k: _make(k) for k in RESULT_TYPES}


def assert_same(a, b, where="result"):
    """Deep, exact equality: same types, dtypes, shapes and bits (NaN where NaN)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where          # bit for bit, NaN payloads included
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, control.TransferFunction):
        assert isinstance(b, control.TransferFunction), where
        assert_same(np.asarray(a.num[0][0]), np.asarray(b.num[0][0]), where + ".num")
        assert_same(np.asarray(a.den[0][0]), np.asarray(b.den[0][0]), where + ".den")
    elif isinstance(a, dict):
        assert type(b) is dict and list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def test_every_exported_result_type_is_covered():
    exported = {n for n in clegg.__all__ if isinstance(getattr(clegg, n), type)
                and issubclass(getattr(clegg, n), Result)}
    assert exported == set(RESULT_TYPES)
    assert {n for n in exported if issubclass(getattr(clegg, n), TableResult)} == TABULAR


@pytest.mark.parametrize("kind", RESULT_TYPES)
@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_round_trip_is_exact(results, kind, suffix, tmp_path):
    res = results[kind]
    path = res.save(tmp_path / f"{kind}{suffix}")
    assert path.name == f"{kind}{suffix}"
    back = getattr(clegg, kind).load(path)
    assert_same(res, back, kind)
    assert json.loads(json.dumps(back.to_dict(), allow_nan=True)) is not None
    assert not list(tmp_path.glob(".*.tmp"))              # written atomically: no temporary left


@pytest.mark.parametrize("kind", RESULT_TYPES)
def test_to_dict_is_plain_data(results, kind):
    d = results[kind].to_dict()
    text = json.dumps(d, allow_nan=True)                  # raises on anything but plain data
    assert isinstance(d, dict) and len(text) > 20


def test_load_refuses_another_type_and_other_files(results, tmp_path):
    path = results["LoopMargins"].save(tmp_path / "m")
    assert path.suffix == ".npz"
    with pytest.raises(ResultFileError, match="holds a LoopMargins, not a ThetaNResult"):
        clegg.ThetaNResult.load(path)
    assert isinstance(Result.load(path), clegg.LoopMargins)  # the base class reads any result
    (tmp_path / "x.json").write_text('{"a": 1}')
    with pytest.raises(ResultFileError, match="not a clegg result"):
        clegg.LoopMargins.load(tmp_path / "x.json")
    (tmp_path / "bad.json").write_text(json.dumps({"format": "clegg-result", "version": 2,
                                                   "type": "os:system", "fields": {}}))
    with pytest.raises(ResultFileError, match="not a clegg result type"):
        Result.load(tmp_path / "bad.json")
    # save writes every field: a file without one is refused, naming it (a field with a default too)
    head = json.loads(results["PseudoSensitivity"].save(tmp_path / "ps.json").read_text())
    del head["fields"]["label"]
    (tmp_path / "ps.json").write_text(json.dumps(head, allow_nan=True))
    with pytest.raises(ResultFileError, match=r"ps.json: PseudoSensitivity field 'label' is missing$"):
        clegg.PseudoSensitivity.load(tmp_path / "ps.json")


def _dataclass_names(value):
    """Every ``"__dataclass__"`` name in a saved header, nested ones included."""
    if isinstance(value, dict):
        own = [value["__dataclass__"]] if "__dataclass__" in value else []
        return own + [n for v in value.values() for n in _dataclass_names(v)]
    if isinstance(value, list):
        return [n for v in value for n in _dataclass_names(v)]
    return []


@pytest.mark.parametrize("kind", ["MonteCarloResult", "SweepResult", "LoopMargins"])
def test_a_saved_file_names_classes_not_modules(results, kind, tmp_path):
    """The header names each type, nested ones too, by its class name alone: no module path."""
    head = json.loads(results[kind].save(tmp_path / "r.json").read_text())
    names = [head["type"]] + _dataclass_names(head["fields"])
    assert head["type"] == kind and head["version"] == 2
    assert all("." not in n and ":" not in n for n in names), names
    assert "clegg." not in json.dumps(head)


def test_a_saved_file_survives_moving_its_class(results, tmp_path, monkeypatch):
    """Moving a result type to another module (here: its ``__module__`` changed after saving, and
    the old module no longer holding it) keeps the file readable."""
    res = results["LoopMargins"]
    path = res.save(tmp_path / "m.npz")
    old = sys.modules[clegg.LoopMargins.__module__]
    monkeypatch.setattr(clegg.LoopMargins, "__module__", "clegg.elsewhere.moved")
    monkeypatch.delattr(old, "LoopMargins")
    monkeypatch.setitem(sys.modules, "clegg.elsewhere.moved", type(sys)("clegg.elsewhere.moved"))
    monkeypatch.setattr(sys.modules["clegg.elsewhere.moved"], "LoopMargins", clegg.LoopMargins, raising=False)
    assert_same(res, clegg.LoopMargins.load(path), "LoopMargins")


def test_a_file_naming_a_module_path_is_refused(results, tmp_path):
    """Types are named by class name only: a ``"module:Class"`` name is no clegg type."""
    res = results["LoopMargins"]
    head = json.loads(res.save(tmp_path / "m.json").read_text())
    head.update(type="clegg.margins:LoopMargins")
    (tmp_path / "m.json").write_text(json.dumps(head, allow_nan=True))
    with pytest.raises(clegg.ResultFileError, match="not a clegg result type"):
        clegg.LoopMargins.load(tmp_path / "m.json")


def test_no_two_saved_types_share_a_name():
    """The registry is keyed on class names: every dataclass of the package has its own."""
    import importlib
    import pkgutil

    from clegg.results import saved_types
    for m in pkgutil.walk_packages(clegg.__path__, "clegg."):
        importlib.import_module(m.name)
    registry = saved_types()
    assert "LoopMargins" in registry and "ResetController" in registry
    assert {k: v for k, v in registry.items() if len(v) > 1} == {}


def test_saving_a_foreign_dataclass_is_refused(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Foreign(Result):
        x: float = 1.0
    with pytest.raises(TypeError, match="cannot save a .*Foreign"):
        Foreign().save(tmp_path / "f.json")


@pytest.mark.parametrize("kind", sorted(TABULAR))
def test_to_pandas(results, kind):
    res = results[kind]
    df = res.to_pandas()
    rows = {"SweepResult": lambda: len(res), "TRTuning": lambda: len(res.k), "SimulationResult": lambda: res.t.size,
            "OpenLoopResult": lambda: res.t.size, "LoopMargins": lambda: res.omega.size,
            "ThetaNResult": lambda: res.omega.size, "DescribingResponse": lambda: res.omega.size,
            "SampleTable": lambda: len(res),
            "SynthesisResult": lambda: len(res.candidates)}   # MonteCarloResult: its rows(), one per frequency
    assert len(df) == rows.get(kind, lambda: res.freqs_hz.size)() > 0
    first = {"SweepResult": "gamma", "TRTuning": "k", "SimulationResult": "t", "OpenLoopResult": "t",
             "LoopMargins": "omega", "ThetaNResult": "omega", "DescribingResponse": "omega",
             "SampleTable": "sample", "SynthesisResult": "gamma"}.get(kind, "freq_hz")
    assert df.columns[0] == first


def test_to_pandas_values(results):
    ps = results["PseudoSensitivity"]
    df = ps.to_pandas()
    np.testing.assert_array_equal(df["s_meas_db"].to_numpy(), ps.s_meas_db)
    cl = results["ClosedLoopHOSIDF"]
    np.testing.assert_array_equal(cl.to_pandas()["s_z1"].to_numpy(), cl.s_z1)
    dr = results["DescribingResponse"]
    np.testing.assert_array_equal(dr.to_pandas()["h3"].to_numpy(), dr.hosidf[3])


def test_to_pandas_without_pandas_says_how_to_get_it(results, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"pip install 'clegg\[pandas\]'"):
        results["LoopMargins"].to_pandas()


@pytest.mark.parametrize("kind", sorted(PLOTTABLE))
def test_plot_returns_a_figure(results, kind):
    import matplotlib.pyplot as plt
    fig = results[kind].plot()
    assert isinstance(fig, matplotlib.figure.Figure) and fig.axes and fig.axes[0].has_data()
    plt.close(fig)


def test_sweep_plot_draws_one_curve_per_setting(results):
    import matplotlib.pyplot as plt
    res = results["SweepResult"]
    fig = res.plot()
    lines = fig.axes[0].get_lines()
    assert [ln.get_label() for ln in lines] == ["gamma = 0", "gamma = 0.5"]
    np.testing.assert_array_equal(lines[1].get_ydata(), res.select(gamma=0.5).column("s_meas_db"))
    plt.close(fig)


def test_simulation_result_as_python_control_time_response():
    """Oracle: python-control's own forced response of the same linear loop. With gamma = 1 the
    CgLp's reset changes no state, so the loop is its base-linear one; the continuous mode
    (matrix exponentials, input linear between samples) and ``forced_response`` (same input
    interpolation) agree to round-off: 1e-9 of the peak, observed ~1e-12."""
    C = clegg.cglp_pid(K=16.41, wi=94.25, wd=529.2, wt=1679, wr_alpha=697.6, wr=812.1, wf=9420, gamma=1.0)
    P = systems.stage_plant()
    loop = clegg.Loop(P, C, 10e3)
    t = np.arange(1500) / 10e3
    r = 1e-6 * np.sin(2 * np.pi * 50 * t)
    res = clegg.simulate(loop, t, r, mode="continuous")
    resp = res.to_timeresponse()
    assert isinstance(resp, control.TimeResponseData)
    assert resp.output_labels == ["y", "y_meas", "u", "e_meas"] and resp.input_labels == ["r"]
    L = C.base_linear() * P
    ref_y = control.forced_response(control.feedback(L, 1), t, r)
    ref_u = control.forced_response(control.feedback(C.base_linear(), P), t, r)
    np.testing.assert_array_equal(resp.time, ref_y.time)
    np.testing.assert_array_equal(resp.inputs[0], r)
    y, u = resp.outputs[0], resp.outputs[2]
    assert np.max(np.abs(y - ref_y.outputs)) < 1e-9 * np.max(np.abs(ref_y.outputs))
    assert np.max(np.abs(u - ref_u.outputs)) < 1e-9 * np.max(np.abs(ref_u.outputs))
    np.testing.assert_array_equal(resp.outputs[3], r - res.y_meas)
    df = resp.to_pandas()                              # python-control's own API works on it
    assert list(df.columns[:3]) == ["time", "r", "y"] and len(df) == t.size
    assert resp.success
    # unpacks as python-control's SISO TimeResponseData does: (time, outputs)
    t_ref, y_ref = ref_y
    t_res, y_res = res
    np.testing.assert_array_equal(t_res, t_ref)
    assert np.max(np.abs(y_res - y_ref)) < 1e-9 * np.max(np.abs(y_ref))
    assert y_res is res.y and len(list(res)) == len(list(ref_y)) == 2


def test_a_diverged_run_says_so_in_its_time_response():
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller().scaled(-1.0), 10e3)
    t = np.arange(3000) / 10e3
    with pytest.warns(clegg.DivergenceWarning):
        res = clegg.simulate(loop, t, r=1e-6)
    resp = res.to_timeresponse()
    assert res.diverged and not resp.success and "diverged" in resp.message


# ---------------------------------------------------------------- bad result files
def _margins():
    return clegg.loop_margins(stage())


def _saved(tmp, suffix=".npz", of=_margins):
    return of().save(tmp / f"m{suffix}")


def _truncated(tmp, suffix):
    p = _saved(tmp, suffix)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return p


def _rewritten(tmp, text):
    p = tmp / "r.json"
    p.write_text(text)
    return p


def _ro_folder(tmp):
    import os
    if os.geteuid() == 0:  # root writes through permission bits: a file system that refuses
        return "/proc"
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o500)
    return d


def load(cls, make):
    return lambda tmp: (lambda: getattr(clegg, cls).load(make(tmp)))


def save(make):
    return lambda tmp: (lambda: _margins().save(make(tmp)))


RESULT_FILES = [
    ("load a missing file", load("LoopMargins", lambda t: t / "none.npz"), ResultFileError,
     r"none.npz: cannot read \(No such file"),
    ("load a folder", load("LoopMargins", lambda t: t), ResultFileError, "cannot read"),
    ("load another type", load("HBetaResult", _saved), ResultFileError, "holds a LoopMargins, not a HBetaResult"),
    ("load another type (json)", load("MonteCarloResult", lambda t: _saved(t, ".json")), ResultFileError,
     "holds a LoopMargins, not a MonteCarloResult"),
    ("load a truncated .npz", load("LoopMargins", lambda t: _truncated(t, ".npz")), ResultFileError,
     r"m.npz: .*damaged"),
    ("load a truncated .json", load("LoopMargins", lambda t: _truncated(t, ".json")), ResultFileError,
     "m.json: neither an .npz nor a JSON file"),
    ("load an empty file", load("LoopMargins", lambda t: _rewritten(t, "")), ResultFileError,
     "r.json: neither an .npz nor a JSON file"),
    ("load JSON without a type", load("LoopMargins", lambda t: _rewritten(t, '{"format": "clegg-result"}')),
     ResultFileError, r"r.json: .*(type|fields|version)"),
    ("load JSON of a foreign type", load("LoopMargins", lambda t: _rewritten(
        t, '{"format": "clegg-result", "version": 2, "type": "os:system", "fields": {}}')),
     ResultFileError, "not a clegg result type"),
    ("load JSON of a missing clegg type", load("LoopMargins", lambda t: _rewritten(
        t, '{"format": "clegg-result", "version": 2, "type": "clegg.nothere:X", "fields": {}}')),
     ResultFileError, r"r.json: holds 'clegg.nothere:X'"),
    ("load JSON of an unknown type name", load("LoopMargins", lambda t: _rewritten(
        t, '{"format": "clegg-result", "version": 2, "type": "NoSuchResult", "fields": {}}')),
     ResultFileError, r"r.json: holds 'NoSuchResult', which is not a clegg result type"),
    ("load JSON with a damaged field", load("LoopMargins", lambda t: _rewritten(
        t, '{"format": "clegg-result", "version": 2, "type": "LoopMargins", "fields": {"wc": {"a": 1,'
           ' "b": 2}}}')), ResultFileError, "r.json"),
    ("load JSON version 99", load("LoopMargins", lambda t: _rewritten(
        t, '{"format": "clegg-result", "version": 99, "type": "LoopMargins", "fields": {}}')),
     ResultFileError, "of version 2"),
    ("load JSON a list", load("LoopMargins", lambda t: _rewritten(t, "[1, 2]")), ResultFileError,
     "r.json: not a clegg result file"),
    ("load a path a number", lambda t: (lambda: clegg.LoopMargins.load(3)), TypeError, "path must be a path"),
    ("load an .npz of arrays only", load("MonteCarloResult", lambda t: _arrays_only(t)), ResultFileError,
     "a.npz: not a clegg result file"),
    ("load a zip of no arrays", load("LoopMargins", lambda t: _zip(t)), ResultFileError, "not a clegg result"),
    ("save into a missing folder", save(lambda t: t / "no" / "m.npz"), ResultFileError,
     r"m.npz: cannot write \(no folder"),
    ("save over a folder", save(lambda t: (t / "d.npz").mkdir() or t / "d.npz"), ResultFileError,
     "d.npz: cannot write .*folder"),
    ("save into an unwritable folder", save(lambda t: f"{_ro_folder(t)}/m.json"), ResultFileError,
     "m.json: cannot write"),
    ("save a path a number", lambda t: (lambda: _margins().save(3)), TypeError, "path must be a path"),
    ("to_timeresponse", lambda t: (lambda: clegg.simulate(stage(), np.arange(10) / 1e4, r=1e-6).to_timeresponse()),
     None, None),
]


def _arrays_only(tmp):
    """An .npz of NumPy's own ``savez``: arrays and a ``meta`` entry, no clegg header."""
    import json
    p = tmp / "a.npz"
    np.savez(p, meta=np.array(json.dumps({"n": 1})), freqs_hz=np.array([1.0]))
    return p


def _zip(tmp):
    import zipfile
    p = tmp / "z.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("readme.txt", "hello")
    return p


@pytest.mark.parametrize("make, exc, match", [c[1:] for c in RESULT_FILES], ids=[c[0] for c in RESULT_FILES])
def test_result_file_case(tmp_path, make, exc, match):
    call = make(tmp_path)
    if exc is None:
        call()
    else:
        with pytest.raises(exc, match=match):
            call()


# ----------------------------------------------------------------------------- summaries and truth values
#: What each summary must name (words, and headline attributes whose value it shows).
HEADLINES = {
    "LoopMargins": ("fc_hz", "pm_deg", "gm_db", "ms"), "SweepResult": ("settings", "peak s_meas_db", "diverged"),
    "MonteCarloResult": ("peak S_sigma", "diverged", "n"), "TRTuning": ("recommended_k", "helps"),
    "DesignResult": ("met", "fc_hz", "pm_deg"), "HBetaResult": ("verdict", "reason"),
    "ThetaNResult": ("verdict", "reason"), "SampledStability": ("stable", "max_abs_z"),
    "SimulationResult": ("n_resets", "diverged", "samples"), "PseudoSensitivity": ("frequencies", "peak_db"),
    "RobustTRChoice": ("recommended_k", "nominal_k"), "TFFit": ("rel_error",), "DegradedBand": ("intervals",),
    "SynthesisResult": ("improved", "objective_db", "start_objective_db"),
}


@pytest.mark.parametrize("kind", RESULT_TYPES)
def test_repr_is_a_short_summary(results, kind):
    from clegg.results import REPR_MAX_CHARS
    res = results[kind]
    text = repr(res)
    assert text.startswith(kind) and len(text) <= REPR_MAX_CHARS == 2000
    assert "array(" not in text and "[[" not in text            # never an array's values
    for word in HEADLINES.get(kind, ()):
        assert word in text, (kind, word, text)
    for name in HEADLINES.get(kind, ()):                        # headline attributes show their values
        value = getattr(res, name, None)
        if isinstance(value, float) and np.isfinite(value):
            assert f"{name}={value:.4g}" in text, (name, text)


def test_repr_of_a_large_sweep_stays_short(results):
    """A sweep of 40,000 rows (its dataclass repr would be megabytes): a few lines naming its size."""
    from clegg.results import REPR_MAX_CHARS
    res = results["SweepResult"]
    big = clegg.SweepResult(res.rows * 10000, res.grid, res.freqs_hz)
    text = repr(big)
    assert len(text) <= REPR_MAX_CHARS and text.count("\n") < 8 and f"{len(big.rows)} rows" in text
    peak = max(r["s_meas_db"] for r in res.rows)
    assert f"peak s_meas_db = {peak:.4g} dB" in text
    html = big._repr_html_()
    assert html.count("<tr>") == 1 + 12 + 1 and f"{len(big.rows)} rows" in html   # header, 12 rows, "..."


def test_loop_repr_is_a_summary():
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)),
                      time_regularization=clegg.TimeRegularization(1e-3))
    text = repr(loop)
    assert text.splitlines() == [
        "Loop (fs = 10000 Hz, delay 0 samples, reset coordinates 'tustin')",
        "  controller: CgLp-PID, 4 states (1 resetting)",
        "  plant: 2 states",
        "  sensor: quantizer q = 9.766e-06 (round)",
        "  time regularization: rho = 0.001 s, a hold of 10 samples"]


@pytest.mark.parametrize("kind", ["SweepResult", "MonteCarloResult", "LoopMargins", "PseudoSensitivity"])
def test_html_view_is_a_table(results, kind):
    res = results[kind]
    html = res._repr_html_()
    n = len(res.rows) if kind == "SweepResult" else len(res.to_pandas())
    assert html.startswith("<div>") and "<table" in html and f"{n} rows" in html
    assert html.count("<tr>") == 1 + min(n, 12) + (n > 12) and kind in html


def test_truth_value_is_the_verdict_or_refused():
    """Two-valued verdicts give bool(); three-valued ones (certified / not certified / undecided)
    refuse it, naming the field to use."""
    stage = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 400.0)
    assert not stage.sampled_stability() and not stage.sampled_stability().stable      # unstable at 400 Hz
    assert stage.with_(fs=10e3).sampled_stability()
    hb = clegg.hbeta(systems.stage_plant(), systems.stage_controller())
    th = clegg.theta_n_test(systems.mass_plant(), systems.mass_controller())
    assert hb.certified and not th.certified and th.verdict == "not certified"
    for res in (hb, th):
        with pytest.raises(TypeError, match=r"ambiguous .*use result\.certified .* or result\.verdict"):
            bool(res)
    d = clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0)
    assert d.met and d and not dataclasses.replace(d, problems=("phase margin not met",))


def test_truth_value_of_tr_tuning_is_helps(results):
    tu = results["TRTuning"]
    assert bool(tu) is tu.helps is (tu.recommended_k is not None)


def test_unlabelled_curves_are_named_after_their_loop(results):
    import matplotlib.pyplot as plt

    from clegg.plotting import plot_monte_carlo, plot_pseudo_sensitivity
    ps = results["PseudoSensitivity"]                 # the quantized mass loop, no TR, A = 1 mm, no label
    fig = plot_pseudo_sensitivity([ps, ps])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[:2] == ["CgLp-PID, no TR, q = 9.77e-06, A = 0.001"] * 2
    # then one entry per marking drawn: the floor with its value (never as text over the curves)
    assert labels[2].startswith("floor Q/A") and not fig.axes[0].texts
    mc = results["MonteCarloResult"]
    fig2 = plot_monte_carlo([mc])
    labels = [t.get_text() for t in fig2.axes[0].get_legend().get_texts()]
    assert labels[0].startswith("CgLp-PID, no TR, q = 8e-08, A = 3e-05: median")
    assert not any("result" in t for t in labels)
    plt.close("all")


def test_rad_per_s_plots_offer_hz(results):
    import matplotlib.pyplot as plt
    m = results["LoopMargins"]
    fig = m.plot(hz=True)
    line = fig.axes[0].get_lines()[0]
    np.testing.assert_allclose(line.get_xdata(), m.omega / (2 * np.pi))
    assert fig.axes[2].get_xlabel() == "f [Hz]" and m.plot().axes[2].get_xlabel() == r"$\omega$ [rad/s]"
    assert results["DescribingResponse"].plot(hz=True).axes[1].get_xlabel() == "f [Hz]"
    assert results["ThetaNResult"].plot(hz=True).axes[0].get_xlabel() == "f [Hz]"
    with pytest.raises(TypeError, match="hz must be True"):
        m.plot(hz="yes")
    plt.close("all")


def test_cumulative_psd_axis_in_the_prefixed_squared_unit(results):
    import matplotlib.pyplot as plt

    from clegg.plotting import plot_cpsd
    r = results["CumulativePSD"]
    fig = plot_cpsd([r])
    ax = fig.axes[0]
    # the axis unit follows the rms's prefix: an error of ~100 nm rms is drawn in nm^2, not 1e-14 m^2
    prefix = clegg.plotting.with_prefix(r.rms).split()[1][:-1]
    factor = {"": 1.0, "m": 1e-3, "u": 1e-6, "n": 1e-9, "p": 1e-12}[prefix]
    assert ax.get_ylabel() == f"cumulative PSD [{prefix}m$^2$]"
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), r.cpsd[1:] / factor**2)
    # the last value is the mean square: rms^2 in the axis unit
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata()[-1], (r.rms / factor) ** 2, rtol=1e-9)
    plt.close("all")


def test_every_saved_result_loads_in_a_new_process(results, tmp_path):
    # a new interpreter has loaded only what `import clegg` loads (nothing, lazily): a file holding a
    # ResetController or a Sensor must still load through the result's class alone
    import os
    import subprocess
    from pathlib import Path
    for kind in RESULT_TYPES:
        results[kind].save(tmp_path / f"{kind}.npz")
    code = ("import pathlib, sys, clegg\n"
            "for kind in sys.argv[2:]:\n"
            "    r = getattr(clegg, kind).load(pathlib.Path(sys.argv[1]) / f'{kind}.npz')\n"
            "    assert type(r).__name__ == kind, kind\n"
            "print('ok')\n")
    script = tmp_path / "load_all.py"
    script.write_text(code)
    src = str(Path(__file__).resolve().parents[1] / "src")
    run = subprocess.run([sys.executable, str(script), str(tmp_path), *RESULT_TYPES], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": src}, timeout=600)
    assert run.stdout.strip() == "ok", run.stderr[-2000:]
