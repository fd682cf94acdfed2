"""Text shared by the double/single (``clegg.export.c99``) and the integer
(``clegg.export.fixed_c``) C exports: the loop's description, the reset decision, the
operation count, the coefficients' range and C literals."""
from __future__ import annotations

import string
from dataclasses import dataclass
from importlib import resources

import numpy as np

#: Comparisons written in the step under the zero-crossing law, whatever the path: sign of the
#: trigger (2), nonzero sign (1), the reset condition (last sign seen, sign changed, hold passed:
#: 3), the saturation of the hold counter (1).
STEP_COMPARES = 7

#: ... under the other reset laws (``decision_code``): ResetBand (last side seen, its sign, the band
#: test, hold, the two sides of |v| > delta, saturation), Hysteresis (the zero crossing's 7, the
#: arming in the reset condition, the two sides of |v| > delta), SectorReset (the sector test,
#: hold, saturation).
LAW_COMPARES = {"zero_crossing": STEP_COMPARES, "band": 7, "hysteresis": 10, "sector": 3}

@dataclass(frozen=True)
class OpCount:
    """Arithmetic of one controller step: floating-point multiplies and adds (subtractions
    included; sign flips not counted), and comparisons (floating-point and integer). In an
    integer export (``precision="fixed"``) the multiplies and adds are the integer products
    and additions of the sums, and the compares those of the reset decision (each term's
    shift and fitting not counted).

    Attributes
    ----------
    multiplies : int
        Floating-point multiplications (integer products in an integer export).
    adds : int
        Floating-point additions and subtractions (integer additions in an integer export).
    compares : int
        Comparisons, floating-point and integer.
    """

    multiplies: int
    adds: int
    compares: int

    def __add__(self, other):
        return OpCount(self.multiplies + other.multiplies, self.adds + other.adds, self.compares + other.compares)

    def __str__(self):
        return f"{self.multiplies} multiplies, {self.adds} adds, {self.compares} compares"

    def to_dict(self):
        return {"multiplies": self.multiplies, "adds": self.adds, "compares": self.compares}

NO_OPS = OpCount(0, 0, 0)

#: The coefficients of one step: (how the header names them, field of ``loop_arrays``).
COEFFICIENTS = (("Ad (Ka)", "Ka"), ("Bd (Kb, a column)", "Kb"), ("Cd (Kc)", "Kc"), ("Dd (Kd)", "Kd"),
                ("Ct (Tc)", "Tc"), ("Dt (Td)", "Td"), ("Rm", "Rm"), ("Rn (a column)", "Rn"))

def coefficient_range(a, precision="double"):
    """Range of the coefficients of one step (``Ka, Kb, Kc, Kd, Tc, Td, Rm, Rn`` of
    ``loop_arrays``): what a fixed-point or single-precision target must represent.

    Returns
    -------
    dict
        ``n_nonzero``, ``min_abs`` and ``max_abs`` (of the nonzero ones; 0 when there are none)
        and, for ``precision="single"``, ``max_rel_rounding``: the largest ``|float(c) - c| / |c|``.
    """
    c = np.concatenate([np.ravel(np.asarray(getattr(a, field), float)) for _, field in COEFFICIENTS])
    nz = np.abs(c[c != 0])
    out = {"n_nonzero": int(nz.size), "min_abs": float(nz.min()) if nz.size else 0.0,
           "max_abs": float(nz.max()) if nz.size else 0.0}
    if precision == "single":
        cz = c[c != 0]
        out["max_rel_rounding"] = float(np.max(np.abs(cz.astype(np.float32).astype(float) - cz) / np.abs(cz))) \
            if cz.size else 0.0
    return out

def range_text(r):
    text = (f"{r['n_nonzero']} nonzero, |c| from {r['min_abs']:.3g} to {r['max_abs']:.3g}"
            + (f" (a span of {r['max_abs'] / r['min_abs']:.3g})" if r["min_abs"] else ""))
    if "max_rel_rounding" in r:
        text += f"; rounded to float, each within {r['max_rel_rounding']:.2g} (relative)"
    if "max_rel_quantization" in r:
        text += f"; quantized, each within {r['max_rel_quantization']:.2g} (relative)"
    return text

def literal(c, precision):
    """``c`` as a C99 hexadecimal floating literal (exact; ``f``-suffixed in single precision).

    >>> literal(0.5, "double"), literal(-0.1, "double"), literal(0.1, "single")
    ('0x1p-1', '-0x1.999999999999ap-4', '0x1.99999ap-4f')
    """
    if precision == "single":
        c = float(np.float32(c))
    mant, exp = float.hex(c).split("p")
    mant = mant.rstrip("0").rstrip(".")
    return f"{mant}p{exp}" + ("f" if precision == "single" else "")

def template(fname):
    return string.Template((resources.files(__package__) / "templates" / fname).read_text(encoding="utf-8"))

def loop_lines(loop, a):
    c = loop.controller
    real = c.realization()
    params = ", ".join(f"{k} = {v:.10g}" if isinstance(v, float) else f"{k} = {v}" for k, v in c.params.items())
    rp = ", ".join(f"{k} = {v:.10g}" for k, v in c.reset.params.items())
    lines = [f"Controller: {c.name}" + (f" ({params})" if params else ""),
             f"  reset element {c.reset.name}" + (f" ({rp})" if rp else "")
             + f"; {real.nstates} states, {real.n_reset} of them resetting (ordered last)",
             f"Sampling: fs = {loop.fs:.10g} Hz, Tustin discretization",
             ("Time regularization: rho = %.10g s, hold = %d samples" % (loop.rho, a.hold_samples)) if loop.rho > 0
             else "Time regularization: none (hold = 0 samples)",
             f"Reset law: {law_text(loop.reset_law)}",
             f"Reset coordinates: {coordinates_text(loop.reset_coordinates)}",
             f"Computational delay in the simulated loop: {loop.delay} sample(s)",
             "Plant-independent: the plant, the sensor (quantizer, noise) and the reference are not part of it."]
    st = loop.sampled_stability()
    if st.stable:
        lines.append("With the simulated plant, the sampled base-linear closed loop is stable "
                     f"(max |z| = {st.max_abs_z:.6g}).")
    else:
        lines += ["WARNING: with the simulated plant, the sampled base-linear closed loop is UNSTABLE "
                  f"at fs = {loop.fs:.10g} Hz",
                  f"  (max |z| = {st.max_abs_z:.6g}): this controller does not stabilize that plant at this rate."]
    return lines

def law_text(law):
    if law.kind == "zero_crossing":
        return "zero crossing (sign change of the trigger against its last nonzero sign)"
    if law.kind == "band":
        return (f"reset band, delta = {law.delta:.17g} (the trigger enters |v| < delta from the side last seen "
                "outside it)")
    if law.kind == "hysteresis":
        return f"hysteresis, delta = {law.delta:.17g} (zero crossing armed once |v| > delta since the last reset)"
    return f"sector reset, eps = {law.eps:.17g} (reset while v w < -eps w^2, w the reset element's output)"

def coordinates_text(coords):
    if coords == "tustin":
        return "'tustin' (the reset acts on the Tustin state xi)"
    return "'physical' (the reset acts on the continuous-time state x = W^-1 (xi + T/2 B e))"

def comment_block(lines):
    return "\n".join(f" * {ln}".rstrip() for ln in lines)

def decision_code(kind, trigger, reset_block, param, real, NAME, precision, coordinates):
    """The declarations, the reset decision and the extra state of ``NAME_step`` under the reset law
    ``kind`` (``clegg.simulation.step.reset_decision``, the same comparisons); ``param`` is the
    law's parameter as a C literal."""
    zero = "0.0f" if precision == "single" else "0.0"
    ind = " " * 4
    reset = f"{ind * 2}/* reset map (reset coordinates '{coordinates}') */\n{reset_block}\n{ind * 2}s->since = 0UL;"
    if kind == "band":
        body = [f"{ind}/* reset trigger; reset band of half-width delta = {param}: a reset when v enters */",
                f"{ind}/* the band from the side it was last seen on outside it, or jumps across it */",
                trigger,
                f"{ind}hit = s->last_sign != 0 && (s->last_sign > 0 ? v : -v) < {param};",
                f"{ind}if (hit && s->since > {NAME}_HOLD) {{", reset, f"{ind}}}",
                f"{ind}if (v > {param}) {{", f"{ind * 2}s->last_sign = 1;",
                f"{ind}}} else if (v < -{param}) {{", f"{ind * 2}s->last_sign = -1;",
                f"{ind}}} else if (hit) {{", f"{ind * 2}s->last_sign = 0;", f"{ind}}}"]
        return {"declarations": f"{ind}{real} v, u;\n{ind}int hit;", "decision": "\n".join(body),
                "state_extra": "", "init_extra": ""}
    if kind == "sector":
        body = [f"{ind}/* reset trigger v and the reset element's output w before the reset */",
                f"{ind}/* sector reset: a reset while v w is below -eps w^2, eps = {param} */",
                trigger,
                f"{ind}if (v * w < -{param} * (w * w) && s->since > {NAME}_HOLD) {{",
                reset, f"{ind}}}"]
        return {"declarations": f"{ind}{real} v, w, u;", "decision": "\n".join(body), "state_extra": "",
                "init_extra": ""}
    armed = " && s->armed != 0" if kind == "hysteresis" else ""
    body = [f"{ind}/* reset trigger and its sign (a zero sample neither triggers nor replaces the last sign) */",
            trigger,
            f"{ind}if (v > {zero}) {{", f"{ind * 2}sg = 1;", f"{ind}}} else if (v < {zero}) {{", f"{ind * 2}sg = -1;",
            f"{ind}}} else {{", f"{ind * 2}sg = 0;", f"{ind}}}",
            f"{ind}if (sg != 0) {{",
            f"{ind * 2}if (s->last_sign != 0 && sg != s->last_sign{armed} && s->since > {NAME}_HOLD) {{",
            f"{ind * 3}/* reset map (reset coordinates '{coordinates}') */",
            reset_block, f"{ind * 3}s->since = 0UL;"]
    if kind == "hysteresis":
        body.append(f"{ind * 3}s->armed = 0;")
    body += [f"{ind * 2}}}", f"{ind * 2}s->last_sign = sg;"]
    if kind == "hysteresis":
        body += [f"{ind * 2}/* hysteresis: armed once |v| exceeds delta = {param} since the last reset */",
                 f"{ind * 2}if (v > {param} || v < -{param}) {{", f"{ind * 3}s->armed = 1;", f"{ind * 2}}}"]
    body.append(f"{ind}}}")
    extra = ("\n    int armed;                /* hysteresis: |v| > delta seen since the last reset: 1, else 0 */"
             if kind == "hysteresis" else "")
    return {"declarations": f"{ind}{real} v, u;\n{ind}int sg;", "decision": "\n".join(body), "state_extra": extra,
            "init_extra": "\n    s->armed = 0;" if kind == "hysteresis" else ""}

def loop_dict(loop, a):
    c = loop.controller
    st = loop.sampled_stability()
    return {"controller": {"name": c.name, **c.params}, "fs": loop.fs, "rho": loop.rho, "hold": a.hold_samples,
            "reset_law": loop.reset_law.describe(),
            "reset_coordinates": loop.reset_coordinates, "delay": loop.delay, "sampled_stable": st.stable,
            "max_abs_z": st.max_abs_z}
