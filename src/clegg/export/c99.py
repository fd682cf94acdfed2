"""C99 code for the sampled reset controller of a loop: ``export_c(loop, out_dir, name)``.

The generated ``NAME_step`` evaluates the controller part of the sampled loop (steps 3-4 of
the order-of-evaluation contract in ``clegg.simulation.step``) with the loop's discretized
coefficients (``clegg.simulation.pack.loop_arrays``) written as C99 hexadecimal floating
literals, every sum in the contract's order, so that in double precision it returns clegg's
``u`` bit for bit. The C text lives in ``templates/`` (package data); this module only
writes the expressions, the comments and the operation count into it. A loop with
``arithmetic=FixedPoint(...)`` is written as integer C (``clegg.export.fixed_c``).
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..loop import Loop
from ..simulation.batch import loop_arrays
from . import fixed_c
from .ctext import (  # noqa: F401 (OpCount, STEP_COMPARES, coefficient_range: clegg.export.c99's names)
    COEFFICIENTS,
    LAW_COMPARES,
    NO_OPS,
    STEP_COMPARES,
    OpCount,
    coefficient_range,
    comment_block,
    coordinates_text,
    decision_code,
    literal,
    loop_dict,
    loop_lines,
    range_text,
    template,
)

PRECISIONS = ("double", "single")
#: ``precision`` of the export of a loop with ``arithmetic=FixedPoint(...)``: integer C.
FIXED = "fixed"
#: The hold counter is a C ``unsigned long`` (at least 32 bits) saturated at ``hold_samples + 1``.
MAX_HOLD = 2**32 - 2
_C_KEYWORDS = {
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum", "extern",
    "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return", "short", "signed",
    "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void", "volatile", "while",
    "_Bool", "_Complex", "_Imaginary",
}






@dataclass(frozen=True)
class CExport:
    """What ``export_c`` wrote.

    Attributes
    ----------
    header, source : Path
        ``NAME.h`` and ``NAME.c``.
    name : str
        C prefix of every identifier.
    precision : {"double", "single", "fixed"}
        ``"fixed"``: integer C of a loop with ``arithmetic=FixedPoint(...)``.
    nstates, hold_samples, delay : int
        Controller states, time-regularization hold in samples, computational delay in samples.
    ops : OpCount
        Worst case of one step (a step that resets).
    ops_no_reset : OpCount
        A step without a reset.
    loop : dict
        The loop it came from (controller, fs, TR, coordinates, delay; no plant), and whether its
        sampled base-linear closed loop with the simulated plant is stable (``sampled_stable``,
        ``max_abs_z``).
    coefficients : dict
        Range of the step's coefficients (``coefficient_range``): ``n_nonzero``, ``min_abs``,
        ``max_abs`` and, in single precision, ``max_rel_rounding`` (largest relative error of a
        coefficient rounded to float), in fixed point ``max_rel_quantization`` (of a coefficient
        quantized to its integer).
    arithmetic : dict or None
        Fixed point: the formats (``FixedPoint.describe()``) with the fractional bits of the input
        ``f_in``, of each state ``f_x`` and of the output ``f_out``, the ``guard_bits``, the law's
        ``delta`` at the trigger's scale and ``max_rel_error`` of the coefficients; ``None``
        otherwise.
    """

    header: Path
    source: Path
    name: str
    precision: str
    nstates: int
    hold_samples: int
    delay: int
    ops: OpCount
    ops_no_reset: OpCount
    loop: dict
    coefficients: dict
    arithmetic: dict = None

    def summary(self):
        """Lines for the command line: files, the cost of one step and the coefficients' range."""
        what = "fixed point, integer C" if self.precision == FIXED else f"{self.precision} precision"
        return [f"wrote {self.header} and {self.source} ({what}, "
                f"{self.nstates} states, hold {self.hold_samples} samples)",
                f"one step, worst case (with a reset): {self.ops}",
                f"one step without a reset: {self.ops_no_reset}",
                f"coefficients: {range_text(self.coefficients)}"]








# ----------------------------------------------------------------------------- numbers



def _rounded(a, precision):
    """The coefficients the code uses: the doubles, or their nearest floats."""
    a = np.asarray(a, dtype=float)
    if precision == "double":
        return a
    with np.errstate(over="ignore"):
        f = a.astype(np.float32).astype(float)
    if not np.all(np.isfinite(f)):
        raise ValueError(f"precision='single': a coefficient of the discretized controller overflows float "
                         f"(|c| up to {np.max(np.abs(a)):.3g} > 3.4e38); use precision='double'")
    return f


def _linear(acc_coef, acc_var, coefs, names, precision):
    """``acc_coef acc_var + coefs[0] names[0] + ...`` in C, left to right, and its cost.

    Exact zeros are left out, products by +-1 become plain additions or subtractions; no
    term at all gives ``0.0``. Returns ``(pieces of the expression, OpCount, variables used)``.
    """
    pieces = []
    used = set()
    mul = 0
    for c, var in [(acc_coef, acc_var), *zip(coefs, names)]:
        c = float(c)
        if c == 0.0:
            continue
        used.add(var)
        mag = abs(c)
        prod = var if mag == 1.0 else f"{literal(mag, precision)} * {var}"
        mul += mag != 1.0
        if not pieces:
            pieces.append(prod if c > 0 else f"-{prod}")
        else:
            pieces.append(f"{'+' if c > 0 else '-'} {prod}")
    if not pieces:
        return [("0.0f" if precision == "single" else "0.0")], NO_OPS, used
    return pieces, OpCount(mul, len(pieces) - 1, 0), used


def _statement(lhs, pieces, indent, width=100):
    """``lhs = piece0 + piece1 ...;`` wrapped before a ``+``/``-`` to lines of at most ``width``."""
    lines = [f"{indent}{lhs} = {pieces[0]}"]
    cont = indent + " " * (len(lhs) + 3)
    for p in pieces[1:]:
        if len(lines[-1]) + 1 + len(p) > width:
            lines.append(cont + p)
        else:
            lines[-1] += " " + p
    return "\n".join(lines) + ";"


def _affine_rows(M, v, xs, precision):
    """Rows ``v_i e + M_i0 x0 + ...``: ``[(pieces, OpCount, used)]``."""
    n = len(xs)
    return [_linear(v[i], "e", M[i * n:(i + 1) * n], xs, precision) for i in range(n)]


def _matrix_comment(label, a):
    """`` *   label = [row 0`` then one line per further row, closed by ``]``."""
    if np.ndim(a) == 0:
        return [f" *   {label} = {float(a): .17g}"]
    rows = ["  ".join(f"{x: .17g}" for x in row) for row in np.atleast_2d(a)]
    out = [f" *   {label} = [{rows[0]}"] + [f" *   {' ' * (len(label) + 4)}{r}" for r in rows[1:]]
    out[-1] += "]"
    return out


# ----------------------------------------------------------------------------- text











def _check_name(name):
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,30}", name) or name in _C_KEYWORDS:
        raise ValueError(f"name must be a C identifier of 1-31 characters starting with a letter (letters, "
                         f"digits, '_'), not a C keyword, got {name!r}")
    return name


def _step_code(a, name, precision, kind="zero_crossing"):
    """The statements of ``NAME_step`` for the discretized controller ``a`` (``LoopArrays``) under
    the reset law ``kind``: ``(substitutions, OpCount worst case, OpCount without a reset)``."""
    n = a.Ka.shape[0]
    xs = [f"x{i}" for i in range(n)]
    Ka, Kb, Kc, Rm, Rn, Tc = (_rounded(m, precision).ravel() for m in (a.Ka, a.Kb, a.Kc, a.Rm, a.Rn, a.Tc))
    Kd, Td = (float(_rounded(s, precision)) for s in (a.Kd, a.Td))

    trig, ops_trig, used_trig = _linear(Td, "e", Tc, xs, precision)
    if kind == "sector":
        wrow, ops_w, used_w = _linear(float(_rounded(a.Wd, precision)), "e", _rounded(a.Wc, precision).ravel(), xs,
                                      precision)
        ops_trig = ops_trig + ops_w + OpCount(3, 0, 0)  # v * w, w * w and the product with eps
        used_trig = used_trig | used_w
    out, ops_out, used_out = _linear(Kd, "e", Kc, xs, precision)
    upd = _affine_rows(Ka, Kb, xs, precision)
    rst = _affine_rows(Rm, Rn, xs, precision)
    used_after = used_out.union(*(r[2] for r in upd))
    # reset rows that change a state that the output or the update reads (a row that is just
    # x_i leaves it unchanged; a state nothing reads afterwards need not be reset)
    jumps = [i for i, (expr, _, _) in enumerate(rst) if expr != [xs[i]] and xs[i] in used_after]
    ops_reset = sum((rst[i][1] for i in jumps), NO_OPS)
    used = used_trig | used_after | set().union(*(rst[i][2] for i in jumps))
    ind = " " * 4
    real = f"{name}_real"
    load = [f"{ind}{name}_real {x} = s->x[{i}];" for i, x in enumerate(xs) if x in used]
    if "e" not in used:
        load.append(f"{ind}(void)e;")
    deep = ind * (2 if kind in ("band", "sector") else 3)  # the reset block's indent in the decision
    if jumps:
        reset_block = "\n".join([_statement(f"const {name}_real j{i}", rst[i][0], deep) for i in jumps]
                                + [f"{deep}{xs[i]} = j{i};" for i in jumps])
    else:
        reset_block = f"{deep}/* no state that the output or the update reads jumps */"
    update_block = "\n".join(_statement(f"s->x[{i}]", expr, ind) for i, (expr, _, _) in enumerate(upd))

    ops_no_reset = ops_trig + ops_out + sum((r[1] for r in upd), NO_OPS) + OpCount(0, 0, LAW_COMPARES[kind])
    trigger = _statement("v", trig, ind)
    if kind == "sector":
        trigger += "\n" + _statement("w", wrow, ind)
    code = {"load_state": "\n".join(load), "output": _statement("u", out, ind), "update_block": update_block,
            **decision_code(kind, trigger, reset_block, _param_literal(a.law_param, precision), real, name.upper(),
                        precision, a.coordinates)}
    return code, ops_no_reset + ops_reset, ops_no_reset


def _param_literal(c, precision):
    """The reset law's parameter as a C literal (``literal``; an exact zero as ``0.0``)."""
    c = float(_rounded(c, precision))
    return literal(c, precision) if c != 0.0 else ("0.0f" if precision == "single" else "0.0")




def _precision(loop, precision):
    """The export's precision: ``"fixed"`` for a fixed-point loop, else ``precision``
    (``None``: ``"double"``)."""
    if precision is not None and (not isinstance(precision, str) or precision not in (*PRECISIONS, FIXED)):
        raise ValueError(f"precision must be one of {[*PRECISIONS, FIXED]} or None (the loop's own: 'fixed' for a "
                         f"loop with arithmetic, else 'double'), got {precision!r}")
    if loop.arithmetic is not None:
        if precision not in (None, FIXED):
            raise ValueError(f"precision={precision!r}: this loop's controller runs in fixed point "
                             f"(loop.arithmetic = {loop.arithmetic}); its export is integer C: leave precision out "
                             "(or give 'fixed'), or export loop.with_(arithmetic=None)")
        return FIXED
    if precision == FIXED:
        raise ValueError("precision='fixed' needs a loop with arithmetic=clegg.FixedPoint(...); this one runs in "
                         "double precision (give 'double' or 'single')")
    return "double" if precision is None else precision


def render(loop, name="reset_ctrl", precision=None):
    """The text of ``NAME.h`` and ``NAME.c`` for ``loop`` without writing files.

    Returns ``(header text, source text, info)``, ``info`` the fields of ``CExport`` other than
    the paths. See ``export_c``.
    """
    from .._version import __version__
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    name = _check_name(name)
    precision = _precision(loop, precision)
    a = loop_arrays(loop)
    if a.hold_samples > MAX_HOLD:
        raise ValueError(f"the time-regularization hold of {a.hold_samples} samples (rho = {loop.rho:g} s at fs = "
                         f"{loop.fs:g} Hz) exceeds {MAX_HOLD}, the largest the C counter holds")
    if precision == FIXED:
        from .stepper import fixed_arrays
        return fixed_c.render(loop, a, fixed_arrays(loop, a), name)
    n = a.Ka.shape[0]
    code, ops, ops_no_reset = _step_code(a, name, precision, loop.reset_law.kind)
    real = "float" if precision == "single" else "double"
    lines = loop_lines(loop, a)
    delay = ([" * With one sample of computational delay (as the loop was simulated): apply the u",
              " * returned at sample k during sample k + 1 (hold 0 before the first); clegg's u traces",
              " * are the values returned."] if loop.delay else
             [" * Apply u at once (the loop was simulated without computational delay)."])
    coef = []
    for label, field in COEFFICIENTS:
        coef += _matrix_comment(label, getattr(a, field))
    if precision == "single":
        prec = [" * Single precision: the coefficients are rounded to float and every operation is a float",
                " * operation, so u deviates from clegg's double-precision simulation (not bit-identical)."]
        prec_h = "single precision (float): close to, not identical with, clegg's double-precision u"
    else:
        prec = [" * Reproducing clegg's u bit for bit needs IEEE-754 double arithmetic without excess",
                " * precision (FLT_EVAL_METHOD == 0: SSE2, ARMv8, ...), no fused multiply-add and no",
                " * reassociation: e.g. gcc/clang -std=c99 -O2 -ffp-contract=off -fno-fast-math."]
        prec_h = "double precision: the same arithmetic as clegg's simulation, bit for bit"
    rng = coefficient_range(a, precision)
    ops_lines = [f"   worst case (a step that resets): {ops}",
                 f"   without a reset:                 {ops_no_reset}",
                 "   (floating-point multiplies and adds/subtracts; compares include the integer ones;",
                 "    plus one integer increment; no division, no library call, no loop)"]
    subs = {
        "name": name, "NAME": name.upper(), "guard": f"{name.upper()}_H", "version": __version__,
        "loop_comment": comment_block(["Exported from a clegg Loop:"] + ["  " + ln for ln in lines]),
        "ops_comment": comment_block(ops_lines), "delay_comment": "\n".join(delay),
        "range_comment": comment_block([f"Coefficients of the step: {range_text(rng)}."]),
        "precision_comment": prec_h, "precision_contract": "\n".join(prec),
        "real": real, "nx": n, "hold": a.hold_samples, "coordinates_comment": coordinates_text(loop.reset_coordinates),
        "coordinates": loop.reset_coordinates,
        "coefficients_comment": "\n".join(coef), "zero": "0.0f" if precision == "single" else "0.0",
        **code,
    }
    header = template("controller.h.in").substitute(subs)
    source = template("controller.c.in").substitute(subs)
    info = {"name": name, "precision": precision, "nstates": n, "hold_samples": a.hold_samples, "delay": loop.delay,
            "ops": ops, "ops_no_reset": ops_no_reset, "loop": loop_dict(loop, a), "coefficients": rng}
    return header, source, info




def export_c(loop, out_dir, name="reset_ctrl", precision=None):
    """Write the loop's sampled reset controller as C99: ``out_dir/NAME.h`` and ``out_dir/NAME.c``.

    The code has a state struct ``NAME_state``, ``NAME_init``, ``NAME_step`` (one sample:
    reset trigger on the last nonzero sign, integer hold counter, reset map, output, Tustin
    update) and ``NAME_run`` (``NAME_step`` over an array). Coefficients are C99 hexadecimal
    floating literals (exact); there is no allocation and no library call. The header names
    the loop it came from (controller, fs, time regularization, reset coordinates, delay; the
    plant is not part of it) and the operation count of one step.

    In double precision the step evaluates every sum in the order of clegg's simulation
    (the contract in ``clegg.simulation.step``): compiled with ``-ffp-contract=off
    -fno-fast-math`` on an IEEE-754 target without excess precision it returns the ``u``
    trace of ``clegg.simulate`` bit for bit when fed its ``e_meas`` trace.

    Parameters
    ----------
    loop : Loop
    out_dir : str or Path
        Folder (created if missing); existing ``NAME.h``/``NAME.c`` are overwritten.
    name : str
        Prefix of the files and of every C identifier (a C identifier, at most 31 characters).
    precision : {None, "double", "single", "fixed"}
        ``None`` (default): ``"double"``, or ``"fixed"`` for a loop with ``arithmetic``.
        ``"single"``: ``float`` coefficients and arithmetic, for targets without a double FPU
        (not bit-identical with the simulation; the tests measure the deviation). ``"fixed"``:
        integer C99 of ``loop.arithmetic`` (``clegg.FixedPoint``): ``int32_t`` signals and
        coefficients, ``int64_t`` products and sums, the step
        ``int32_t NAME_step(NAME_state *s, int32_t E)`` on the error in the input format,
        returning the output in the output format, an overflow counter in the state, and
        helpers ``NAME_input`` / ``NAME_output`` between those integers and doubles; bit for bit
        ``clegg.simulation.fixed_step.controller_step_fixed`` (``ControllerStepper``) on every
        C99 compiler (``docs/notes/fixed-point-export.md``).

    Returns
    -------
    CExport
        Paths, operation counts (``ops``: worst case), the loop's description and, in fixed
        point, its formats (``arithmetic``).

    Examples
    --------
    >>> import tempfile, clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), fs=10e3)
    >>> ex = clegg.export_c(loop, tempfile.mkdtemp(), name="stage_ctrl")
    >>> ex.header.name, ex.nstates
    ('stage_ctrl.h', 4)
    """
    header, source, info = render(loop, name, precision)
    if not isinstance(out_dir, (str, Path)):
        raise TypeError(f"out_dir must be a path (str or pathlib.Path), got {type(out_dir).__name__}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir must be a folder, got the file {str(out)!r}")
    from ..fileio import atomic_write, ensure_folder
    ensure_folder(out, "out_dir")  # a file on the way or an unwritable folder: one line naming it
    h, c = out / f"{name}.h", out / f"{name}.c"
    atomic_write(h, header)  # whole or absent; a full disk is an OutputWriteError naming the file
    atomic_write(c, source)
    if not info["loop"]["sampled_stable"]:
        warnings.warn(f"export_c: the sampled base-linear closed loop with the loop's plant is unstable at fs = "
                      f"{loop.fs:g} Hz (max |z| = {info['loop']['max_abs_z']:.4g}); the header says so",
                      RuntimeWarning, stacklevel=2)
    return CExport(h, c, **info)
