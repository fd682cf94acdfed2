"""C99 export: the generated controller, compiled with the system C compiler and called through
ctypes, against clegg's simulation. Oracle: the batched kernel (clegg.simulate); in double
precision the C u must equal the simulated u bit for bit (np.array_equal, no tolerance) for the
run's e_meas, because both evaluate the same sums in the same order (clegg.simulation.step)."""
import re
import shutil
import subprocess

import numpy as np
import pytest
from bad_input_cases import refuses, stage
from export_cases import other_loop, paper_loop, run

import clegg
from clegg.cli import main
from clegg.export import build, c99
from clegg.simulation.pack import loop_arrays

try:
    CC, NO_CC = build.find_compiler(), ""
except build.CompilerNotFound as exc:
    CC, NO_CC = None, f"{exc}: the exported C cannot be compiled and compared with clegg on this machine"
needs_cc = pytest.mark.skipif(CC is None, reason=NO_CC)

#: (id, loop factory): the paper's loops with quantizer, noise and TR in both coordinates and with
#: delay, and the stage with other reset elements (2-state GSORE and CgLp2, PI+CI partial reset,
#: CI with a parallel path, the PID before the CgLp so that the trigger is filtered), TR on and off.
CASES = [
    ("mass-tustin-tr-noise", lambda: paper_loop("mass", "tustin")),
    ("mass-physical-tr-noise-delay", lambda: paper_loop("mass", "physical", delay=1)),
    ("mass-tustin-no-tr", lambda: paper_loop("mass", "tustin", tr=False, noise=False)),
    ("stage-tustin-tr-noise", lambda: paper_loop("stage", "tustin")),
    ("stage-physical-no-tr", lambda: paper_loop("stage", "physical", tr=False)),
    ("gsore-tustin-no-tr", lambda: other_loop("gsore", "tustin")),
    ("gsore-physical-tr", lambda: other_loop("gsore", "physical", tr=True)),
    ("cglp2-tustin-tr", lambda: other_loop("cglp2", "tustin", tr=True)),
    ("cglp2-tustin-no-tr-delay", lambda: other_loop("cglp2", "tustin", delay=1)),
    ("pi_ci-physical-tr", lambda: other_loop("pi_ci", "physical", tr=True)),
    ("pi_ci-tustin-no-tr", lambda: other_loop("pi_ci", "tustin")),
    ("ci_parallel-physical-tr", lambda: other_loop("ci_parallel", "physical", tr=True)),
    ("pid_first-tustin-tr", lambda: other_loop("pid_first", "tustin", tr=True)),
    ("pid_first-physical-no-tr", lambda: other_loop("pid_first", "physical")),
]


def _step_body(src, name):
    return src[src.index(f"{name}_real {name}_step("):src.index(f"void {name}_run(")]


@needs_cc
@pytest.mark.parametrize("make_loop", [c[1] for c in CASES], ids=[c[0] for c in CASES])
def test_c_controller_equals_simulation_bit_for_bit(make_loop, tmp_path):
    """Compiled with -std=c99 -O2 -ffp-contract=off -fno-fast-math and -Wall -Wextra -Werror
    -pedantic: NAME_run and NAME_step give the simulated u exactly, and the C state after the run
    equals the Python stepper's."""
    loop = make_loop()
    res = run(loop)
    ex = clegg.export_c(loop, tmp_path, name="ctrl")
    c = build.CompiledController(ex)
    np.testing.assert_array_equal(c.run(res.e_meas), res.u)
    st = clegg.ControllerStepper(loop)
    st.run(res.e_meas)
    np.testing.assert_array_equal(c.x, st.state.x)
    c.init()
    np.testing.assert_array_equal([c.step(e) for e in res.e_meas[:300]], res.u[:300])


@needs_cc
@pytest.mark.parametrize("system", ["mass", "stage"])
@pytest.mark.parametrize("tr", [False, True])
def test_single_precision_deviation_from_double(system, tr, tmp_path):
    """float arithmetic on the paper's loops, replaying the e_meas of a double-precision run
    (5 Hz, quantizer, noise; 2 s, thousands of resets). Measured on this machine: max |u_single -
    u_double| / max |u_double| = 5.5e-7 (mass) and 2.8e-7 (stage), not growing over 30 s. The
    bound 1e-5 is ~100 float epsilons (2^-23): the coefficients are rounded to float once and
    the output sums terms of up to 1e11 * 1e-9 that cancel to u. The deviation must not be 0:
    the single-precision code really computes in float."""
    loop = paper_loop(system, tr=tr)
    res = run(loop, f_hz=5.0, n=20000)
    ex = clegg.export_c(loop, tmp_path, name="ctrl_f", precision="single")
    us = build.CompiledController(ex).run(res.e_meas)
    dev = np.max(np.abs(us - res.u)) / np.max(np.abs(res.u))
    assert 1e-9 < dev < 1e-5, dev
    assert "typedef float ctrl_f_real;" in ex.header.read_text()


@needs_cc
@pytest.mark.parametrize("system", ["mass", "stage"])
def test_single_precision_does_not_drift_over_a_minute(system, tmp_path):
    """The long-run check of float arithmetic: 60 s at 10 kHz (600 000 samples, tens of thousands
    of resets) of the double run's e_meas replayed through the single-precision controller, its
    deviation from the double output in 10 s windows. Measured on this machine: 2.7e-7 to 5.5e-7
    of max |u| in the first window (the transient), 0.5e-7 to 1.9e-7 in the others, not growing.
    A deviation growing linearly in time would make the last window 3 x the first 20 s; the bound
    2 x allows the sqrt(t) growth of a random walk of round-off (1.7 x) but not drift."""
    loop = paper_loop(system, tr=True)
    res = run(loop, f_hz=5.0, n=600_000)
    ex = clegg.export_c(loop, tmp_path, name="ctrl_f", precision="single")
    us = build.CompiledController(ex).run(res.e_meas)
    windows = np.abs(us - res.u).reshape(6, -1).max(axis=1) / np.max(np.abs(res.u))
    assert np.all(windows < 1e-5), windows
    assert windows[-1] <= 2 * windows[:2].max(), windows


@needs_cc
def test_generated_object_calls_nothing(tmp_path):
    """No library call in the step (no libm, no malloc): the object file has no undefined symbol."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm on this machine to list the object's undefined symbols")
    for prec in c99.PRECISIONS:
        ex = clegg.export_c(paper_loop("mass"), tmp_path, name=f"m_{prec}", precision=prec)
        obj = tmp_path / f"m_{prec}.o"
        subprocess.run([CC, *build.EXACT_FLAGS, *build.STRICT_FLAGS, "-c", str(ex.source), "-o", str(obj)],
                       check=True)
        undefined = subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True).stdout
        assert undefined.strip() == ""


@needs_cc
def test_header_compiles_alone_in_a_program(tmp_path):
    """A user's translation unit that includes only NAME.h, strict warnings, linked without -lm."""
    ex = clegg.export_c(other_loop("cglp2", tr=True), tmp_path, name="plant_ctrl", precision="single")
    main_c = tmp_path / "main.c"
    main_c.write_text('#include <stdio.h>\n#include "plant_ctrl.h"\n'
                      "int main(void)\n{\n    plant_ctrl_state s;\n"
                      "    plant_ctrl_real e[3] = {1.0f, -1.0f, 0.5f}, u[3];\n"
                      "    plant_ctrl_init(&s);\n    plant_ctrl_run(&s, e, u, 3);\n"
                      '    printf("%d %.9g\\n", PLANT_CTRL_NX, (double)plant_ctrl_step(&s, 0.25f));\n'
                      "    return 0;\n}\n")
    exe = tmp_path / "prog"
    subprocess.run([CC, *build.EXACT_FLAGS, *build.STRICT_FLAGS, str(main_c), str(ex.source), "-o", str(exe)],
                   check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "6"
    st = clegg.ControllerStepper(other_loop("cglp2", tr=True))
    st.run([1.0, -1.0, 0.5])
    assert float(out[1]) == pytest.approx(st.step(0.25), rel=1e-5)   # float vs double: ~1e-7 apart


def test_literals_are_the_exact_coefficients():
    """Second method: the hexadecimal literals in the source, read back with float.fromhex, are
    (up to sign) exactly the discretized controller's coefficients other than 0 and 1."""
    loop = other_loop("pi_ci", "physical", tr=True)
    _, src, _ = c99.render(loop, "k")
    lits = {abs(float.fromhex(m)) for m in re.findall(r"0x[0-9a-f.]+p[+-]\d+", src)}
    a = loop_arrays(loop)
    coefs = {abs(float(c)) for m in (a.Ka, a.Kb, a.Kc, a.Kd, a.Rm, a.Rn, a.Tc, a.Td) for c in np.ravel(m)}
    assert lits == coefs - {0.0, 1.0}


@pytest.mark.parametrize("make_loop", [c[1] for c in CASES[::3]], ids=[c[0] for c in CASES[::3]])
@pytest.mark.parametrize("precision", c99.PRECISIONS)
def test_op_count_matches_the_code(make_loop, precision):
    """Second method: count the operators in the text of NAME_step (every line of it runs in the
    worst case): ' * ' is a multiply, a binary ' + '/' - ' an add."""
    _, src, info = c99.render(make_loop(), "k", precision)
    body = _step_body(src, "k")
    body = body[body.index("{"):]
    assert body.count(" * ") == info["ops"].multiplies
    assert len(re.findall(r" [+-] ", body)) == info["ops"].adds
    assert len(re.findall(r" (?:[<>]=?|[!=]=) ", body)) == info["ops"].compares == c99.STEP_COMPARES
    assert info["ops_no_reset"].multiplies <= info["ops"].multiplies


def test_op_count_by_hand():
    """Oracle by hand: a Clegg integrator at fs = 1 Hz, Tustin: v = e, u = 0.5 e + xi,
    xi+ = e + xi, reset xi = 0: 1 multiply and 2 adds per step (the reset costs nothing)."""
    loop = clegg.Loop(clegg.systems.mass_plant(), clegg.clegg_integrator(), fs=1.0)
    _, src, info = c99.render(loop, "ci")
    assert info["ops"] == info["ops_no_reset"] == c99.OpCount(1, 2, 7)
    assert "u = 0x1p-1 * e + x0;" in src and "s->x[0] = e + x0;" in src and "x0 = j0;" in src


@pytest.mark.parametrize("precision", c99.PRECISIONS)
def test_header_states_the_coefficient_range(precision):
    """Second method: the range agrees with the hexadecimal literals of the source (every
    coefficient other than 0 and 1 is one, so the extremes are literals or 1); in single precision
    each coefficient rounded to float is within 2^-24 relative (IEEE-754 round to nearest)."""
    loop = paper_loop("stage", "physical")
    h, src, info = c99.render(loop, "k", precision)
    r = info["coefficients"]
    lits = {abs(float.fromhex(m)) for m in re.findall(r"0x[0-9a-f.]+p[+-]\d+", src)}
    if precision == "double":
        assert min(lits) >= r["min_abs"] and max(lits) <= r["max_abs"]
        assert {r["min_abs"], r["max_abs"]} <= lits | {1.0}
        assert "max_rel_rounding" not in r
    else:  # the float literals are the rounded coefficients: only the count and the bound are checked
        assert 0 < r["max_rel_rounding"] <= 2.0 ** -24
    assert f"|c| from {r['min_abs']:.3g} to {r['max_abs']:.3g}" in h
    assert 0 < r["min_abs"] <= r["max_abs"] and r["n_nonzero"] >= len(lits)  # distinct values <= count


def test_header_names_the_loop(tmp_path):
    loop = paper_loop("stage", "physical", delay=1)
    ex = clegg.export_c(loop, tmp_path / "new" / "dir", name="stage_ctrl")
    h = ex.header.read_text()
    for s in ("CgLp-PID", "K = 16.41", "fs = 10000 Hz", "rho = 0.001333333333 s, hold = 13 samples",
              "'physical'", "delay in the simulated loop: 1", "Plant-independent", str(ex.ops),
              "#define STAGE_CTRL_HOLD 13UL", "stage_ctrl_step(stage_ctrl_state *s, stage_ctrl_real e)",
              "apply the u"):
        assert s in h, s
    assert "clegg/simulation/step.py" in ex.source.read_text()
    assert "3.038e4" not in h and "243.3" not in h          # nothing of the plant
    assert ex.hold_samples == 13 and ex.delay == 1 and ex.nstates == 4
    assert any(str(ex.ops) in line for line in ex.summary())


def test_bad_arguments(tmp_path):
    loop = paper_loop("mass")
    with pytest.raises(TypeError, match="loop must be a clegg.Loop"):
        clegg.export_c(loop.controller, tmp_path)
    for bad in ("9lives", "a-b", "int", "x" * 32, ""):
        with pytest.raises(ValueError, match="name must be a C identifier"):
            clegg.export_c(loop, tmp_path, name=bad)
    with pytest.raises(TypeError, match="name must be a string"):
        clegg.export_c(loop, tmp_path, name=3)
    with pytest.raises(ValueError, match="precision must be one of"):
        clegg.export_c(loop, tmp_path, precision="half")
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="out_dir must be a folder"):
        clegg.export_c(loop, tmp_path / "f")
    with pytest.raises(TypeError, match="out_dir must be a path"):
        clegg.export_c(loop, 3)
    with pytest.raises(ValueError, match="exceeds 4294967294"):
        clegg.export_c(loop.with_(time_regularization=clegg.TimeRegularization(1e6)), tmp_path)
    huge = loop.with_(controller=clegg.systems.mass_controller().scaled(1e40))
    with pytest.raises(ValueError, match="overflows float"):
        clegg.export_c(huge, tmp_path, precision="single")


def test_cli_export(tmp_path, capsys):
    assert main(["export", "examples/mass.toml", "--k", "2.5", "--out", str(tmp_path), "--name", "mass_ctrl"]) == 0
    out = capsys.readouterr().out
    assert "k = 2.5, rho = " in out and "worst case (with a reset): 19 multiplies, 14 adds, 7 compares" in out
    assert (tmp_path / "mass_ctrl.h").is_file() and (tmp_path / "mass_ctrl.c").is_file()
    # the study's TR setting is what clegg run simulated: rho = 1/(2 k f_c), f_c the study's tr_fc_hz
    # (149.92 Hz, Table I's wc; the SIDF loop crosses at 171.2 Hz, which would give another hold)
    _, opt = clegg.studyfile.study_file.build(clegg.studyfile.study_file.load("examples/mass.toml"))
    rho = 1 / (2 * 2.5 * opt["tr_fc_hz"])
    assert clegg.hold_samples(rho, 10e3) != clegg.hold_samples(1 / (2 * 2.5 * 171.2), 10e3)
    assert f"hold = {clegg.hold_samples(rho, 10e3)} samples" in (tmp_path / "mass_ctrl.h").read_text()


def test_cli_export_mistakes_are_one_line(tmp_path, capsys):
    assert main(["export", "examples/mass.toml", "--out", str(tmp_path)]) == 2      # three tr_k
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--k" in err
    assert main(["export", "examples/mass.toml", "--k", "0", "--out", str(tmp_path), "--name", "a b"]) == 2
    assert "name must be a C identifier" in capsys.readouterr().err
    assert main(["export", "nope.toml", "--k", "0", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("export name a keyword", lambda: clegg.export_c(stage(), "/tmp/never", name="int"), ValueError,
     "name must be a C identifier.*got 'int'"),
    ("export name with a space", lambda: clegg.export_c(stage(), "/tmp/never", name="my ctrl"), ValueError,
     "name must be a C identifier.*got 'my ctrl'"),
    ("export name a number", lambda: clegg.export_c(stage(), "/tmp/never", name=3), TypeError, "name must be a string"),
    ("export name empty", lambda: clegg.export_c(stage(), "/tmp/never", name=""), ValueError, "name must be a C"),
    ("export name 40 characters", lambda: clegg.export_c(stage(), "/tmp/never", name="a" * 40), ValueError,
     "1-31 characters"),
    ("export precision", lambda: clegg.export_c(stage(), "/tmp/never", precision="half"), ValueError,
     r"precision must be one of .*got 'half'"),
    ("export out a file", lambda: clegg.export_c(stage(), __file__), ValueError, "out_dir must be a folder"),
    ("export out a number", lambda: clegg.export_c(stage(), 3), TypeError, "out_dir must be a path"),
    ("export loop not a Loop", lambda: clegg.export_c("x", "/tmp/never"), TypeError, "loop must be a clegg.Loop"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
