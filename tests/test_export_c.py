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
from export_cases import FIXED_LAWS, fixed_errors, fixed_loop, fixed_reference, other_loop, paper_loop, run

import clegg
from clegg.cli import main
from clegg.export import build, c99, fixed_c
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


# ---------------------------------------------------------------- fixed point
#: (law, rounding, overflow, reset coordinates, delay): every law under both roundings and both
#: overflow behaviours, TR on, delay 0 and 1 among them. Tustin coordinates: in 'physical' ones
#: the mass loop's reset map has round-off entries of 1e-20 and less, which fixed_coefficients
#: refuses (their products would be shifted by more than 62 bits).
FIXED_CASES = [(law, rnd, ov, "tustin", (i + j) % 2)
               for i, law in enumerate(FIXED_LAWS) for j, (rnd, ov) in
               enumerate([("round", "saturate"), ("round", "wrap"), ("floor", "saturate"), ("floor", "wrap")])]


def _fixed_step_body(src, name):
    return src[src.index(f"int32_t {name}_step("):src.index(f"void {name}_run(")]


@needs_cc
@pytest.mark.parametrize("law, rounding, overflow, coords, delay", FIXED_CASES,
                         ids=["-".join(map(str, c)) for c in FIXED_CASES])
def test_integer_c_equals_the_integer_step_bit_for_bit(law, rounding, overflow, coords, delay, tmp_path):
    """Oracles: a plain Python loop over clegg.simulation.fixed_step.controller_step_fixed
    (export_cases.fixed_reference) and ControllerStepper. Integers, so equal with no tolerance:
    on 20 000 samples (sinusoids, noise, spikes beyond the 16-bit input word; states sized too
    small so that they overflow; TR on) NAME_run gives the same U, and NAME_step sample by sample
    the same state X, reset instants and overflow count; on the double errors, NAME_input then
    NAME_step gives the integer step's float path (its input conversion) exactly. Compiled with
    the strict warnings (-Wall -Wextra -Werror -pedantic)."""
    loop = fixed_loop(law, rounding, overflow, coords, delay=delay)
    es = fixed_errors()
    fc = clegg.ControllerStepper(loop).coefficients
    E = np.clip(np.floor(es * 2.0 ** fc.f_in + 0.5), -2 ** 31, 2 ** 31 - 1).astype(np.int64)
    assert np.abs(E).max() > 2 ** 15                                  # beyond the input word
    U, X, resets, ovs, _ = fixed_reference(loop, E * 2.0 ** -fc.f_in)  # exactly E after conversion
    assert resets.sum() > 20 and ovs[-1] > 0, (resets.sum(), ovs[-1])
    ex = clegg.export_c(loop, tmp_path, name="fx")
    assert ex.precision == "fixed" and ex.delay == delay and ex.hold_samples == loop.hold_samples > 0
    assert "(fixed point, integer C, 4 states" in ex.summary()[0] and ex.arithmetic["rounding"] == rounding
    c = build.CompiledController(ex)
    np.testing.assert_array_equal(c.run(E), U)
    st = clegg.ControllerStepper(loop)
    np.testing.assert_array_equal(st.run_counts(E), U)
    np.testing.assert_array_equal(c.x, st.state.X)
    assert c.overflows == st.overflows == ovs[-1]
    assert c.state.last_sign == st.state.last_sign
    c.init()
    for k in range(E.size):   # after a reset the hold counter is 1; else above (hold > 0, it starts at hold + 1)
        assert (c.step(int(E[k])), c.overflows, c.state.since == 1) == (U[k], ovs[k], resets[k]), k
        np.testing.assert_array_equal(c.x, X[k])
    # the double errors through NAME_input: the integer step's own input conversion
    Uf, Xf, _, ovf, _ = fixed_reference(loop, es[:5000])
    c.init()
    Uc = [c.step(c.input(e)) for e in es[:5000]]
    np.testing.assert_array_equal(Uc, Uf)
    assert c.overflows == ovf[-1] and np.array_equal(c.x, Xf[-1])
    st.reset_state()
    np.testing.assert_array_equal([c.output(u) for u in Uc], st.run(es[:5000]))


@needs_cc
@pytest.mark.parametrize("rounding", ["round", "floor"])
@pytest.mark.parametrize("overflow", ["saturate", "wrap"])
def test_integer_primitives_equal_fixed_step(rounding, overflow, tmp_path):
    """The C helpers NAME_shr, NAME_fit, NAME_shift_fit and NAME_mac (a program that includes
    NAME.c) against fixed_step's shift, fit, shift_fit and mac on random and extreme operands:
    negative values, halves, every shift from -62 to 62 (left shifts beyond int64, which the
    controllers above rarely reach), words from 2 to 62 bits. Integers: equal."""
    from clegg.simulation import fixed_step as F
    loop = fixed_loop("zero_crossing", rounding, overflow)
    fc = clegg.ControllerStepper(loop).coefficients
    clegg.export_c(loop, tmp_path, name="hx")  # hx.h, hx.c
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "hx.c"\nint main(void)\n{\n    long long p, a, c, x;\n    int sh, bits;\n'
        '    while (scanf("%lld %lld %d %d %lld %lld", &a, &p, &sh, &bits, &c, &x) == 6) {\n'
        '        uint64_t o1 = 0U, o2 = 0U;\n'
        '        const int64_t f = hx_fit(p, bits, &o1);\n        const int64_t s = hx_shift_fit(p, sh, bits, &o2);\n'
        '        uint64_t o3 = 0U;\n        const int64_t m = hx_mac(a, c, x, sh, &o3);\n'
        '        printf("%lld %d %lld %d %lld %d %lld\\n", (long long)f, (int)o1, (long long)s, (int)o2,\n'
        '               (long long)m, (int)o3, (long long)(sh > 0 ? hx_shr(p, sh) : 0));\n    }\n    return 0;\n}\n')
    exe = tmp_path / "prog"
    subprocess.run([CC, *build.EXACT_FLAGS, str(tmp_path / "main.c"), "-I", str(tmp_path), "-o", str(exe)],
                   check=True)
    rng = np.random.default_rng(11)
    n = 6000
    mag = rng.integers(0, 62, n)
    p = np.array([int(rng.integers(-(2 ** int(b)), 2 ** int(b))) for b in mag], np.int64)
    p[:8] = [0, 1, -1, 2 ** 61, -(2 ** 61), 2 ** 62 - 1, -(2 ** 62), 3]
    sh = rng.integers(-62, 63, n)
    bits = rng.integers(2, 63, n)
    acc_bits = fc.words[3]
    acc = np.array([int(rng.integers(-(2 ** (acc_bits - 1)), 2 ** (acc_bits - 1))) for _ in range(n)], np.int64)
    c = rng.integers(-(2 ** 31) + 1, 2 ** 31, n)       # the mac's operands: a coefficient and a signal
    x = rng.integers(-(2 ** 31), 2 ** 31, n)
    rows = "\n".join(" ".join(map(str, v)) for v in zip(acc, p, sh, bits, c, x))
    out = subprocess.run([str(exe)], input=rows, capture_output=True, text=True, check=True).stdout.split("\n")
    r, o = fc.rounding, fc.overflow
    for i in range(n):
        q, s_, b = np.int64(p[i]), int(sh[i]), int(bits[i])
        want = (*F.fit(q, b, o), *F.shift_fit(q, s_, r, b, o),
                *F.mac(np.int64(acc[i]), np.int64(c[i]), np.int64(x[i]), s_, r, acc_bits, o),
                int(p[i]) >> s_ if s_ > 0 else 0)
        assert tuple(int(v) for v in out[i].split()) == tuple(int(v) for v in want), (i, int(p[i]), s_, b)
    assert sum(1 for s_, q in zip(sh, p) if s_ < 0 and abs(int(q)) >= 2 ** (62 + int(s_))) > 100  # beyond int64


@needs_cc
def test_integer_input_conversion_by_hand(tmp_path):
    """NAME_input against fixed_step.convert_input on the edge cases: halves (rounded up, or
    floored), negatives, values beyond the word and beyond 2**62, +-inf and NaN; each counted
    overflow appears in the state's counter."""
    from clegg.simulation.fixed_step import convert_input
    for rounding, overflow in (("round", "saturate"), ("floor", "wrap")):
        loop = fixed_loop("zero_crossing", rounding, overflow)
        fc = clegg.ControllerStepper(loop).coefficients
        c = build.CompiledController(clegg.export_c(loop, tmp_path / rounding, name="cv"))
        lsb = 2.0 ** -fc.f_in
        for t in (0.5, -0.5, 1.5, -1.5, 2.49, -2.51, 0.0, -0.0, 32767.4, 32767.5, -32768.5, -32769.0, 40000.0,
                  -1e6, 2.0 ** 62, 2.0 ** 63, -2.0 ** 70, 1e300, float("inf"), float("-inf"), float("nan")):
            before = c.overflows
            want, o = convert_input(t * lsb, fc.f_in, fc.words[0], fc.rounding, fc.overflow)
            assert (c.input(t * lsb), c.overflows - before) == (int(want), o), (rounding, t)


@pytest.mark.parametrize("law", list(FIXED_LAWS))
def test_integer_step_has_no_floating_point(law):
    """grep: the text of NAME_step, NAME_init and NAME_run has no double, no float and no
    floating literal; the shifts are literals (one NAME_mac per nonzero coefficient, counted
    as ops.multiplies) and the reset decision's comparisons are the counted ones."""
    _, src, info = c99.render(fixed_loop(law), "k")
    body = _fixed_step_body(src, "k")
    init_run = src[src.index("void k_init("):src.index("#ifndef K_NO_FLOAT")]
    for text in (body, init_run):
        assert not re.search(r"\b(double|float)\b|0x1p|\d\.\d", text)
    calls = re.findall(r"k_mac\((?:0|acc|v|w), (-?\d+), (\w+), (-?\d+), &ov\)", body)
    assert len(calls) == body.count("k_mac(") == info["ops"].multiplies
    assert all(int(c) != 0 for c, _, _ in calls)
    decision = body[body.index("{"):body.index("/* output and state update */")] + body[body.index("if (s->since"):]
    n_cmp = len(re.findall(r" (?:[<>]=?|[!=]=) ", decision))
    assert n_cmp == info["ops"].compares == fixed_c.LAW_COMPARES[law]


@needs_cc
def test_integer_export_without_float_compiles_for_integer_only_targets(tmp_path):
    """With NAME_NO_FLOAT defined the whole translation unit compiles with -mgeneral-regs-only
    (gcc, clang: any floating-point operation is an error) and calls nothing (no undefined
    symbol); without it the double helpers use no library function either."""
    nm = shutil.which("nm")
    ex = clegg.export_c(fixed_loop("hysteresis", overflow="wrap"), tmp_path, name="ix")
    for extra in (["-DIX_NO_FLOAT", "-mgeneral-regs-only"], []):
        obj = tmp_path / "ix.o"
        p = subprocess.run([CC, *build.EXACT_FLAGS, *build.STRICT_FLAGS, *extra, "-c", str(ex.source), "-o", str(obj)],
                           capture_output=True, text=True)
        if p.returncode and "general-regs-only" in p.stderr:
            pytest.skip(f"{CC} has no -mgeneral-regs-only on this target")
        assert p.returncode == 0, p.stderr
        if nm:
            assert subprocess.run([nm, "-u", str(obj)], capture_output=True, text=True, check=True).stdout.strip() == ""


@needs_cc
def test_integer_export_is_free_of_undefined_behaviour(tmp_path):
    """Compiled with -fsanitize=undefined (signed overflow, shifts of negative values or by too
    much, out-of-range conversions abort the program), a program steps the wrapping and the
    saturating controller through the error sequence with its overflows: it runs to the end and
    prints the U of the integer step."""
    for ov in ("wrap", "saturate"):
        loop = fixed_loop("band", "floor" if ov == "wrap" else "round", ov)
        es = fixed_errors(6000)
        U = fixed_reference(loop, es)[0]
        d = tmp_path / ov
        ex = clegg.export_c(loop, d, name="ub")
        (d / "main.c").write_text(
            '#include <stdio.h>\n#include "ub.h"\nint main(void)\n{\n    ub_state s;\n    double e;\n'
            '    ub_init(&s);\n    while (scanf("%lf", &e) == 1) {\n        printf("%ld\\n", (long)ub_step(&s, '
            'ub_input(&s, e)));\n    }\n    return 0;\n}\n')
        exe = d / "prog"
        p = subprocess.run([CC, "-std=c99", "-O1", "-fsanitize=undefined", "-fno-sanitize-recover=all",
                            str(d / "main.c"), str(ex.source), "-o", str(exe)], capture_output=True, text=True)
        if p.returncode:
            pytest.skip(f"no undefined-behaviour sanitizer here: {p.stderr.strip().splitlines()[-1:]}")
        out = subprocess.run([str(exe)], input="\n".join(float.hex(float(e)) for e in es), capture_output=True,
                             text=True, check=True)
        assert out.stderr == ""
        np.testing.assert_array_equal(np.array(out.stdout.split(), np.int64), U)


def test_integer_header_states_the_formats():
    """The #defines and the comment give the formats of clegg.FixedPoint; the LSB defines are
    2**-frac exactly; the hold and the law's delta at the trigger's scale are there."""
    loop = fixed_loop("band", delay=1)
    h, src, info = c99.render(loop, "fxb")
    fc = clegg.ControllerStepper(loop).coefficients
    defs = dict(re.findall(r"#define (FXB_\w+) (\S+)", h))
    assert int(defs["FXB_IN_BITS"]) == fc.words[0] and int(defs["FXB_IN_FRAC"]) == fc.f_in
    assert float.fromhex(defs["FXB_IN_LSB"]) == 2.0 ** -fc.f_in
    assert [int(defs[f"FXB_X{i}_FRAC"]) for i in range(len(fc.f_x))] == fc.f_x.tolist()
    assert float.fromhex(defs["FXB_U_LSB"]) == 2.0 ** -fc.f_out and int(defs["FXB_U_FRAC"]) == fc.f_out
    assert int(defs["FXB_ACC_BITS"]) == 28 and int(defs["FXB_GUARD_BITS"]) == fc.guard == 6
    assert defs["FXB_DELTA"] == f"INT64_C({fc.delta})" and fc.delta > 0
    assert defs["FXB_HOLD"] == f"{loop.hold_samples}UL" and defs["FXB_OVERFLOW_WRAP"] == "0"
    assert "int32_t fxb_step(fxb_state *s, int32_t e);" in h and "uint64_t overflows;" in h
    assert "apply the U" in h and "6 guard bits" in h
    assert info["arithmetic"]["f_x"] == fc.f_x.tolist() and info["arithmetic"]["overflow"] == "saturate"
    # every integer coefficient and shift of the step is in the source's comment
    for name in ("Ka", "Kb", "Kc", "Kd", "Tc", "Td", "Rm", "Rn"):
        assert f" *   {name}" in src


def test_integer_export_precision():
    """A fixed-point loop exports integer C; a float precision for it, or 'fixed' for a double
    loop, is refused naming both; the double export of the same loop without arithmetic is
    unchanged (the render of loop.with_(arithmetic=None) is the double one)."""
    loop = fixed_loop("zero_crossing")
    assert c99.render(loop, "k", "fixed")[2]["precision"] == "fixed"
    with pytest.raises(ValueError, match="precision='single': this loop's controller runs in fixed point"):
        c99.render(loop, "k", "single")
    with pytest.raises(ValueError, match="precision='fixed' needs a loop with arithmetic"):
        c99.render(paper_loop("mass"), "k", "fixed")
    base = loop.with_(arithmetic=None)
    assert c99.render(base, "k")[1] == c99.render(base, "k", "double")[1]
    assert "typedef double k_real;" in c99.render(base, "k")[0]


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
    ("export precision fixed, double loop", lambda: clegg.export_c(stage(), "/tmp/never", precision="fixed"),
     ValueError, "precision='fixed' needs a loop with arithmetic=clegg.FixedPoint"),
    ("export precision double, fixed loop",
     lambda: clegg.export_c(stage().with_(arithmetic=clegg.FixedPoint(32, 30)), "/tmp/never", precision="double"),
     ValueError, "precision='double': this loop's controller runs in fixed point"),
    ("export out a file", lambda: clegg.export_c(stage(), __file__), ValueError, "out_dir must be a folder"),
    ("export out a number", lambda: clegg.export_c(stage(), 3), TypeError, "out_dir must be a path"),
    ("export loop not a Loop", lambda: clegg.export_c("x", "/tmp/never"), TypeError, "loop must be a clegg.Loop"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
