"""Reset laws on the paper's two loops: which law lowers S_sigma over the quantization-degraded
band, and at what cost to the peak near crossover?

Not a claim of the paper (its law is the zero crossing of R's input). The loops are those of the
paper's studies: the mass loop with its 9-bit sensor (Q = 9.77 um) at A = 1 mm, and the precision
stage with its 10 nm and 80 nm encoders at the stage study's constant 30 um. Each runs under the
zero crossing, time regularization (TR - 2.5 f_c, f_c the loop's design crossover), reset bands of
0.5, 1 and 2 Q, hysteresis of 1 and 2 Q, and TR - 2.5 f_c with a band of 1 Q (Q: that loop's
quantization step). Per loop and law: the worst S_sigma over the degraded band (``degraded_band``
of the zero-crossing loop), S_sigma at one frequency inside the band, the peak over 80-300 Hz and
the resets per period, each with whether its steady state was established; and the noise figure
of the paper's noise study (claim 7): the rms of the true error under white uniform sensor noise
with a zero reference (``error_cpsd``), per law and relative to the zero crossing's. All S_sigma
points of every loop run in one batched ``pseudo_sensitivity_batch`` call.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import systems
from ..analysis.bands import degraded_band
from ..loop import Loop
from ..plotting import with_prefix
from ..reset_law import Hysteresis, ResetBand
from ..sensor import Quantizer, Sensor, uniform_noise
from ..simulation.metrics import error_cpsd, pseudo_sensitivity_batch
from ..timereg import TimeRegularization
from . import mass, stage
from .common import ps_rows, save_study
from .figures import plot_reset_laws

#: Reference amplitude of the mass loop (m).
AMPLITUDE_M = 1e-3
#: TR - k f_c of the study (f_c: each loop's design crossover).
K_TR = 2.5
#: A frequency inside the mass loop's degraded band (Hz): the quantization bump.
F_MID_HZ = 10.0
#: A frequency inside the stage's degraded bands at 10 nm and 80 nm (Hz; the measured bands are
#: 5-7.9 Hz and 5-60 Hz).
F_MID_STAGE_HZ = 6.0
#: Worst-in-band values closer than this (dB, the table's resolution) are named together.
TIE_DB = 0.05
#: Where the peak of S_sigma is looked for (Hz; both loops cross over near 150 Hz).
PEAK_HZ = (80.0, 300.0)
#: Sensor noise of the mass loop's noise figure, in units of its Q: the ratio of the paper's noise
#: study (700 nm at most on the stage's 10 nm encoder). The stage keeps the study's 700 nm.
NOISE_MAX_Q = systems.STAGE["noise_max_m"] / systems.STAGE["q_m"][0]
#: Noise figure: seconds simulated after the transient (as the paper's noise study) and seeds of
#: the noise (the same seeds for every law: the ratios to the zero crossing are paired), quick and full.
NOISE_DURATION_S = {True: 1.0, False: 4.0}
NOISE_SEEDS = {True: (1, 2, 3), False: (1, 2, 3, 4, 5)}
#: A law changes the noise figure when its mean ratio to the zero crossing's differs from 1 by more
#: than this many standard errors of the mean over the seeds and by more than ``NOISE_MIN_CHANGE``
#: (over seeds the paired ratio spreads by up to 2.5 % at 4 s and 10 % at 1 s on these loops).
NOISE_SE = 2.0
NOISE_MIN_CHANGE = 0.01


@dataclass(frozen=True)
class LawLoop:
    """One loop of the study: its name in the table, the quantized ``loop`` (its sensor's ``q``
    sets the bands), the reference ``amplitude_m`` (m), the design crossover ``fc_hz`` of its TR,
    the in-band frequency ``f_mid_hz`` (Hz) and the bound ``noise_max_m`` (m) of the uniform
    sensor noise of its noise figure."""

    name: str
    loop: Loop
    amplitude_m: float
    fc_hz: float
    f_mid_hz: float
    noise_max_m: float


def study_loops(quant=None):
    """The study's loops: the quantized mass loop ``quant`` (default: the paper's, ``mass.mass_loops``)
    at ``AMPLITUDE_M``, and the stage at each of the stage study's encoder steps at its constant
    amplitude (``systems.STAGE``); the noise of the mass loop is ``NOISE_MAX_Q`` of its Q, the
    stage's that of the paper's noise study."""
    quant = mass.mass_loops()[1] if quant is None else quant
    q = quant.sensor.q
    out = [LawLoop(f"mass, Q = {with_prefix(q)}", quant, AMPLITUDE_M, mass.design_fc_hz(), F_MID_HZ,
                   NOISE_MAX_Q * q)]
    base = stage.stage_loop()
    for q in systems.STAGE["q_m"]:
        out.append(LawLoop(f"stage, Q = {with_prefix(q)}", base.with_(sensor=Sensor(Quantizer(q=q))),
                           systems.STAGE["amplitude_m"], stage.design_fc_hz(), F_MID_STAGE_HZ,
                           systems.STAGE["noise_max_m"]))
    return out


def law_loops(loop, fc_hz):
    """``{name: loop}`` of the study's laws on ``loop`` (its sensor's ``q`` sets the bands; ``fc_hz``
    the crossover of its TR - ``K_TR`` f_c)."""
    q = loop.sensor.q
    tr = TimeRegularization.from_crossover(fc_hz, K_TR)
    return {"zero crossing": loop,
            f"TR - {K_TR:g} f_c": loop.with_(time_regularization=tr),
            "band 0.5 Q": loop.with_(reset_law=ResetBand(0.5 * q)),
            "band 1 Q": loop.with_(reset_law=ResetBand(q)),
            "band 2 Q": loop.with_(reset_law=ResetBand(2 * q)),
            "hysteresis 1 Q": loop.with_(reset_law=Hysteresis(q)),
            "hysteresis 2 Q": loop.with_(reset_law=Hysteresis(2 * q)),
            f"TR - {K_TR:g} f_c + band 1 Q": loop.with_(time_regularization=tr, reset_law=ResetBand(q))}


def grids(loop, amplitude, f_mid_hz, quick):
    """``(band, f_band, f_peak)``: the degraded band of the zero-crossing ``loop`` at
    ``amplitude`` and the frequency grids (Hz) over it (with ``f_mid_hz``) and over ``PEAK_HZ``."""
    band = degraded_band(loop, amplitude)
    f_band = np.union1d(np.geomspace(band.lower_hz, band.upper_hz, 3 if quick else 8), [f_mid_hz])
    f_peak = np.geomspace(*PEAK_HZ, 3 if quick else 10)
    return band, f_band, f_peak


def _worst(ps, mask):
    """(value dB, frequency Hz, converged) of the largest S_sigma among the points ``mask``."""
    s = np.where(mask, ps.s_meas_db, -np.inf)
    i = int(np.argmax(s))
    return float(ps.s_meas_db[i]), float(ps.freqs_hz[i]), bool(ps.converged[i])


def _row(name, ps, in_band, in_peak, m):
    wb, fb, cb = _worst(ps, in_band)
    wp, fp, cp = _worst(ps, in_peak)
    rpp = ps.resets_per_period
    return {"law": name, "worst_band_db": wb, "worst_band_hz": fb, "worst_band_converged": cb,
            "band_points_converged": bool(ps.converged[in_band].all()),
            "mid_hz": float(ps.freqs_hz[m]), "at_mid_db": float(ps.s_meas_db[m]),
            "at_mid_converged": bool(ps.converged[m]),
            "peak_db": wp, "peak_hz": fp, "peak_converged": cp,
            "peak_points_converged": bool(ps.converged[in_peak].all()),
            "resets_min": float(np.nanmin(rpp)), "resets_max": float(np.nanmax(rpp)),
            "resets_mid": float(rpp[m]), "converged": bool(ps.converged.all()),
            "band_points": int(in_band.sum()), "band_points_unsettled": int((~ps.converged[in_band]).sum()),
            "unconverged_hz": [float(x) for x in ps.freqs_hz[~ps.converged]],
            "finite": bool(np.all(np.isfinite(ps.s_meas_db)))}


def noise_figures(c, quick=False):
    """The noise figure of each law of ``law_loops`` on the ``LawLoop`` ``c``: the rms (m) of the
    true error under ``uniform_noise(c.noise_max_m)`` with a zero reference over
    ``NOISE_DURATION_S`` after the transient (``error_cpsd``, as the paper's noise study), for each
    seed of ``NOISE_SEEDS``.

    Returns ``{law: {"noise_rms_m": mean rms over the seeds, "noise_ratio": mean of the rms over the
    zero crossing's with the same seed, "noise_ratio_se": its standard error over the seeds,
    "noise_changed": whether the ratio differs from 1 (``NOISE_SE``, ``NOISE_MIN_CHANGE``),
    "noise_diverged": seeds whose run diverged (their rms is left out)}}``."""
    seeds, dur = NOISE_SEEDS[bool(quick)], NOISE_DURATION_S[bool(quick)]
    rms = {}
    for seed in seeds:
        noisy = c.loop.with_(sensor=Sensor(c.loop.sensor.quantizer, uniform_noise(c.noise_max_m, seed=seed)))
        for name, lp in law_loops(noisy, c.fc_hz).items():
            try:
                value = error_cpsd(lp, dur, which="true").rms
            except RuntimeError:  # diverged
                value = np.nan
            rms.setdefault(name, []).append(value)
    zc = np.array(rms["zero crossing"])
    out = {}
    for name, v in rms.items():
        v = np.array(v)
        ratio = v / zc
        ok = np.isfinite(ratio)
        mean = float(np.mean(ratio[ok])) if ok.any() else np.nan
        se = float(np.std(ratio[ok], ddof=1) / np.sqrt(ok.sum())) if ok.sum() > 1 else np.nan
        # one seed has no standard error: no change is claimed
        changed = bool(np.isfinite(mean) and np.isfinite(se) and abs(mean - 1) > max(NOISE_SE * se, NOISE_MIN_CHANGE))
        out[name] = {"noise_rms_m": float(np.mean(v[np.isfinite(v)])) if np.isfinite(v).any() else np.nan,
                     "noise_ratio": mean, "noise_ratio_se": se, "noise_changed": changed,
                     "noise_diverged": int((~np.isfinite(v)).sum())}
    return out


def compare_laws(loops=None, quick=False, threads=None):
    """S_sigma of every law of ``law_loops`` on each of ``loops`` (``LawLoop``, default
    ``study_loops()``) over its degraded band and the peak region, all in one batch.

    Returns ``(curves, rows, bands)``: per loop name, the PseudoSensitivity per law (dict of dicts,
    the study's order); one row per loop and law (``loop``; ``law``; ``worst_band_db`` at
    ``worst_band_hz``; ``at_mid_db`` at ``mid_hz``; ``peak_db`` at ``peak_hz``; ``resets_min``,
    ``resets_max`` over the band and peak points, ``resets_mid``; ``*_converged`` for each value,
    ``band_points_converged`` and ``band_points_unsettled`` (how many of ``band_points`` have no
    established steady state), ``converged`` for all the law's points and ``unconverged_hz`` where
    not; and the noise figure of ``noise_figures``); and per loop name the degraded band
    (``DegradedBand``)."""
    loops = study_loops() if loops is None else list(loops)
    plan, runs = [], []
    for c in loops:
        band, f_band, f_peak = grids(c.loop, c.amplitude_m, c.f_mid_hz, quick)
        f = np.union1d(f_band, f_peak)
        laws = law_loops(c.loop, c.fc_hz)
        plan.append((c, band, np.isin(f, f_band), np.isin(f, f_peak), int(np.flatnonzero(f == c.f_mid_hz)[0]),
                     list(laws)))
        runs += [(lp, f, c.amplitude_m, name) for name, lp in laws.items()]
    res = iter(pseudo_sensitivity_batch(runs, threads=threads, what="reset-law study"))
    curves, rows, bands = {}, [], {}
    for c, band, in_band, in_peak, m, names in plan:
        curves[c.name] = {name: next(res) for name in names}
        bands[c.name] = band
        noise = noise_figures(c, quick)
        rows += [{"loop": c.name, **_row(name, ps, in_band, in_peak, m), **noise[name]}
                 for name, ps in curves[c.name].items()]
    return curves, rows, bands


def _settled(r):
    return r["band_points_converged"] and r["peak_points_converged"]


def finding(rows):
    """One line on one loop's rows of ``compare_laws`` (``rows[0]``: the zero crossing).

    First the law with the lowest worst-in-band S_sigma among those whose band and peak points
    all reached a steady state (an unsettled value is a running maximum that was still growing;
    laws within ``TIE_DB`` of it are named with it; none if it is not ``TIE_DB`` below a settled
    zero crossing), its gain over the zero crossing and its change of the peak; a lower value of
    an unsettled law is named beside it. Then the same at the in-band frequency (``at_mid_db``,
    among the laws settled there). Last, the laws that change the noise figure (``noise_changed``)
    with their ratio to the zero crossing's."""
    return _band_finding(rows) + _mid_finding(rows) + _noise_finding(rows)


def _band_finding(rows):
    base = rows[0]
    settled = [r for r in rows if _settled(r)]
    lowest = min(rows, key=lambda r: r["worst_band_db"])
    if not settled:
        return "no law has a steady state at every point of the degraded band and the peak region"
    best = min(settled, key=lambda r: r["worst_band_db"])
    aside = "" if lowest is best or _settled(lowest) else (
        f"; {lowest['law']} reads {lowest['worst_band_db']:.1f} dB, but not every one of its points has an "
        "established steady state")
    if best is base or (_settled(base) and best["worst_band_db"] > base["worst_band_db"] - TIE_DB):
        return (f"no law with a steady state everywhere lowers the worst S_sigma over the degraded band below the "
                f"zero crossing's {base['worst_band_db']:.1f} dB by {TIE_DB:g} dB or more{aside}")
    tied = [r["law"] for r in settled if r is not best and r is not base
            and abs(r["worst_band_db"] - best["worst_band_db"]) < TIE_DB]
    name = best["law"] + (f" (and {', '.join(tied)}, within {TIE_DB:g} dB)" if tied else "")
    unsure = "" if _settled(base) else " (the zero crossing's has points without established steady state)"
    return (f"{name} gives the lowest worst S_sigma over the degraded band: {best['worst_band_db']:.1f} dB, "
            f"{base['worst_band_db'] - best['worst_band_db']:.1f} dB below the zero crossing{unsure}, at a peak of "
            f"{best['peak_db']:.1f} dB ({best['peak_db'] - base['peak_db']:+.1f} dB against the zero crossing's)"
            f"{aside}")


def _mid_finding(rows):
    base = rows[0]
    at = f"; at {base['mid_hz']:.3g} Hz"
    settled = [r for r in rows if r["at_mid_converged"]]
    if not settled:
        return f"{at} no law has an established steady state"
    best = min(settled, key=lambda r: r["at_mid_db"])
    if best is base or (base["at_mid_converged"] and best["at_mid_db"] > base["at_mid_db"] - TIE_DB):
        return f"{at} none is {TIE_DB:g} dB or more below the zero crossing's {base['at_mid_db']:.1f} dB"
    unsure = "" if base["at_mid_converged"] else " (whose steady state is not established)"
    return (f"{at} {best['law']} is lowest: {best['at_mid_db']:.1f} dB, "
            f"{base['at_mid_db'] - best['at_mid_db']:.1f} dB below the zero crossing{unsure}")


def _noise_finding(rows):
    changed = [r for r in rows[1:] if r["noise_changed"]]
    if not changed:
        return "; no law changes the noise figure (the true error's rms under sensor noise)"
    parts = ", ".join(f"{r['law']} {100 * (r['noise_ratio'] - 1):+.1f} % (+- {100 * r['noise_ratio_se']:.1f})"
                      for r in sorted(changed, key=lambda r: r["noise_ratio"]))
    return f"; the noise figure (the true error's rms under sensor noise) against the zero crossing's: {parts}"


def study_reset_laws(out, quick, threads, quant):
    """Figure ``reset_laws`` on the quantized mass loop ``quant`` and the stage at 10 nm and 80 nm;
    returns ``(studies, values)``: ``values["rows"]`` the rows of every loop (``loop`` names it),
    ``values["loops"]`` per loop its name, Q (m), amplitude (m), band and in-band frequency (Hz)
    and a one-line finding."""
    loops = study_loops(quant)
    curves, rows, bands = compare_laws(loops, quick, threads)
    info = []
    for c in loops:
        b = bands[c.name]
        info.append({"loop": c.name, "q_m": c.loop.sensor.q, "amplitude_m": c.amplitude_m, "fc_hz": c.fc_hz,
                     "band_hz": [b.lower_hz, b.upper_hz], "f_mid_hz": c.f_mid_hz, "noise_max_m": c.noise_max_m,
                     "finding": finding([r for r in rows if r["loop"] == c.name])})
    panels = [(f"{c.name}, A = {with_prefix(c.amplitude_m)}", list(curves[c.name].values()),
               (bands[c.name].lower_hz, bands[c.name].upper_hz)) for c in loops]
    fig = plot_reset_laws(panels, PEAK_HZ)
    settings = {"k_tr": K_TR, "peak_hz": PEAK_HZ, "noise_duration_s": NOISE_DURATION_S[bool(quick)],
                "noise_seeds": list(NOISE_SEEDS[bool(quick)]),
                "loops": [{**i, "laws": {name: ps.settings for name, ps in curves[i["loop"]].items()}} for i in info]}
    data = [{"loop": c.name, **row} for c in loops for row in ps_rows(curves[c.name].values())]
    lines = " ".join(f"{i['loop']}: {i['finding']}." for i in info)
    study = save_study(out, "reset_laws", fig, data, settings,
                       "Reset laws (beyond the paper): S_sigma on the measured error per law against the floor Q/A "
                       "and, beneath, the resets per period, one panel per loop: "
                       + "; ".join(f"{i['loop']} at A = {with_prefix(i['amplitude_m'])} (degraded band of the "
                                   f"zero-crossing loop {i['band_hz'][0]:.3g}-{i['band_hz'][1]:.3g} Hz)" for i in info)
                       + ". Shaded: that band and the peak region. Look at which law comes down toward the floor "
                       f"in the band and what it does to the peak. x: no established steady state. {lines}")
    return [study], {"rows": rows, "loops": info, "peak_hz": list(PEAK_HZ),
                     "noise_duration_s": NOISE_DURATION_S[bool(quick)], "noise_seeds": list(NOISE_SEEDS[bool(quick)])}
