"""Bad inputs to the newer public API and command line, one row per case.

Monte Carlo, uncertainty, spec masks, Dask, result files, the one argument shape of the loop
analyses, parallelism arguments, the ``[uncertainty]`` study-file section, the C export and the
quantizer. Each Python row is ``(id, call, exception type, regex of the message)``: the message
names the argument, the value and what is allowed. Each command-line row is ``(id, how to make
the arguments, exit code, substrings of the one stderr line)``. Adding a case is adding a row.
Nothing here runs a long simulation: the calls are refused before any work, or run one sample
at one frequency.
"""


import control
import numpy as np
import pytest
from study_texts import study

import clegg
from clegg import Distribution, Uncertainty, systems
from clegg.cli import main
from clegg.results import ResultFileError

#: An address where nothing listens (port 1), and a short connection timeout (s).
NOWHERE = "tcp://127.0.0.1:1"


def _stage():
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)


def _unc():
    return Uncertainty(gain=Distribution.uniform(0.8, 1.2))


def mc(**kw):
    """``monte_carlo`` of the stage with one sample at one frequency, ``kw`` overriding."""
    args = dict(loop=_stage(), uncertainty=_unc(), freqs_hz=[50.0], amplitude=30e-6, n=1, progress=False)
    args.update(kw)
    return lambda: clegg.monte_carlo(args.pop("loop"), args.pop("uncertainty"), args.pop("freqs_hz"),
                                     args.pop("amplitude"), **args)


_RESULT = {}


def _mc_result():
    """One small MonteCarloResult (computed once)."""
    if "mc" not in _RESULT:
        _RESULT["mc"] = clegg.monte_carlo(_stage(), _unc(), [50.0], 30e-6, n=2, progress=False)
    return _RESULT["mc"]


def tune(**kw):
    args = dict(k_grid=[2.5], freqs_hz=[50.0], amplitude=30e-6)
    args.update(kw)
    return lambda: clegg.tune_time_regularization(_stage(), args.pop("k_grid"), args.pop("freqs_hz"),
                                                  args.pop("amplitude"), **args)


def sweep(**kw):
    args = dict(grid={"q": [0.0]}, progress=False)
    args.update(kw)
    return lambda: clegg.sweep(_stage(), args.pop("grid"), [50.0], 30e-6, **args)


def ps(**kw):
    return lambda: clegg.pseudo_sensitivity(_stage(), [50.0], 30e-6, **kw)


def ps_at(freqs_hz, amplitude=30e-6, **kw):
    return lambda: clegg.pseudo_sensitivity(_stage(), freqs_hz, amplitude, **kw)


def _fit_data():
    """40 points of 3 / (s^2 + 2 s + 100) on 0.5-20 Hz: an FRF ``fit_tf`` fits."""
    f = np.linspace(0.5, 20.0, 40)
    s = 2j * np.pi * f
    return f, 3.0 / (s**2 + 2 * s + 100)


def dask(address, **kw):
    def call():
        with clegg.dask_executor(address, **kw):
            pass
    return call


def _after_bad_addresses():
    """Two malformed addresses, then an unreachable one: each its own ClusterError, fast (a failed
    ``Client`` that left Dask's event loop broken would make the third call hang 10 s, then assert)."""
    for a in ("foo://127.0.0.1:1", "not a url::"):
        with pytest.raises(clegg.ClusterError):
            dask(a, timeout=1)()
    dask(NOWHERE, timeout=1)()


def analysis(name, *args, **kw):
    def call():
        return getattr(clegg, name)(*[a() if callable(a) and not isinstance(a, type) else a for a in args], **kw)
    return call


P, C, L = systems.stage_plant, systems.stage_controller, _stage

API = [
    # ------------------------------------------------ monte_carlo
    ("mc loop not a Loop", mc(loop="stage"), TypeError, "loop must be a clegg.Loop, got str"),
    ("mc uncertainty a dict", mc(uncertainty={"gain": 1}), TypeError, "uncertainty must be a clegg.Uncertainty"),
    ("mc n = 0", mc(n=0), ValueError, "n must be >= 1, got 0"),
    ("mc n = 2.0", mc(n=2.0), TypeError, "n must be an integer, got 2.0"),
    ("mc n = True", mc(n=True), TypeError, "n must be an integer, got True"),
    ("mc seed = -1", mc(seed=-1), ValueError, "seed must be >= 0, got -1"),
    ("mc seed = 'a'", mc(seed="a"), TypeError, "seed must be an integer"),
    ("mc which = 'both'", mc(which="both"), ValueError, r"which must be one of \['meas', 'true'\], got 'both'"),
    ("mc percentiles = 101", mc(percentiles=[50, 101]), ValueError, r"percentiles must be finite, >= 0 and <= 100, got \[101.0\]"),
    ("mc percentiles = []", mc(percentiles=[]), ValueError, "percentiles must not be empty"),
    ("mc percentiles a number", mc(percentiles=50), TypeError, "percentiles must be a sequence of numbers in "
                                                               r"\[0, 100\], got 50"),
    ("mc percentiles a string", mc(percentiles="50"), TypeError, "percentiles must be a sequence of numbers"),
    ("mc percentiles nan", mc(percentiles=[np.nan]), ValueError, r"percentiles must be finite, .*got \[nan\]"),
    ("mc chunk = 0", mc(chunk=0), ValueError, "chunk must be >= 1, got 0"),
    ("mc chunk = 1.5", mc(chunk=1.5), TypeError, "chunk must be an integer"),
    ("mc block = 0", mc(block=0), ValueError, "block must be >= 1"),
    ("mc resume = 'no'", mc(resume="no"), TypeError, "resume must be True or False"),
    ("mc progress = 1", mc(progress=1), TypeError, "progress must be True or False"),
    ("mc max_steps = 0", mc(max_steps=0), ValueError, "max_steps must be > 0"),
    ("mc max_steps below the work", mc(max_steps=1000), ValueError, "max_steps"),
    ("mc freqs above Nyquist", mc(freqs_hz=[6000.0]), ValueError, "freqs_hz"),
    ("mc freqs empty", mc(freqs_hz=[]), ValueError, "freqs_hz must not be empty"),
    ("mc freqs negative", mc(freqs_hz=[-5.0]), ValueError, "freqs_hz must be finite and > 0"),
    ("mc amplitude = 0", mc(amplitude=0.0), ValueError, "amplitude"),
    ("mc amplitude = 'x'", mc(amplitude="x"), TypeError, "amplitude"),
    ("mc label = 3", mc(label=3), TypeError, "label must be a string, got 3"),
    ("mc out a number", mc(out=3), TypeError, "out must be a path"),
    ("mc out an existing file", lambda: mc(out=__file__)(), ValueError, "is a file, not a folder"),
    ("mc executor not an Executor", mc(executor="dask"), TypeError, "executor must be a concurrent.futures.Executor"),
    ("mc spec a string", mc(spec="low"), TypeError, "spec must be a SpecMask, a number"),
    ("mc spec nan", mc(spec=np.nan), ValueError, "spec must be a finite number"),
    ("mc spec unsorted", mc(spec=([100.0, 10.0], [0.0, -20.0])), ValueError, "spec freqs_hz must be increasing"),
    ("mc spec mismatched", mc(spec=([10.0, 100.0], [0.0])), ValueError, r"one max_db per frequency \(2\), got 1"),
    ("mc spec strings", mc(spec=("10", "0")), TypeError, r"spec freqs_hz must be frequencies .*got strings \('10',\)"),
    ("mc spec three parts", mc(spec=([10.0], [0.0], [1.0])), TypeError, "pair"),
    ("mc spec zero frequency", mc(spec=([0.0, 100.0], [0.0, 0.0])), ValueError, "spec freqs_hz must be finite and > 0"),
    ("mc spec a 2-D bound", mc(spec=([10.0, 100.0], [[0.0, 1.0]])), ValueError, "max_db"),
    ("mc steady a dict", mc(steady={"rtol": 1}), TypeError, "steady"),
    # ------------------------------------------------ Distribution and Uncertainty
    ("normal std < 0", lambda: Distribution.normal(1.0, -0.1), ValueError, "std must be >= 0, got -0.1"),
    ("normal mean 'a'", lambda: Distribution.normal("a", 0.1), TypeError, "mean must be a real number, got 'a'"),
    ("normal inf mean", lambda: Distribution.normal(np.inf, 0.1), ValueError, "mean must be a finite number"),
    ("uniform high < low", lambda: Distribution.uniform(1.2, 0.8), ValueError, "high must be >= low"),
    ("lognormal median 0", lambda: Distribution.lognormal(0.0, 0.1), ValueError, "median must be > 0"),
    ("lognormal sigma < 0", lambda: Distribution.lognormal(1.0, -1.0), ValueError, "sigma must be >= 0"),
    ("fixed None", lambda: Distribution.fixed(None), TypeError, "value must be a real number, got None"),
    ("relative = 'yes'", lambda: Distribution.fixed(1.0, relative="yes"), TypeError, "relative must be True or False"),
    ("relative = 1", lambda: Distribution.normal(1.0, 0.1, relative=1), TypeError, "relative must be True or False"),
    ("kind unknown", lambda: Distribution("beta", (1, 2)), ValueError, r"kind must be one of .*got 'beta'"),
    ("params a number", lambda: Distribution("normal", 1.0), ValueError, r"needs the parameters \(mean, std\)"),
    ("Uncertainty gain a number", lambda: Uncertainty(gain=1.1), TypeError, "uncertainty.gain must be a "
                                                                           "clegg.Distribution or a dict"),
    ("Uncertainty dict without dist", lambda: Uncertainty(gain={"low": 1}), TypeError, "uncertainty.gain"),
    ("Uncertainty dict extra key", lambda: Uncertainty(gain={"dist": "uniform", "low": 0.8, "high": 1.2, "mean": 1}),
     ValueError, "uncertainty.gain: a uniform distribution takes low, high"),
    ("Uncertainty noise_seed", lambda: Uncertainty(noise_seed="random"), ValueError, "noise_seed must be one of"),
    ("Uncertainty noise_kind", lambda: Uncertainty(noise_kind="pink"), ValueError, "noise_kind must be one of"),
    ("Uncertainty plant not callable", lambda: Uncertainty(plant=3), TypeError, "uncertainty.plant must be a callable"),
    ("Uncertainty params without plant", lambda: Uncertainty(params={"k": Distribution.fixed(1.0)}), ValueError,
     "need plant="),
    ("Uncertainty params a list", lambda: Uncertainty(plant=abs, params=[1, 2]), TypeError,
     "uncertainty.params must be a dict"),
    ("Uncertainty params built-in name", lambda: Uncertainty(plant=abs, params={"gain": Distribution.fixed(1.0)}),
     ValueError, "built-in parameter"),
    ("Uncertainty gain <= 0", mc(uncertainty=Uncertainty(gain=Distribution.uniform(-1.0, -0.5))), ValueError,
     r"uncertainty.gain: .*outside gain > 0"),
    ("Uncertainty relative q of 0", mc(loop=clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3),
                                       uncertainty=Uncertainty(q=Distribution.normal(1.0, 0.1, relative=True))),
     ValueError, "relative to a nominal q of 0"),
    ("Uncertainty mass of a 3rd-order plant",
     mc(loop=clegg.Loop(control.tf([1.0], [1.0, 2.0, 2.0, 1.0]), systems.stage_controller(), 10e3),
        uncertainty=Uncertainty(mass=Distribution.normal(1.0, 0.1, relative=True))),
     ValueError, "not of a recognised form"),
    ("Uncertainty plant callable raises", mc(uncertainty=Uncertainty(plant=abs, params={"k": Distribution.fixed(1.0)})),
     ValueError,
     r"uncertainty.plant\(.*\) failed"),
    ("Uncertainty plant returns no plant", mc(uncertainty=Uncertainty(plant=str, params={"k": Distribution.fixed(1.0)})),
     TypeError, r"uncertainty.plant\(\{'k': 1.0\}\) must return a plant: .*got str"),
    ("Uncertainty plant a lambda with workers", mc(uncertainty=Uncertainty(gain=Distribution.fixed(1.0),
                                                                          plant=lambda v: systems.stage_plant()),
                                                  workers=2, n=2, chunk=1),
     TypeError, "uncertainty.plant must be picklable .* workers=2, got <lambda>"),
    ("Uncertainty nothing varies", mc(uncertainty=Uncertainty()), ValueError, "uncertainty: nothing varies"),
    ("Uncertainty.from_dict unknown key", lambda: Uncertainty.from_dict({"gian": {}}), ValueError,
     r"unknown parameter\(s\) \['gian'\]"),
    ("Uncertainty.from_dict not a dict", lambda: Uncertainty.from_dict([1]), TypeError,
     "uncertainty must be a dict"),
    # ------------------------------------------------ MonteCarloResult methods
    ("percentile_db not reported", lambda: _mc_result().percentile_db(42), ValueError, "p must be one of"),
    ("percentile_db p = 'x'", lambda: _mc_result().percentile_db("x"), TypeError, "p must be a real number"),
    ("percentile_db which = 'both'", lambda: _mc_result().percentile_db(50, which="both"), ValueError,
     r"which must be one of \['meas', 'true'\], got 'both'"),
    ("plot ax not an Axes", lambda: _mc_result().plot(ax="left"), TypeError, "ax must be a matplotlib Axes"),
    ("plot unknown keyword", lambda: _mc_result().plot(colour="red"), TypeError, "colour"),
    # ------------------------------------------------ tune_time_regularization
    ("tune k_grid a number", tune(k_grid=2.5), TypeError, "k_grid must be a sequence of numbers > 0, got 2.5"),
    ("tune k_grid empty", tune(k_grid=[]), ValueError, "k_grid must not be empty"),
    ("tune k_grid = 0", tune(k_grid=[0.0]), ValueError, r"k_grid must be finite and > 0, got \[0.0\]"),
    ("tune gains an array", tune(gains=np.array([0.8, 1.2])), None, None),
    ("tune gains a number", tune(gains=0.8), TypeError, "gains must be a sequence of numbers > 0, got 0.8"),
    ("tune gains negative", tune(gains=[-1.0]), ValueError, r"gains must be finite and > 0, got \[-1.0\]"),
    ("tune peak_tol_db < 0", tune(peak_tol_db=-1.0), ValueError, "peak_tol_db must be >= 0"),
    ("tune band_excess_db 'x'", tune(band_excess_db="x"), TypeError, "band_excess_db must be a real number"),
    ("tune band_excess_db < 0", tune(band_excess_db=-3.0), ValueError, "band_excess_db must be >= 0"),
    ("tune amplitude an array", tune(amplitude=[1e-3]), TypeError, "amplitude must be a real number"),
    ("tune fc_hz = 0", tune(fc_hz=0.0), ValueError, "fc_hz must be > 0"),
    ("tune progress = 'x'", tune(progress="x"), TypeError, "progress must be True or False"),
    ("tune uncertainty a dict", tune(uncertainty={"gain": 1}), TypeError, "uncertainty must be a clegg.Uncertainty"),
    ("tune n = 0 with uncertainty", tune(uncertainty=_unc(), n=0), ValueError, "n must be >= 1, got 0"),
    ("tune percentile = 120", tune(uncertainty=_unc(), percentile=120), ValueError, "percentile must be <= 100"),
    ("tune n = 0 without uncertainty", tune(n=0), ValueError, "n must be >= 1, got 0"),
    ("tune percentile without uncertainty", tune(percentile=-5), ValueError, "percentile must be >= 0"),
    ("tune seed 'x' without uncertainty", tune(seed="x"), TypeError, "seed must be an integer"),
    ("tune threads with executor", tune(threads=2, executor=clegg.scale.executors.Executor()), ValueError,
     "give executor or threads, not both"),
    # ------------------------------------------------ parallelism on each entry point
    ("ps threads = 0", ps(threads=0), ValueError, "threads must be >= 1, got 0"),
    ("ps threads = 1.0", ps(threads=1.0), TypeError, "threads must be an integer"),
    ("ps workers", ps(workers=2), TypeError, "workers"),
    ("sweep executor a string", sweep(executor="dask"), TypeError, "executor must be a concurrent.futures.Executor"),
    ("sweep threads with executor", sweep(threads=1, executor=clegg.scale.executors.Executor()), ValueError,
     "give executor or threads, not both"),
    ("mc threads = 0", mc(threads=0), ValueError, "threads must be >= 1"),
    ("mc workers = '2'", mc(workers="2"), TypeError, "workers must be an integer"),
    ("mc threads and workers", mc(threads=2, workers=2), ValueError, "threads=2 is for a run in this process"),
    ("mc workers with executor", mc(workers=2, executor=clegg.scale.executors.Executor()), ValueError,
     "give executor or workers, not both"),
    ("tune workers = 0", tune(workers=0), ValueError, "workers must be >= 1"),
    # ------------------------------------------------ Dask
    ("dask address empty", dask(""), TypeError, "address must be a scheduler address"),
    ("dask address None", dask(None), TypeError, "address must be a scheduler address"),
    ("dask address a number", dask(8786), TypeError, "address must be a scheduler address"),
    ("dask unreachable", dask(NOWHERE, timeout=1), clegg.ClusterError, "tcp://127.0.0.1:1.*cannot connect"),
    ("dask malformed address", dask("not a url::", timeout=1), clegg.ClusterError, "not a url::"),
    ("dask unknown protocol", dask("foo://127.0.0.1:1", timeout=1), clegg.ClusterError, "foo://"),
    ("dask missing port", dask("tcp://host", timeout=1), clegg.ClusterError, "missing port"),
    ("dask unreachable after malformed ones", lambda: _after_bad_addresses(), clegg.ClusterError,
     "tcp://127.0.0.1:1.*cannot connect"),
    ("dask timeout = 0", dask(NOWHERE, timeout=0), ValueError, "timeout must be > 0"),
    ("dask timeout 'x'", dask(NOWHERE, timeout="x"), TypeError, "timeout must be a real number"),
    ("dask loop not a Loop", dask(NOWHERE, loop="stage", timeout=1), TypeError, "loop must be a clegg.Loop"),
    ("warm_workers not a client", lambda: clegg.warm_workers("client", _stage()), TypeError,
     "client must be a dask.distributed.Client"),
    ("warm_workers loop not a Loop", lambda: clegg.warm_workers(None, "stage"), TypeError,
     "loop must be a clegg.Loop"),
    # ------------------------------------------------ the one argument shape
    ("margins (loop)", analysis("loop_margins", L), None, None),
    ("margins (plant, controller)", analysis("loop_margins", P, C), None, None),
    ("margins (controller, plant)", analysis("loop_margins", C, P), TypeError,
     "controller must be a ResetController or ResetElement, got TransferFunction"),
    ("margins (loop, controller)", analysis("loop_margins", L, C), TypeError, "must not be given with a clegg.Loop"),
    ("margins (loop, plant)", analysis("loop_margins", L, P), TypeError, "must not be given with a clegg.Loop"),
    ("margins (plant, Loop)", analysis("loop_margins", P, L), TypeError, "a clegg.Loop goes first"),
    ("margins (plant)", analysis("loop_margins", P), TypeError,
     r"missing a required argument: 'controller': loop_margins\(plant, controller, "),
    ("margins (controller)", analysis("loop_margins", C), TypeError,
     r"missing a required argument: 'controller': loop_margins\(plant, controller, "),
    ("margins ()", analysis("loop_margins"), TypeError, "loop_margins: .*plant"),
    ("margins (plant, plant)", analysis("loop_margins", P, P), TypeError,
     "controller must be a ResetController or ResetElement, got TransferFunction"),
    ("margins (controller, controller)", analysis("loop_margins", C, C), TypeError,
     "plant must be a linear block.*got ResetController"),
    ("margins (3, controller)", analysis("loop_margins", 3, C), None, None),  # a static gain is a plant
    ("margins ('x', controller)", analysis("loop_margins", "x", C), TypeError, "plant"),
    ("margins (None, controller)", analysis("loop_margins", None, C), TypeError, "plant"),
    ("margins loop= keyword", analysis("loop_margins", loop=_stage()), TypeError, r"pass the loop first"),
    ("margins (loop, omega=0)", analysis("loop_margins", L, omega=[0.0]), ValueError, "omega"),
    ("open_loop (loop, 'x')", analysis("open_loop", L, "x"), TypeError, "omega"),
    ("open_loop (loop, -1)", analysis("open_loop", L, -1.0), ValueError, "omega"),
    ("loop_grid (loop, plant)", analysis("loop_grid", L, P), TypeError, "must not be given with a clegg.Loop"),
    ("loop_grid (plant, plant)", analysis("loop_grid", P, P), TypeError, "controller must be a ResetController or ResetElement, got TransferFunction"),
    ("hbeta (loop, solver='X')", analysis("hbeta", L, solver="NOPE"), ValueError, "solver"),
    ("hbeta (loop, tol=-1)", analysis("hbeta", L, tol=-1.0), ValueError, "tol must be > 0"),
    ("hbeta (loop, controller)", analysis("hbeta", L, C), TypeError, "must not be given with a clegg.Loop"),
    ("hbeta (plant, plant)", analysis("hbeta", P, P), TypeError, "controller must be a ResetController or ResetElement, got TransferFunction"),
    ("theta_n_test (loop, 'x')", analysis("theta_n_test", L, "x"), TypeError, "omega"),
    ("theta_n_test (controller, controller)", analysis("theta_n_test", C, C), TypeError, "plant must be a linear block.*got ResetController"),
    ("closed_loop_matrix (plant, plant)", analysis("closed_loop_matrix", P, P), TypeError,
     "controller must be a ResetController or ResetElement, got TransferFunction"),
    ("closed_loop_matrix (loop, 1)", analysis("closed_loop_matrix", L, 1), TypeError, "closed_loop_matrix"),
    ("closed_loop_hosidf (loop, [])", analysis("closed_loop_hosidf", L, []), ValueError, "freqs_hz must not be empty"),
    ("closed_loop_hosidf n_harmonics 0", analysis("closed_loop_hosidf", L, [10.0], n_harmonics=0), ValueError,
     "n_harmonics"),
    ("closed_loop_hosidf n_harmonics 2", analysis("closed_loop_hosidf", L, [10.0], n_harmonics=2), None, None),
    ("closed_loop_hosidf method", analysis("closed_loop_hosidf", L, [10.0], method="exact"), ValueError, "method"),
    ("closed_loop_hosidf check_orbit", analysis("closed_loop_hosidf", L, [10.0], check_orbit="yes"), TypeError,
     "check_orbit must be True or False"),
    ("closed_loop_hosidf (plant, plant)", analysis("closed_loop_hosidf", P, P, [10.0]), TypeError,
     "controller must be a ResetController or ResetElement, got TransferFunction"),
    # ------------------------------------------------ ControllerStepper
    ("stepper loop not a Loop", lambda: clegg.ControllerStepper("x"), TypeError, "loop must be a clegg.Loop"),
    ("stepper step nan", lambda: clegg.ControllerStepper(_stage()).step(np.nan), ValueError, "e must be a finite"),
    ("stepper step a string", lambda: clegg.ControllerStepper(_stage()).step("1"), TypeError, "e must be a real"),
    ("stepper step an array", lambda: clegg.ControllerStepper(_stage()).step([1.0, 2.0]), TypeError,
     "e must be a real number"),
    ("stepper run 2-D", lambda: clegg.ControllerStepper(_stage()).run(np.ones((2, 2))), ValueError,
     "e must be a 1-D array"),
    ("stepper run inf", lambda: clegg.ControllerStepper(_stage()).run([1.0, np.inf]), ValueError, "e must be finite"),
    ("stepper run strings", lambda: clegg.ControllerStepper(_stage()).run(["a"]), TypeError, r"e must be .*got strings"),
    # ------------------------------------------------ export_c
    ("export name a keyword", lambda: clegg.export_c(_stage(), "/tmp/never", name="int"), ValueError,
     "name must be a C identifier.*got 'int'"),
    ("export name with a space", lambda: clegg.export_c(_stage(), "/tmp/never", name="my ctrl"), ValueError,
     "name must be a C identifier.*got 'my ctrl'"),
    ("export name a number", lambda: clegg.export_c(_stage(), "/tmp/never", name=3), TypeError, "name must be a string"),
    ("export name empty", lambda: clegg.export_c(_stage(), "/tmp/never", name=""), ValueError, "name must be a C"),
    ("export name 40 characters", lambda: clegg.export_c(_stage(), "/tmp/never", name="a" * 40), ValueError,
     "1-31 characters"),
    ("export precision", lambda: clegg.export_c(_stage(), "/tmp/never", precision="half"), ValueError,
     r"precision must be one of .*got 'half'"),
    ("export out a file", lambda: clegg.export_c(_stage(), __file__), ValueError, "out_dir must be a folder"),
    ("export out a number", lambda: clegg.export_c(_stage(), 3), TypeError, "out_dir must be a path"),
    ("export loop not a Loop", lambda: clegg.export_c("x", "/tmp/never"), TypeError, "loop must be a clegg.Loop"),
    # ------------------------------------------------ Quantizer and Noise
    ("Quantizer bits = 0", lambda: clegg.Quantizer(full_scale=1e-3, bits=0), ValueError, "bits must be >= 1, got 0"),
    ("Quantizer bits = 9.0", lambda: clegg.Quantizer(full_scale=1e-3, bits=9.0), TypeError, "bits must be an integer"),
    ("Quantizer bits = 65", lambda: clegg.Quantizer(full_scale=1e-3, bits=65), ValueError, "bits must be <= 64"),
    ("Quantizer full_scale < 0", lambda: clegg.Quantizer(full_scale=-1e-3, bits=9), ValueError,
     "full_scale must be > 0"),
    ("Quantizer full_scale only", lambda: clegg.Quantizer(full_scale=1e-3), ValueError, "needs q, or both full_scale"),
    ("Quantizer bits only", lambda: clegg.Quantizer(bits=9), ValueError, "needs q, or both full_scale"),
    ("Quantizer q and bits", lambda: clegg.Quantizer(q=1e-6, bits=9), ValueError, "not both"),
    ("Quantizer full_scale = 'x'", lambda: clegg.Quantizer(full_scale="x", bits=9), TypeError,
     "full_scale must be a real"),
    ("Quantizer q < 0", lambda: clegg.Quantizer(q=-1.0), ValueError, "q must be >= 0"),
    ("Quantizer mode", lambda: clegg.Quantizer(q=1e-6, mode="ceil"), ValueError, "mode must be one of"),
    ("Noise level < 0", lambda: clegg.Noise("gaussian", -1.0), ValueError, "level must be >= 0"),
    ("Noise kind none", lambda: clegg.Noise("none", 1.0), ValueError, "kind must be one of"),
    ("Noise seed -1", lambda: clegg.Noise("uniform", 1.0, -1), ValueError, "seed must be >= 0"),
    ("Noise level nan", lambda: clegg.Noise("uniform", np.nan), ValueError, "level must be a finite number"),
    ("Quantizer q subnormal", lambda: clegg.Quantizer(q=5e-324), ValueError, r"q must be 0 \(no quantization\) or >= 2.2"),
    ("Quantizer full_scale / 2**bits subnormal", lambda: clegg.Quantizer(full_scale=1e-300, bits=64), ValueError,
     r"q = full_scale / 2\*\*bits must be 0 .*got 5.42"),
    # ------------------------------------------------ quantize()
    ("quantize q = -1", lambda: clegg.quantize([0.3], -1.0), ValueError, "q must be >= 0, got -1"),
    ("quantize q = nan", lambda: clegg.quantize([0.3], np.nan), ValueError, "q must be a finite number, got nan"),
    ("quantize q a string", lambda: clegg.quantize([0.3], "1"), TypeError, "q must be a real number, got '1'"),
    ("quantize q an array", lambda: clegg.quantize([0.3], [1.0, 2.0]), TypeError, "q must be a real number"),
    ("quantize q subnormal", lambda: clegg.quantize([0.3], 5e-324), ValueError, "q must be 0 .* or >= 2.2"),
    ("quantize v complex", lambda: clegg.quantize(np.array([0.3 + 1j]), 1.0), TypeError, "v must be real numbers"),
    ("quantize v [True]", lambda: clegg.quantize([True], 1.0), TypeError, "v must be real numbers .*booleans"),
    ("quantize v nan", lambda: clegg.quantize([np.nan], 1.0), ValueError, r"v must be finite, got \[nan\]"),
    ("quantize v 2-D", lambda: clegg.quantize([[0.4, 1.6]], 1.0), None, None),  # elementwise: any shape
    # ------------------------------------------------ arrays that are not real numbers (one row per kind and function)
    ("sidf omega complex array", analysis("sidf", C, np.array([10.0, 100.0]) + 1j), TypeError,
     "omega must be frequencies .*complex values .*imaginary part would be dropped"),
    ("sidf omega [True]", analysis("sidf", C, [True]), TypeError, "omega must be frequencies .*booleans"),
    ("sidf omega [True, 10.0]", analysis("sidf", C, [True, 10.0]), TypeError, "omega .*boolean entry True"),
    ("sidf omega None entry", analysis("sidf", C, np.array([10.0, None], dtype=object)), TypeError,
     "omega .*entry None"),
    ("hosidf omega complex", analysis("hosidf", C, [10.0 + 1j], 3), TypeError, "omega must be frequencies"),
    ("theta omega bool array", lambda: clegg.theta(clegg.cglp(160, 172, 9420, 0.5), np.ones(2, bool)), TypeError,
     "omega .*booleans"),
    ("describing_response omega 2-D", analysis("describing_response", C, [[10.0, 100.0]]), ValueError,
     r"omega must be a 1-D array or a number, got an array of shape \(1, 2\)"),
    ("describing_response harmonics [True]", analysis("describing_response", C, [10.0], harmonics=[True]),
     TypeError, "harmonics must be an integer, got True"),
    ("describing_response harmonics a number", analysis("describing_response", C, [10.0], harmonics=3), TypeError,
     "harmonics must be a sequence of integers"),
    ("open_loop omega complex", analysis("open_loop", L, np.array([10.0 + 1j])), TypeError, "omega .*complex"),
    ("theta_n_test omega [True]", analysis("theta_n_test", L, [True]), TypeError, "omega .*booleans"),
    ("closed_loop_hosidf freqs complex", analysis("closed_loop_hosidf", L, np.array([10.0 + 1j])), TypeError,
     "freqs_hz must be frequencies .*complex"),
    ("closed_loop_hosidf n_harmonics 2**40", analysis("closed_loop_hosidf", L, [10.0], n_harmonics=2**40), ValueError,
     "n_harmonics must be <= 10000"),
    ("ps freqs [True]", ps_at([True]), TypeError, "freqs_hz must be frequencies .*booleans"),
    ("ps freqs complex", ps_at(np.array([50.0 + 1j])), TypeError, "freqs_hz .*complex"),
    ("ps amplitude complex array", ps_at([50.0, 60.0], np.array([1e-6, 2e-6]) + 1j), TypeError,
     "amplitude must be amplitudes .*complex"),
    ("ps amplitude [True, 1e-6]", ps_at([50.0, 60.0], [True, 1e-6]), TypeError, "amplitude .*boolean entry True"),
    ("ps amplitude callable returning complex", ps_at([50.0], lambda f: 1e-6 + 1j), TypeError,
     r"amplitude: the callable must map a frequency in Hz to a number > 0 .*amplitude\(50\) must be a real"),
    ("ps label = 3", ps(label=3), TypeError, "label must be a string, got 3"),
    ("quantization_floor_db amplitude [None]", lambda: clegg.quantization_floor_db(1e-8, [30e-6, None]), TypeError,
     "amplitude .*entry None"),
    ("quantization_floor_db amplitude nan", lambda: clegg.quantization_floor_db(1e-8, [np.nan]), ValueError,
     "amplitude must be finite and > 0"),
    ("quantization_floor_db q subnormal", lambda: clegg.quantization_floor_db(5e-324, 1e-3), ValueError,
     "q must be 0 .* or >= 2.2"),
    ("cumulative_psd x [True]*16", lambda: clegg.cumulative_psd([True] * 16, 1e3), TypeError, "x must be .*booleans"),
    ("cumulative_psd x too short", lambda: clegg.cumulative_psd(np.ones(8), 1e3), ValueError,
     "x must have at least 16 entries, got 8"),
    ("cumulative_psd nperseg 0", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=0), ValueError,
     "nperseg must be >= 2, got 0"),
    ("cumulative_psd nperseg 2.5", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=2.5), TypeError,
     "nperseg must be an integer"),
    ("cumulative_psd nperseg above the record", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=2**70),
     ValueError, "nperseg must be <= 64"),
    ("error_cpsd label = 3", lambda: clegg.error_cpsd(_stage(), 0.05, label=3), TypeError, "label must be a string"),
    ("error_cpsd nperseg 1", lambda: clegg.error_cpsd(_stage(), 0.05, nperseg=1), ValueError, "nperseg must be >= 2"),
    ("simulate t complex", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4 + 0j, 1e-6), TypeError,
     "t must be times in s .*complex"),
    ("simulate t [True, ...]", lambda: clegg.simulate(_stage(), [True] + [k / 1e4 for k in range(1, 10)], 1e-6),
     TypeError, "t must be .*boolean entry True"),
    ("simulate t decreasing", lambda: clegg.simulate(_stage(), [0.0, 2e-4, 1e-4], 1e-6), ValueError,
     r"t must be an increasing .*t\[1\] = 0.0002 followed by 0.0001"),
    ("simulate r complex array", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, np.full(10, 1e-6) + 1j),
     TypeError, "r must be real numbers .*complex"),
    ("simulate r bool array", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, np.ones(10, bool)), TypeError,
     "r must be .*booleans"),
    ("simulate r callable returning complex", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, lambda t: t + 1j),
     TypeError, r"r\(t\) must be real numbers .*complex"),
    ("simulate d None entries", lambda: clegg.simulate(_stage(), np.arange(3) / 1e4, 1e-6, d=[0.0, None, 0.0]),
     TypeError, "d must be .*entry None"),
    ("simulate r nan", lambda: clegg.simulate(_stage(), np.arange(3) / 1e4, [0.0, np.nan, 0.0]), ValueError,
     r"r must be finite, got \[nan\] \(at index 1\)"),
    ("simulate decimate 2**70", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, 1e-6, decimate=2**70),
     ValueError, "decimate must be <= 10"),
    ("simulate_open_loop e complex", lambda: clegg.simulate_open_loop(clegg.clegg_integrator(), np.linspace(0, 1, 11),
                                                                      np.ones(11) + 1j), TypeError, "e must be .*complex"),
    ("stepper run complex", lambda: clegg.ControllerStepper(_stage()).run(np.array([1e-6 + 1j])), TypeError,
     "e must be measured errors .*complex"),
    ("stepper run [True]", lambda: clegg.ControllerStepper(_stage()).run([True]), TypeError, "e must be .*booleans"),
    ("stepper run empty", lambda: clegg.ControllerStepper(_stage()).run([]), None, None),  # steps nothing
    ("frf_estimate u complex", lambda: clegg.frf_estimate(np.ones(256) + 1j, np.ones(256), 1e3), TypeError,
     "u must be samples of a 1-D signal .*complex"),
    ("frf_estimate y [True]", lambda: clegg.frf_estimate(np.ones(256), [True] * 256, 1e3), TypeError,
     "y must be .*booleans"),
    ("fit_tf frf strings", lambda: clegg.fit_tf([1.0, 2.0, 3.0, 4.0], ["a"] * 4, 0, 2), TypeError, "frf must be .*strings"),
    ("fit_tf frf complex accepted", lambda: clegg.fit_tf(*_fit_data(), 0, 2), None, None),
    ("fit_tf freqs complex", lambda: clegg.fit_tf(_fit_data()[0] + 1j, _fit_data()[1], 0, 2), TypeError,
     "freqs_hz must be frequencies .*complex"),
    ("fit_tf weights complex", lambda: clegg.fit_tf(*_fit_data(), 0, 2, weights=np.ones(40) + 1j), TypeError,
     "weights must be .*complex"),
    ("fit_tf weights nan", lambda: clegg.fit_tf(*_fit_data(), 0, 2, weights=[np.nan] + [1.0] * 39), ValueError,
     r"weights must be finite and >= 0, got \[nan\]"),
    ("fit_tf weights wrong length", lambda: clegg.fit_tf(*_fit_data(), 0, 2, weights=[1.0]), ValueError,
     r"weights must have one value per frequency \(40\)"),
    ("fit_tf weights all zero", lambda: clegg.fit_tf(*_fit_data(), 0, 2, weights=np.zeros(40)), ValueError,
     "weights must not all be 0"),
    ("fit_tf n_iter 0", lambda: clegg.fit_tf(*_fit_data(), 0, 2, n_iter=0), ValueError, "n_iter must be >= 1"),
    ("fit_tf n_poles far above the data", lambda: clegg.fit_tf(*_fit_data(), 0, 2**40), ValueError,
     "n_zeros = 0 and n_poles = 1099511627776 need at least"),
    ("degraded_band sensitivity [True]*4", lambda: clegg.degraded_band([True] * 4, 1e-3, 1e-5, [1.0, 2.0, 4.0, 8.0]),
     TypeError, "sensitivity must be .*booleans"),
    ("degraded_band sensitivity complex accepted",
     lambda: clegg.degraded_band(np.full(4, 0.5 + 0.1j), 1e-3, 1e-5, [1.0, 2.0, 4.0, 8.0]), None, None),
    ("degraded_band amplitude complex", lambda: clegg.degraded_band([0.5] * 4, np.full(4, 1e-3) + 1j, 1e-5,
                                                                    [1.0, 2.0, 4.0, 8.0]), TypeError, "amplitude .*complex"),
    ("measured_degraded_band s_sigma_db None", lambda: clegg.measured_degraded_band(
        [1.0, 2.0], [None, -30.0], [-90.0, -90.0], -40.0), TypeError, "s_sigma_db must be levels in dB .*entry None"),
    ("measured_degraded_band s_sigma_db +inf", lambda: clegg.measured_degraded_band(
        [1.0, 2.0], [np.inf, -30.0], [-90.0, -90.0], -40.0), ValueError, r"s_sigma_db must be finite, NaN or -inf dB"),
    ("measured_degraded_band NaN accepted (diverged)", lambda: clegg.measured_degraded_band(
        [1.0, 2.0], [np.nan, -30.0], [-90.0, -90.0], -np.inf), None, None),
    ("SpecMask max_db [True]", lambda: clegg.SpecMask([10.0], [True]), TypeError, "spec max_db must be bounds in dB"),
    ("SpecMask freqs complex", lambda: clegg.SpecMask(np.array([10.0 + 1j]), [0.0]), TypeError,
     "spec freqs_hz .*complex"),
    ("SpecMask.at freqs nan", lambda: clegg.SpecMask([10.0, 100.0], [0.0, -20.0]).at([np.nan]), ValueError,
     "freqs_hz must be finite and > 0"),
    ("SpecMask.at freqs complex", lambda: clegg.SpecMask([10.0, 100.0], [0.0, -20.0]).at(np.array([20.0 + 1j])),
     TypeError, "freqs_hz must be frequencies .*complex"),
    ("tune k_grid [True]", tune(k_grid=[True]), TypeError, "k_grid must be numbers > 0 .*booleans"),
    ("tune k_grid complex", tune(k_grid=np.array([2.5 + 1j])), TypeError, "k_grid .*complex"),
    ("tune k_grid duplicates", tune(k_grid=[2.5, 2.5]), ValueError,
     r"k_grid must not repeat a value, got \[2.5, 2.5\] \(2.5 more than once\)"),
    ("tune gains duplicates", tune(gains=[0.8, 1.2, 0.8]), ValueError, r"gains must not repeat a value.*0.8 more"),
    ("mc percentiles [True]", mc(percentiles=[True]), TypeError, "percentiles .*booleans"),
    ("ResetElement A complex", lambda: clegg.ResetElement([[-1.0 + 1j]], [[1.0]], [[1.0]], [[0.0]], [[0.0]]),
     TypeError, r"A must be real numbers \(a matrix\) .*complex"),
    ("ResetElement A_rho [[True]]", lambda: clegg.ResetElement([[-1.0]], [[1.0]], [[1.0]], [[0.0]], [[True]]),
     TypeError, "A_rho must be .*booleans"),
    ("plant (num, den) complex", lambda: clegg.Loop((np.array([3e4 + 1j]), [1.0, 0.7, 243.3]), C(), 10e3), TypeError,
     "plant numerator must be real polynomial coefficients .*complex"),
    ("plant (num, den) [True]", lambda: clegg.Loop(([True], [1.0, 0.7, 243.3]), C(), 10e3), TypeError,
     "plant numerator .*booleans"),
    ("plant (A, B, C, D) complex", lambda: clegg.Loop(([[-1.0 + 1j]], [[1.0]], [[1.0]], [[0.0]]), C(), 10e3),
     TypeError, "plant A must be real numbers .*complex"),
    ("controller pre (num, den) complex", lambda: clegg.ResetController(clegg.clegg_integrator(),
                                                                        pre=([1.0 + 1j], [1.0, 1.0])),
     TypeError, "pre numerator .*complex"),
    # ------------------------------------------------ values the arithmetic cannot carry
    ("hold 1e16 s at 10 kHz", lambda: _stage().with_(time_regularization=clegg.TimeRegularization(1e16)), ValueError,
     r"time_regularization: rho = 1e\+16 s at fs = 10000 Hz is a hold of 1e\+20 samples, more than the 9.01e\+15 "
     r"\(2\*\*53\) allowed; rho must be <= 9.01e\+11 s"),
    ("hold_samples 1e300 s", lambda: clegg.hold_samples(1e300, 1e4), ValueError, r"rho = 1e\+300 s at fs = 10000 Hz"),
    ("hold_samples at 2**53 samples", lambda: clegg.hold_samples(2.0**53 / 1e4, 1e4), None, None),
    ("simulate r = 1e300", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, 1e300), ValueError,
     r"r: magnitudes up to 1e\+300 are more than this loop's arithmetic carries"),
    ("simulate d = 1e300", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, 0.0, d=1e300), ValueError,
     r"d: magnitudes up to 1e\+300"),
    ("simulate continuous r = 1e300", lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, 1e300, mode="continuous"),
     ValueError, r"r: magnitudes up to 1e\+300 are more than the continuous loop's arithmetic carries"),
    ("simulate q too small for r", lambda: clegg.simulate(_stage().with_(sensor=clegg.Sensor(clegg.Quantizer(q=1e-299))),
                                                          np.arange(10) / 1e4, 1.0), ValueError,
     r"q = 1e-299 is too small for signals up to 1 \(r\)"),
    ("ps amplitude 1e300", ps_at([50.0], 1e300), ValueError, r"amplitude: magnitudes up to 1e\+300"),
    ("ps q too small for the amplitude", lambda: clegg.pseudo_sensitivity(
        _stage().with_(sensor=clegg.Sensor(clegg.Quantizer(q=1e-306))), [50.0], 30e-6), ValueError,
     r"q = 1e-306 is too small for signals up to 3e-05 \(amplitude\)"),
    ("controller scaled 1e300", lambda: clegg.simulate(clegg.Loop(P(), C().scaled(1e300), 10e3), np.arange(10) / 1e4,
                                                       1e-6), ValueError,
     r"controller: its matrices discretized at fs = 10000 Hz reach 3.9.e\+302, more than 1e\+100"),
    ("plant gain 1e300", lambda: clegg.ControllerStepper(clegg.Loop(([1e300], [1.0, 0.7413, 243.3]), C(), 10e3)),
     ValueError, r"plant: its matrices discretized .* reach 1e\+300"),
    ("mc gain up to 1e300", mc(uncertainty=Uncertainty(gain=Distribution.uniform(1e299, 1e300))), ValueError,
     r"plant: its matrices discretized .* more than 1e\+100 .*narrow the distribution"),
    ("mc n = 2**70", mc(n=2**70), ValueError, r"n = 1180591620717411303424 samples at 1 frequencies are more points than "
                                              "max_steps"),
    ("stepper e = 1e305", lambda: clegg.ControllerStepper(_stage()).step(1e305), ValueError,
     r"e: magnitudes up to 1e\+305 are more than the controller's arithmetic carries"),
    ("stepper run e = 1e305", lambda: clegg.ControllerStepper(_stage()).run([0.0, 1e305]), ValueError,
     r"e: magnitudes up to 1e\+305"),
    ("chirp duration 1e300", lambda: clegg.chirp(1e3, 1e300, 1.0, 10.0), ValueError,
     r"duration = 1e\+300 s at fs = 1000 Hz is 1e\+303 samples"),
    ("chirp tail 1e300", lambda: clegg.chirp(1e3, 1.0, 1.0, 10.0, tail=1e300), ValueError, r"tail = 1e\+300 s"),
    ("error_cpsd duration 1e300", lambda: clegg.error_cpsd(_stage(), 1e300), ValueError,
     r"duration, settle: .* 1e\+300 s at fs = 10000 Hz are 1e\+304 samples"),
    ("SteadyState max_periods 2**62", lambda: clegg.SteadyState(max_periods=2**62), ValueError,
     "max_periods must be <= 1000000"),
    ("SteadyState window above max_periods", lambda: clegg.SteadyState(window=401), ValueError,
     "window must be <= max_periods = 400"),
    # ------------------------------------------------ time regularization that cannot act
    ("rho_for overflows", lambda: clegg.rho_for(1e-300, 1e-10), ValueError,
     r"fc_hz = 1e-300 Hz and k = 1e-10 give rho = 1/\(2 k fc_hz\) = inf s"),
    ("from_crossover overflows", lambda: clegg.TimeRegularization.from_crossover(1e-300, k=1e-10), ValueError,
     "fc_hz = 1e-300 Hz and k = 1e-10"),
    ("from_crossover underflows", lambda: clegg.TimeRegularization.from_crossover(1e308, k=10.0), ValueError,
     r"fc_hz = 1e\+308 Hz and k = 10.0 give rho = 1/\(2 k fc_hz\) = 0.0 s"),
    ("hold of 0 samples warns", lambda: _stage().with_(time_regularization=clegg.TimeRegularization.from_crossover(1e5)),
     clegg.TimeRegularizationWarning, r"rho = 2e-06 s is shorter than one sample .* the hold is 0 samples"),
    ("fs lowered under the hold warns", lambda: _stage().with_(time_regularization=clegg.TimeRegularization(1e-3),
                                                               fs=100.0),
     clegg.TimeRegularizationWarning, r"rho = 0.001 s .*fs = 100 Hz.*0 samples"),
    ("Loop.with_ unknown field", lambda: _stage().with_(fss=1.0), TypeError,
     r"Loop.with_: unknown field 'fss' \(fields: plant, controller, fs, "),
    ("tune k whose hold is 0 samples", tune(k_grid=[2.5, 100.0], fc_hz=150.0), ValueError,
     r"k_grid: k = 100 give rho .*a hold of 0 samples.*k must be <= fs / \(2 fc_hz\) = 33.33"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in API], ids=[c[0] for c in API])
def test_api_case(call, exc, match):
    if exc is None:  # a valid call of an accepted shape: it must run
        call()
    elif issubclass(exc, Warning):  # accepted, with a warning that says what it does
        with pytest.warns(exc, match=match):
            call()
    else:
        with pytest.raises(exc, match=match):
            call()


# ---------------------------------------------------------------- result files
def _margins():
    return clegg.loop_margins(_stage())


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
    ("to_timeresponse", lambda t: (lambda: clegg.simulate(_stage(), np.arange(10) / 1e4, r=1e-6).to_timeresponse()),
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


# ---------------------------------------------------------------- the command line
UNC = """
[uncertainty]
n = 2
seed = 1
gain = {dist = "uniform", low = 0.8, high = 1.2}
"""
BASE = study(freqs="[50.0, 100.0, 1]")
ROBUST = BASE + UNC
MASS_ROBUST = study("mass", freqs="[50.0, 100.0, 1]") + UNC.replace(
    "gain =", 'resonance_hz = {dist = "normal", mean = 1.0, std = 0.1, relative = true}\ngain =')


def _file(tmp, text):
    p = tmp / "study.toml"
    p.write_text(text, encoding="utf-8")
    return p


def unc(line):
    """The robust study with ``line`` added to [uncertainty]."""
    return lambda tmp: _file(tmp, ROBUST.replace("[uncertainty]\n", f"[uncertainty]\n{line}\n", 1))


def unc_sub(old, new):
    assert old in ROBUST, old
    return lambda tmp: _file(tmp, ROBUST.replace(old, new, 1))


def add(section, line, text=BASE):
    return lambda tmp: _file(tmp, text.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1))


STUDY_FILES = [
    ("uncertainty n = 0", unc_sub("n = 2", "n = 0"), 2, ["uncertainty.n", "0"]),
    ("uncertainty n = 2.5", unc_sub("n = 2", "n = 2.5"), 2, ["uncertainty.n", "2.5"]),
    ("uncertainty n a string", unc_sub("n = 2", 'n = "2"'), 2, ["uncertainty.n", '"2"']),
    ("uncertainty n missing", unc_sub("n = 2\n", ""), 2, ["uncertainty.n", "missing"]),
    ("uncertainty seed = -1", unc_sub("seed = 1", "seed = -1"), 2, ["uncertainty.seed", "-1"]),
    ("uncertainty seed = true", unc_sub("seed = 1", "seed = true"), 2, ["uncertainty.seed", "true"]),
    ("uncertainty chunk = 0", unc("chunk = 0"), 2, ["uncertainty.chunk", "0"]),
    ("uncertainty misspelt key", unc('gian = {dist = "fixed", value = 1.0}'), 2, ["uncertainty.gian", "'gain'"]),
    ("uncertainty misspelt noise_seed", unc('noise_sed = "fixed"'), 2, ["uncertainty.noise_sed", "'noise_seed'"]),
    ("uncertainty gain a number", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}', "gain = 1.1"), 2,
     ["uncertainty.gain", "1.1"]),
    ("uncertainty empty distribution", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}', "gain = {}"), 2,
     ["uncertainty.gain", "{}"]),
    ("uncertainty unknown dist", unc_sub('dist = "uniform"', 'dist = "beta"'), 2, ["uncertainty.gain", "beta"]),
    ("uncertainty distribution missing a parameter", unc_sub("low = 0.8, high = 1.2", "low = 0.8"), 2,
     ["uncertainty.gain.high", "missing"]),
    ("uncertainty distribution extra parameter", unc_sub("low = 0.8, high = 1.2", "low = 0.8, high = 1.2, std = 1"),
     2, ["uncertainty.gain", "'std'"]),
    ("uncertainty parameter a string", unc_sub("low = 0.8", 'low = "0.8"'), 2, ["uncertainty.gain.low", '"0.8"']),
    ("uncertainty relative a string", unc_sub("high = 1.2}", 'high = 1.2, relative = "yes"}'), 2,
     ["uncertainty.gain.relative", '"yes"']),
    ("uncertainty high < low", unc_sub("low = 0.8, high = 1.2", "low = 1.2, high = 0.8"), 2,
     ["uncertainty.gain", "high must be >= low"]),
    ("uncertainty negative std", unc('mass = {dist = "normal", mean = 1.0, std = -0.1, relative = true}'), 2,
     ["uncertainty.mass", "std must be >= 0"]),
    ("uncertainty gain <= 0", unc_sub("low = 0.8, high = 1.2", "low = -1.0, high = -0.5"), 2,
     ["uncertainty.gain", "gain > 0"]),
    ("uncertainty q < 0", unc('q = {dist = "uniform", low = -1e-9, high = -1e-10}'), 2, ["uncertainty.q", "q >= 0"]),
    ("uncertainty noise_seed unknown", unc('noise_seed = "random"'), 2, ["uncertainty.noise_seed", '"random"']),
    ("uncertainty noise_kind unknown", unc('noise_kind = "pink"'), 2, ["uncertainty.noise_kind", '"pink"']),
    ("uncertainty no distribution", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}\n', ""), 2,
     ["uncertainty", "no distribution"]),
    ("spec mask unsorted", unc("spec_freqs_hz = [100.0, 10.0]\nspec_max_db = [0.0, -20.0]"), 2,
     ["uncertainty.spec_freqs_hz", "increasing"]),
    ("spec mask mismatched", unc("spec_freqs_hz = [10.0, 100.0]\nspec_max_db = [0.0]"), 2,
     ["uncertainty.spec_max_db", "one bound per frequency"]),
    ("spec mask without bounds", unc("spec_freqs_hz = [10.0, 100.0]"), 2, ["uncertainty.spec_max_db", "missing"]),
    ("spec mask zero frequency", unc("spec_freqs_hz = [0.0, 100.0]\nspec_max_db = [0.0, 0.0]"), 2,
     ["uncertainty.spec_freqs_hz", "0"]),
    ("spec mask negative frequency", unc("spec_freqs_hz = [-10.0, 100.0]\nspec_max_db = [0.0, 0.0]"), 2,
     ["uncertainty.spec_freqs_hz", "-10"]),
    ("spec mask nan bound", unc("spec_freqs_hz = [10.0, 100.0]\nspec_max_db = [nan, 0.0]"), 2,
     ["uncertainty.spec_max_db", "NaN"]),
    ("spec mask a number", unc("spec_freqs_hz = 10.0\nspec_max_db = 0.0"), 2, ["uncertainty.spec_freqs_hz", "10"]),
    ("uncertainty not a table", lambda tmp: _file(tmp, "uncertainty = 3\n" + BASE), 2, ["uncertainty", "3"]),
    ("uncertainty resonance of a mass plant", lambda tmp: _file(tmp, MASS_ROBUST), 2,
     ["uncertainty.resonance_hz", "no resonance"]),
    ("tr_fc_hz = 0", add("study", "tr_fc_hz = 0.0"), 2, ["study.tr_fc_hz", "0"]),
    ("tr_fc_hz a string", add("study", 'tr_fc_hz = "150"'), 2, ["study.tr_fc_hz", '"150"']),
    ("tr_fc_hz above fs/2", add("study", "tr_fc_hz = 1e6"), 2, ["study.tr_fc_hz", "fs/2"]),
    ("tr_fc_hz nan", add("study", "tr_fc_hz = nan"), 2, ["study.tr_fc_hz", "NaN"]),
    ("shaping_num alone", add("controller", "shaping_num = [1.0]"), 2, ["controller.shaping_den", "missing"]),
    ("shaping_den alone", add("controller", "shaping_den = [1.0, 1.0]"), 2, ["controller.shaping_num", "missing"]),
    ("shaping improper", add("controller", "shaping_num = [1.0, 0.0, 0.0]\nshaping_den = [1.0, 1.0]"), 2,
     ["controller.shaping", "proper"]),
    ("shaping den of zeros", add("controller", "shaping_num = [1.0]\nshaping_den = [0.0, 0.0]"), 2,
     ["controller.shaping_den", "[0.0, 0.0]"]),
    ("shaping strings", add("controller", 'shaping_num = ["a"]\nshaping_den = [1.0]'), 2,
     ["controller.shaping_num", '"a"']),
    ("shaping empty", add("controller", "shaping_num = []\nshaping_den = [1.0]"), 2, ["controller.shaping_num", "[]"]),
]


@pytest.mark.parametrize("make, code, needles", [c[1:] for c in STUDY_FILES], ids=[c[0] for c in STUDY_FILES])
def test_study_file_case(tmp_path, capsys, make, code, needles):
    _answers(capsys, ["run", str(make(tmp_path)), "--out", str(tmp_path / "out"), "--quiet"], code, needles)


def _run(*flags, text=BASE):
    return lambda tmp: ["run", str(_file(tmp, text)), "--out", str(tmp / "out"), "--quiet", *flags]


def _export(*flags):
    return lambda tmp: ["export", str(_file(tmp, BASE)), *flags]


def _file_at(tmp):
    (tmp / "taken").write_text("x")
    return str(tmp / "taken")


CLI = [
    ("--scheduler unreachable", _run("--scheduler", NOWHERE), 2, ["--scheduler 'tcp://127.0.0.1:1'", "cannot connect"]),
    ("--scheduler malformed", _run("--scheduler", "not a url::"), 2, ["--scheduler 'not a url::'"]),
    ("--scheduler unknown protocol", _run("--scheduler", "foo://127.0.0.1:1"), 2, ["--scheduler 'foo://"]),
    ("--scheduler empty", _run("--scheduler", ""), 2, ["--scheduler", "''"]),
    ("--scheduler with --threads", _run("--scheduler", NOWHERE, "--threads", "2"), 2, ["--threads", "--scheduler"]),
    ("--scheduler with --workers", _run("--scheduler", NOWHERE, "--workers", "2"), 2, ["--workers", "--scheduler"]),
    ("--scheduler and a bad study", lambda tmp: ["run", str(_file(tmp, BASE.replace("K = 16.41", "K = -1"))),
                                                 "--scheduler", NOWHERE], 2, ["controller.K"]),
    ("--threads 0", _run("--threads", "0"), 2, ["--threads must be >= 1, got 0"]),
    ("--threads x", _run("--threads", "x"), 2, ["--threads", "'x'"]),
    ("--threads 2.5", _run("--threads", "2.5"), 2, ["--threads", "'2.5'"]),
    ("--workers -1", _run("--workers", "-1"), 2, ["--workers must be >= 1, got -1"]),
    ("--workers with --threads", _run("--workers", "2", "--threads", "2"), 2, ["--threads 2", "--workers 2"]),
    ("paper --threads 0", lambda tmp: ["paper", "--out", str(tmp / "p"), "--threads", "0"], 2, ["--threads must be"]),
    ("paper --workers", lambda tmp: ["paper", "--out", str(tmp / "p"), "--workers", "2"], 2, ["--workers"]),
    ("run without a study", lambda tmp: ["run"], 2, ["study"]),
    ("run an unknown flag", _run("--sheduler", NOWHERE), 2, ["--sheduler"]),
    ("export name a keyword", _export("--out", "OUT", "--name", "int"), 2, ["name must be a C identifier", "'int'"]),
    ("export name with a space", _export("--out", "OUT", "--name", "my ctrl"), 2, ["'my ctrl'"]),
    ("export precision half", _export("--out", "OUT", "--precision", "half"), 2, ["--precision", "'half'"]),
    ("export out a file", lambda tmp: _export("--out", _file_at(tmp))(tmp), 2, ["must be a folder", "taken"]),
    ("export out below a file", lambda tmp: _export("--out", _file_at(tmp) + "/sub")(tmp), 2, ["taken"]),
    ("export without --out", _export(), 2, ["--out"]),
    ("export --k negative", _export("--out", "OUT", "--k", "-1"), 2, ["--k", "-1"]),
    ("export --k nan", _export("--out", "OUT", "--k", "nan"), 2, ["--k", "nan"]),
    ("export --k x", _export("--out", "OUT", "--k", "x"), 2, ["--k", "'x'"]),
    ("check a missing file", lambda tmp: ["check", str(tmp / "none.toml")], 2, ["none.toml"]),
]


@pytest.mark.parametrize("make, code, needles", [c[1:] for c in CLI], ids=[c[0] for c in CLI])
def test_cli_case(tmp_path, capsys, monkeypatch, make, code, needles):
    import clegg.scale.cluster
    monkeypatch.setattr(clegg.scale.cluster, "CONNECT_TIMEOUT_S", 2)  # nothing listens there: fail fast
    _answers(capsys, [a.replace("OUT", str(tmp_path / "build")) for a in make(tmp_path)], code, needles)


def _answers(capsys, argv, code, needles):
    """``clegg argv`` exits with ``code`` and one stderr line holding every needle."""
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse
        got = exc.code
    err = capsys.readouterr().err
    assert (got, err.count("\n")) == (code, 1), err
    assert all(n in err for n in needles), (needles, err)


# ---------------------------------------------------------------- workers that cannot run clegg
class _ClientOfWorkersWithoutClegg:
    """A stand-in for ``dask.distributed.Client`` whose workers fail to unpickle clegg's probe."""

    closed = False

    def __init__(self, address, timeout=None):
        pass

    def run(self, fn, *args):
        raise ModuleNotFoundError("No module named 'clegg'")

    def close(self):
        type(self).closed = True


def test_dask_workers_without_clegg_give_one_cluster_error_line(monkeypatch):
    import clegg.scale.cluster
    monkeypatch.setattr(clegg.scale.cluster, "_require_dask", lambda: _ClientOfWorkersWithoutClegg)
    monkeypatch.setattr(clegg.scale.cluster, "_check_address", lambda address: None)
    with pytest.raises(clegg.ClusterError) as info:
        with clegg.dask_executor("tcp://10.0.0.1:8786", timeout=1):
            pass
    msg = str(info.value)
    assert "\n" not in msg and info.value.__cause__ is None and info.value.__suppress_context__, msg
    assert msg.startswith("--scheduler 'tcp://10.0.0.1:8786': the workers cannot import clegg "
                          "(ModuleNotFoundError: No module named 'clegg'); install clegg "), msg
    assert _ClientOfWorkersWithoutClegg.closed  # the client is closed all the same


def test_worker_process_that_dies_names_the_main_guard():
    """A worker that dies (here by ``os._exit``; in a script without its ``__main__`` guard, by the
    re-import of the script under the spawn start method) is a ``WorkerError`` naming the guard."""
    import os

    from clegg.scale.executors import START_METHOD, WorkerError, run_in_processes
    assert START_METHOD == "spawn"
    with pytest.raises(WorkerError, match=r'workers=2: a worker process died .* the \'spawn\' method, .*'
                                          r'`if __name__ == "__main__":`') as info:
        run_in_processes(os._exit, [1, 1], lambda chunk, result: None, workers=2)
    assert info.value.__suppress_context__
