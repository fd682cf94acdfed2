"""Integer C99 for a loop with ``arithmetic=FixedPoint(...)``: ``export_c`` writes the
controller's integer sample, ``clegg.simulation.fixed_step.controller_step_fixed``, operation for
operation (``templates/fixed.c.in``).

``int32_t`` holds the signals and the coefficients, ``int64_t`` the products and the sums; every
product's shift is a literal argument of ``NAME_mac``, the rounding and the overflow behaviour
are written into the helpers ``NAME_shr``, ``NAME_fit`` and ``NAME_shift_fit``. The step takes the
error as the integer ``E`` of the input format and returns the integer output ``U``; it has no
floating point. ``NAME_input`` (double ``e`` to ``E``, as ``fixed_step.convert_input``) and
``NAME_output`` (``U`` to the double ``u``) are separate and can be left out
(``NAME_NO_FLOAT``).
"""
from __future__ import annotations

from ..simulation.fixed_step import COEFFICIENTS
from . import ctext as ct

#: Comparisons the step writes for each law (the reset decision, the hold and its saturation;
#: the helpers' range checks not counted): as the double export, and the sector law's sign test
#: (four signs, the hold, the saturation).
LAW_COMPARES = {**ct.LAW_COMPARES, "sector": 6}

_FIT_SATURATE = """/* n fitted to a signed word of bits bits (2 to 62): saturated (clamped), and counted */
static int64_t ${name}_fit(int64_t n, int bits, uint64_t *ov)
{
    const int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
    if (n > hi) {
        *ov += 1U;
        return hi;
    }
    if (n < -hi - 1) {
        *ov += 1U;
        return -hi - 1;
    }
    return n;
}"""

_FIT_WRAP = """/* n fitted to a signed word of bits bits (2 to 62): wrapped (its low bits kept, two's
 * complement), and counted */
static int64_t ${name}_fit(int64_t n, int bits, uint64_t *ov)
{
    const int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
    const uint64_t m = (uint64_t)1 << bits;
    uint64_t r;
    if (n <= hi && n >= -hi - 1) {
        return n;
    }
    *ov += 1U;
    r = (uint64_t)n & (m - 1U);
    return r > (uint64_t)hi ? (int64_t)r - (int64_t)m : (int64_t)r;
}"""

_LEFT_SATURATE = """            const int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
            *ov += 1U;
            return p > 0 ? hi : -hi - 1;"""

_LEFT_WRAP = """            /* the low bits of the exact product p 2^-sh */
            const int64_t hi = ((int64_t)1 << (bits - 1)) - 1;
            const uint64_t m = (uint64_t)1 << bits;
            const uint64_t r = ((uint64_t)p << -sh) & (m - 1U);
            *ov += 1U;
            return r > (uint64_t)hi ? (int64_t)r - (int64_t)m : (int64_t)r;"""


#: The input conversion's rounding to nearest, halves up, exact (``t + 0.5`` would itself round).
_ROUND_UP = """if (t - (double)n >= 0.5) {
            n += 1;                          /* halves up, exactly */
        }"""


def _terms(c0, s0, C, S, xs):
    """``[(c, sh, var)]`` of a row ``c0 e + C[0] x0 + ...`` with its nonzero integer coefficients."""
    out = [(int(c0), int(s0), "e")] + [(int(c), int(s), x) for c, s, x in zip(C, S, xs)]
    return [t for t in out if t[0] != 0]


def _row(lhs, terms, indent, name):
    """``lhs`` = the row's sum in the accumulator, one ``NAME_mac`` per term (left to right, as
    ``fixed_step.row_sum``): ``(lines, OpCount, variables read)``."""
    if not terms:
        return [f"{indent}{lhs} = 0;"], ct.NO_OPS, set()
    lines = [f"{indent}{lhs} = {name}_mac({'0' if i == 0 else lhs}, {c}, {v}, {s}, &ov);"
             for i, (c, s, v) in enumerate(terms)]
    return lines, ct.OpCount(len(terms), len(terms) - 1, 0), {v for _, _, v in terms}


def _block_comment(label, ints, frac, shifts):
    """Comment lines of one coefficient block: per row the integers, their fractions and shifts."""
    import numpy as np
    C, F, S = (np.atleast_2d(np.asarray(m)) for m in (ints, frac, shifts))
    out = []
    for i in range(C.shape[0]):
        tag = label if C.shape[0] == 1 else f"{label}[{i}]"
        out.append(f" *   {tag}: C = {' '.join(map(str, C[i]))}; F = {' '.join(map(str, F[i]))}; "
                   f"shift = {' '.join(map(str, S[i]))}")
    return out


def _step_code(a, fc, name, kind):
    """The statements of the integer ``NAME_step``: ``(substitutions, OpCount worst case, OpCount
    without a reset)``."""
    NAME = name.upper()
    n = a.Ka.shape[0]
    xs = [f"x{i}" for i in range(n)]
    I, S = fc.ints, fc.shifts
    ind = " " * 4
    cast_x = f"{name}_shift_fit(acc, {NAME}_GUARD_BITS, {NAME}_X_BITS, &ov)"

    def rows(M, SM, v, Sv, indent):
        M, SM = M.reshape(n, n), SM.reshape(n, n)
        return [_row("acc", _terms(v[i], Sv[i], M[i], SM[i], xs), indent, name) for i in range(n)]

    trig, ops_trig, used = _row("v", _terms(I["Td"], S["Td"], I["Tc"], S["Tc"], xs), ind, name)
    if kind == "sector":
        wl, ops_w, used_w = _row("w", _terms(I["Wd"], S["Wd"], I["Wc"], S["Wc"], xs), ind, name)
        trig, ops_trig, used = trig + wl, ops_trig + ops_w, used | used_w
    outl, ops_out, used_out = _row("acc", _terms(I["Kd"], S["Kd"], I["Kc"], S["Kc"], xs), ind, name)
    upd = rows(I["Ka"], S["Ka"], I["Kb"], S["Kb"], ind)
    deep = ind * (2 if kind in ("band", "sector") else 3)
    rst = rows(I["Rm"], S["Rm"], I["Rn"], S["Rn"], deep)
    used = used | used_out | set().union(*(r[2] for r in upd)) | set().union(*(r[2] for r in rst))

    reset = [f"{deep}int64_t {', '.join(f't{i}' for i in range(n))};"]
    for i, (lines, _, _) in enumerate(rst):   # every row from the state before the reset
        reset += lines + [f"{deep}t{i} = {cast_x};"]
    reset += [f"{deep}{x} = t{i};" for i, x in enumerate(xs)]
    update = []
    for i, (lines, _, _) in enumerate(upd):
        update += lines + [f"{ind}s->x[{i}] = (int32_t){cast_x};"]
    output = outl + [f"{ind}u = (int32_t){name}_shift_fit(acc, {NAME}_GUARD_BITS, {NAME}_U_BITS, &ov);"]

    ops_no_reset = (ops_trig + ops_out + sum((r[1] for r in upd), ct.NO_OPS)
                    + ct.OpCount(0, 0, LAW_COMPARES[kind]))
    ops_reset = sum((r[1] for r in rst), ct.NO_OPS)
    trigger = "\n".join(trig)
    reset_block = "\n".join(reset)
    if kind == "sector":
        r = f"{ind * 2}/* reset map (reset coordinates '{a.coordinates}') */\n{reset_block}\n{ind * 2}s->since = 0UL;"
        dec = {"decision": "\n".join([
            f"{ind}/* reset trigger v and the reset element's output w before the reset */",
            f"{ind}/* sector reset (eps = 0): a reset while v and w have opposite signs */",
            trigger,
            f"{ind}if (((v > 0 && w < 0) || (v < 0 && w > 0)) && s->since > {NAME}_HOLD) {{", r, f"{ind}}}"]),
            "state_extra": "", "init_extra": ""}
    else:
        dec = ct.decision_code(kind, trigger, reset_block, f"{NAME}_DELTA", "int64_t", NAME, "double", a.coordinates)
        dec = {**dec, "decision": dec["decision"].replace(" > 0.0)", " > 0)").replace(" < 0.0)", " < 0)")}
    flag = "int hit;" if kind == "band" else ("" if kind == "sector" else "int sg;")
    decl = [f"{ind}int64_t v, {'w, ' if kind == 'sector' else ''}acc;"] + ([f"{ind}{flag}"] if flag else []) \
        + [f"{ind}int32_t u;"] + [f"{ind}(void){x};" for x in ["e", *xs] if x not in used]
    code = {"load_state": "\n".join(f"{ind}int64_t {x} = s->x[{i}];" for i, x in enumerate(xs)),
            "declarations": "\n".join(decl), "output": "\n".join(output), "update_block": "\n".join(update),
            "decision": dec["decision"], "state_extra": dec["state_extra"], "init_extra": dec["init_extra"]}
    return code, ops_no_reset + ops_reset, ops_no_reset


def _format_lines(fp, fc):
    """The formats, for the header comment."""
    rnd = ("round to nearest, halves up (floor(t + 1/2))" if fp.rounding == "round"
           else "floor (truncation towards minus infinity)")
    cf = ("each its own binary point (the most fractional bits with which it fits)"
          if fp.coefficient_frac_bits is None else f"{fp.coefficient_frac_bits} fractional bits")
    w_in, w_x, w_u, w_acc = fc.words
    lines = ["Arithmetic: fixed point (clegg.FixedPoint), two's-complement integers:",
             f"  input e:      {w_in}-bit words, {fc.f_in} fractional bits (e = E 2^-{fc.f_in}, "
             "in the plant output's unit)",
             f"  states x:     {w_x}-bit words, fractional bits per state {fc.f_x.tolist()}",
             f"  output u:     {w_u}-bit words, {fc.f_out} fractional bits (u = U 2^-{fc.f_out}, "
             "in the plant input's unit)",
             f"  coefficients: {fp.coefficient_bits}-bit words, {cf};",
             f"                largest relative quantization error {fc.max_rel_error:.3g}",
             f"  sums:         {w_acc}-bit accumulators (int64_t), {fc.guard} guard bits beyond their "
             "destination's fraction",
             f"  rounding:     {rnd}",
             f"  overflow:     {fp.overflow} ("
             + ("clamped to the word's range" if fp.overflow == "saturate" else "the low bits kept, two's complement")
             + "), every fitting that changes a value counted"]
    return lines


def _defines(fp, fc, a, NAME):
    w_in, w_x, w_u, w_acc = fc.words

    def lsb(f):
        return ct.literal(2.0 ** -int(f), "double")

    d = [(f"{NAME}_IN_BITS", w_in, "word of the error E"), (f"{NAME}_IN_FRAC", fc.f_in, "its fractional bits"),
         (f"{NAME}_IN_LSB", lsb(fc.f_in), "the value of one count of E"),
         (f"{NAME}_X_BITS", w_x, "word of every state")]
    for i, f in enumerate(fc.f_x):
        d += [(f"{NAME}_X{i}_FRAC", int(f), f"fractional bits of state {i}"),
              (f"{NAME}_X{i}_LSB", lsb(f), f"the value of one count of state {i}")]
    d += [(f"{NAME}_U_BITS", w_u, "word of the output U"), (f"{NAME}_U_FRAC", fc.f_out, "its fractional bits"),
          (f"{NAME}_U_LSB", lsb(fc.f_out), "the value of one count of U"),
          (f"{NAME}_COEF_BITS", fp.coefficient_bits, "word of every coefficient"),
          (f"{NAME}_ACC_BITS", w_acc, "word of every sum (held in int64_t)"),
          (f"{NAME}_GUARD_BITS", fc.guard, "fractional bits of a sum beyond its destination's"),
          (f"{NAME}_ROUNDING_FLOOR", int(fp.rounding == "floor"),
           "1: right shifts and the input conversion floor; 0: round to nearest, halves up"),
          (f"{NAME}_OVERFLOW_WRAP", int(fp.overflow == "wrap"), "1: a value outside its word wraps; 0: saturates")]
    if a.law in (1, 2):    # band, hysteresis: delta at the trigger sum's scale
        d.append((f"{NAME}_DELTA", f"INT64_C({int(fc.delta)})",
                  f"the law's delta at the trigger's scale, round(delta 2^{fc.f_in + fc.guard})"))
    width = max(len(k) + len(str(v)) for k, v, _ in d) + 9
    return "\n".join(f"{f'#define {k} {v}':<{width}} /* {c} */" for k, v, c in d)


def render(loop, a, fc, name):
    """``(header, source, info)`` of the integer export (``c99.render`` for a fixed-point loop)."""
    from .._version import __version__
    fp = loop.arithmetic
    kind = loop.reset_law.kind
    NAME = name.upper()
    n = a.Ka.shape[0]
    code, ops, ops_no_reset = _step_code(a, fc, name, kind)
    delay = ([" * With one sample of computational delay (as the loop was simulated): apply the U",
              " * returned at sample k during sample k + 1 (hold 0 before the first); clegg's u traces",
              " * are the values returned."] if loop.delay else
             [" * Apply U at once (the loop was simulated without computational delay)."])
    blocks = [b for b in COEFFICIENTS if kind == "sector" or b not in ("Wc", "Wd")]
    coef = []
    for b in blocks:
        coef += _block_comment(b, fc.ints[b], fc.frac[b], fc.shifts[b])
    rng = {**ct.coefficient_range(a, "double"), "max_rel_quantization": fc.max_rel_error}
    ops_lines = [f"   worst case (a step that resets): {ops}",
                 f"   without a reset:                 {ops_no_reset}",
                 "   (integer products int32 x int32 -> int64 and additions of the sums; compares of the",
                 "    reset decision; each term's shift and fitting in the helpers, a few shifts and",
                 "    compares, not counted; no division, no library call, no floating point)"]
    fmt = _format_lines(fp, fc)
    if kind in ("band", "hysteresis"):
        fmt.append(f"  reset law's delta at the trigger sum's scale: {NAME}_DELTA = {fc.delta}")
    fmt += ["The step is clegg's integer controller sample (clegg.simulation.fixed_step), bit for bit,",
            "on every C99 compiler."]
    subs = {
        "name": name, "NAME": NAME, "guard": f"{NAME}_H", "version": __version__,
        "loop_comment": ct.comment_block(["Exported from a clegg Loop:"]
                                         + ["  " + ln for ln in ct.loop_lines(loop, a)]),
        "formats_comment": ct.comment_block(fmt), "format_defines": _defines(fp, fc, a, NAME),
        "ops_comment": ct.comment_block(ops_lines), "delay_comment": "\n".join(delay),
        "range_comment": ct.comment_block([f"Coefficients of the step (before quantization): "
                                           f"{ct.range_text(rng)}."]),
        "nx": n, "hold": a.hold_samples, "coefficients_comment": "\n".join(coef),
        "fit_code": (_FIT_WRAP if fp.overflow == "wrap" else _FIT_SATURATE).replace("${name}", name),
        "left_overflow": _LEFT_WRAP if fp.overflow == "wrap" else _LEFT_SATURATE,
        "shift_rounding": "rounded to nearest, halves up" if fp.rounding == "round" else "floored",
        "right_shift_operand": "p + ((int64_t)1 << (sh - 1))" if fp.rounding == "round" else "p",
        "input_rounding": "rounded to nearest (halves up)" if fp.rounding == "round" else "floored",
        "input_round_up": _ROUND_UP if fp.rounding == "round" else "/* floored */",
        "in_scale": ct.literal(2.0 ** fc.f_in, "double"),
        **code,
    }
    header = ct.template("fixed.h.in").substitute(subs)
    source = ct.template("fixed.c.in").substitute(subs)
    arith = {**fp.describe(), "f_in": fc.f_in, "f_x": fc.f_x.tolist(), "f_out": fc.f_out, "guard_bits": fc.guard,
             "delta": fc.delta, "max_rel_error": fc.max_rel_error}
    info = {"name": name, "precision": "fixed", "nstates": n, "hold_samples": a.hold_samples, "delay": loop.delay,
            "ops": ops, "ops_no_reset": ops_no_reset, "loop": ct.loop_dict(loop, a), "coefficients": rng,
            "arithmetic": arith}
    return header, source, info
