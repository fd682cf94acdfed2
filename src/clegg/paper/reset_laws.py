"""Reset laws on the paper's mass loop: which law lowers S_sigma over the quantization-degraded
band, and at what cost to the peak near crossover?

Not a claim of the paper (its law is the zero crossing of R's input): the mass loop with its
9-bit sensor (Q = 9.77 um) at A = 1 mm, under the zero crossing, time regularization
(TR - 2.5 f_c), reset bands of 0.5, 1 and 2 Q, hysteresis of 1 and 2 Q, and TR - 2.5 f_c with a
band of 1 Q. Per law: the worst S_sigma over the degraded band (``degraded_band`` of the
zero-crossing loop), S_sigma at 10 Hz (inside the band), the peak over 80-300 Hz and the
resets per period, each with whether its steady state was established. All points run in one
batched ``pseudo_sensitivity_batch`` call.
"""
from __future__ import annotations

import numpy as np

from ..analysis.bands import degraded_band
from ..plotting import with_prefix
from ..reset_law import Hysteresis, ResetBand
from ..simulation.metrics import pseudo_sensitivity_batch
from ..timereg import TimeRegularization
from . import mass
from .common import ps_rows, save_study
from .figures import plot_reset_laws

#: Reference amplitude of the study (m).
AMPLITUDE_M = 1e-3
#: TR - k f_c of the study (f_c: the mass table's design crossover).
K_TR = 2.5
#: A frequency inside the degraded band (Hz): the quantization bump.
F_MID_HZ = 10.0
#: Worst-in-band values closer than this (dB, the table's resolution) are named together.
TIE_DB = 0.05
#: Where the peak of S_sigma is looked for (Hz).
PEAK_HZ = (80.0, 300.0)


def law_loops(loop):
    """``{name: loop}`` of the study's laws on ``loop`` (its sensor's ``q`` sets the bands)."""
    q = loop.sensor.q
    tr = TimeRegularization.from_crossover(mass.design_fc_hz(), K_TR)
    return {"zero crossing": loop,
            f"TR - {K_TR:g} f_c": loop.with_(time_regularization=tr),
            "band 0.5 Q": loop.with_(reset_law=ResetBand(0.5 * q)),
            "band 1 Q": loop.with_(reset_law=ResetBand(q)),
            "band 2 Q": loop.with_(reset_law=ResetBand(2 * q)),
            "hysteresis 1 Q": loop.with_(reset_law=Hysteresis(q)),
            "hysteresis 2 Q": loop.with_(reset_law=Hysteresis(2 * q)),
            f"TR - {K_TR:g} f_c + band 1 Q": loop.with_(time_regularization=tr, reset_law=ResetBand(q))}


def grids(loop, amplitude, quick):
    """``(band, f_band, f_peak)``: the degraded band of the zero-crossing ``loop`` at
    ``amplitude`` and the frequency grids (Hz) over it (with ``F_MID_HZ``) and over ``PEAK_HZ``."""
    band = degraded_band(loop, amplitude)
    f_band = np.union1d(np.geomspace(band.lower_hz, band.upper_hz, 3 if quick else 8), [F_MID_HZ])
    f_peak = np.geomspace(*PEAK_HZ, 3 if quick else 10)
    return band, f_band, f_peak


def _worst(ps, mask):
    """(value dB, frequency Hz, converged) of the largest S_sigma among the points ``mask``."""
    s = np.where(mask, ps.s_meas_db, -np.inf)
    i = int(np.argmax(s))
    return float(ps.s_meas_db[i]), float(ps.freqs_hz[i]), bool(ps.converged[i])


def compare_laws(loop, amplitude=AMPLITUDE_M, quick=False, threads=None):
    """S_sigma of every law of ``law_loops(loop)`` over the degraded band and the peak region.

    Returns ``(curves, rows, band)``: the PseudoSensitivity per law (dict, the study's order),
    one row per law (``law``; ``worst_band_db`` at ``worst_band_hz``; ``at_10hz_db``;
    ``peak_db`` at ``peak_hz``; ``resets_min``, ``resets_max`` over the band and peak points,
    ``resets_10hz``; ``*_converged`` for each value, ``band_points_converged`` and
    ``band_points_unsettled`` (how many of ``band_points`` have no established steady state),
    ``converged`` for all the law's points and ``unconverged_hz`` where not)
    and the degraded band (``DegradedBand``)."""
    band, f_band, f_peak = grids(loop, amplitude, quick)
    f = np.union1d(f_band, f_peak)
    laws = law_loops(loop)
    res = pseudo_sensitivity_batch([(lp, f, amplitude, name) for name, lp in laws.items()], threads=threads,
                                   what="reset-law study")
    curves = dict(zip(laws, res))
    in_band, in_peak = np.isin(f, f_band), np.isin(f, f_peak)
    m = int(np.flatnonzero(f == F_MID_HZ)[0])
    rows = []
    for name, ps in curves.items():
        wb, fb, cb = _worst(ps, in_band)
        wp, fp, cp = _worst(ps, in_peak)
        rpp = ps.resets_per_period
        rows.append({"law": name, "worst_band_db": wb, "worst_band_hz": fb, "worst_band_converged": cb,
                     "band_points_converged": bool(ps.converged[in_band].all()),
                     "at_10hz_db": float(ps.s_meas_db[m]), "at_10hz_converged": bool(ps.converged[m]),
                     "peak_db": wp, "peak_hz": fp, "peak_converged": cp,
                     "peak_points_converged": bool(ps.converged[in_peak].all()),
                     "resets_min": float(np.nanmin(rpp)), "resets_max": float(np.nanmax(rpp)),
                     "resets_10hz": float(rpp[m]), "converged": bool(ps.converged.all()),
                     "band_points": int(in_band.sum()), "band_points_unsettled": int((~ps.converged[in_band]).sum()),
                     "unconverged_hz": [float(x) for x in ps.freqs_hz[~ps.converged]],
                     "finite": bool(np.all(np.isfinite(ps.s_meas_db)))})
    return curves, rows, band


def _settled(r):
    return r["band_points_converged"] and r["peak_points_converged"]


def finding(rows):
    """One line: the law with the lowest worst-in-band S_sigma among those whose band and peak
    points all reached a steady state (an unsettled value is a running maximum that was still
    growing; laws within ``TIE_DB`` of it are named with it), its gain over the zero crossing (``rows[0]``) and its change of the peak; a lower
    value of an unsettled law is named beside it (from ``rows`` of ``compare_laws``)."""
    base = rows[0]
    settled = [r for r in rows if _settled(r)]
    lowest = min(rows, key=lambda r: r["worst_band_db"])
    if not settled:
        return "no law has a steady state at every point of the degraded band and the peak region"
    best = min(settled, key=lambda r: r["worst_band_db"])
    aside = "" if lowest is best or _settled(lowest) else (
        f"; {lowest['law']} reads {lowest['worst_band_db']:.1f} dB, but not every one of its points has an "
        "established steady state")
    if best is base:
        return (f"no law with a steady state everywhere lowers the worst S_sigma over the degraded band below the "
                f"zero crossing's {base['worst_band_db']:.1f} dB{aside}")
    tied = [r["law"] for r in settled if r is not best and r is not base
            and abs(r["worst_band_db"] - best["worst_band_db"]) < TIE_DB]
    name = best["law"] + (f" (and {', '.join(tied)}, within {TIE_DB:g} dB)" if tied else "")
    unsure = "" if _settled(base) else " (the zero crossing's has points without established steady state)"
    return (f"{name} gives the lowest worst S_sigma over the degraded band: {best['worst_band_db']:.1f} dB, "
            f"{base['worst_band_db'] - best['worst_band_db']:.1f} dB below the zero crossing{unsure}, at a peak of "
            f"{best['peak_db']:.1f} dB ({best['peak_db'] - base['peak_db']:+.1f} dB against the zero crossing's)"
            f"{aside}")


def study_reset_laws(out, quick, threads, quant):
    """Figure ``reset_laws`` on the quantized mass loop ``quant``; returns ``(studies, values)``
    with the per-law rows, the band (Hz), the amplitude and a one-line finding."""
    curves, rows, band = compare_laws(quant, AMPLITUDE_M, quick, threads)
    line = finding(rows)
    fig = plot_reset_laws(list(curves.values()), (band.lower_hz, band.upper_hz), PEAK_HZ,
                          f"mass loop, Q = {with_prefix(quant.sensor.q)}, A = {AMPLITUDE_M * 1e3:g} mm: reset laws")
    settings = {"amplitude_m": AMPLITUDE_M, "k_tr": K_TR, "f_mid_hz": F_MID_HZ, "peak_hz": PEAK_HZ,
                "band_hz": [band.lower_hz, band.upper_hz],
                "laws": {name: ps.settings for name, ps in curves.items()}}
    study = save_study(out, "reset_laws", fig, ps_rows(curves.values()), settings,
                       "Reset laws (beyond the paper): S_sigma on the measured error per law against the floor Q/A "
                       "(top) and the resets per period (bottom) for the mass loop at A = "
                       f"{AMPLITUDE_M * 1e3:g} mm; shaded: the degraded band of the zero-crossing loop "
                       f"({band.lower_hz:.3g}-{band.upper_hz:.3g} Hz) and the peak region. Look at which law comes "
                       f"down toward the floor in the band and what it does to the peak. x: no established "
                       f"steady state. {line}.")
    return [study], {"rows": rows, "band_hz": [band.lower_hz, band.upper_hz], "amplitude_m": AMPLITUDE_M,
                     "finding": line}
