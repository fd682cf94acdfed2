"""The word length of the stage's fixed-point controller: does running the controller in
integers, as the experiment's FPGA did, move S_sigma, the degraded band or TR's gain?

Not a claim of the paper (it simulated in double precision and ran the controller on an FPGA):
the precision stage at its encoder resolutions (10 nm and 80 nm) and 30 um, without and with
TR - 2.5 f_c, its controller in fixed point of 12 to 32 bits. The formats come from
``clegg.choose_fixed_point``: one per loop and word length, from the double runs' worst-case
signals at every frequency of the study, with one bit of headroom. Per (resolution, TR, word):
the worst S_sigma over the experiment's degraded band, its difference to double precision, the
peak near crossover, the band's edges (full mode), the controller's overflows; per word, TR's
gain. All points run in one ``pseudo_sensitivity_batch`` call.
"""
from __future__ import annotations

import numpy as np

from ..analysis.bands import measured_degraded_band
from ..design.wordlength import choose_fixed_point, signal_ranges
from ..sensor import Quantizer, Sensor
from ..simulation.metrics import pseudo_sensitivity_batch
from ..timereg import TimeRegularization
from . import stage
from .common import ps_rows, save_study
from .figures import plot_word_lengths

#: Word lengths of the study (bits, sign included); 12 bits shows where the words start to matter.
WORDS = (12, 16, 20, 24, 28, 32)
QUICK_WORDS = (12, 16, 24, 32)
#: Headroom of every chosen format (bits above the largest magnitude of the double runs).
HEADROOM_BITS = 1
#: TR - k f_c of the study (f_c: the stage table's design crossover).
K_TR = 2.5
#: Reference amplitude (m): the experiment's 30 um at low frequencies, held constant.
AMPLITUDE_M = stage.PROFILE["a0"]
#: Frequencies (Hz): inside the experiment's degraded bands, and near the peak (crossover 150 Hz).
BAND_HZ = (3.0, 5.0, 6.5, 10.0, 15.0, 25.0, 40.0, 60.0, 90.0)
PEAK_HZ = (150.0, 200.0)
QUICK_BAND_HZ = (10.0,)
QUICK_PEAK_HZ = (150.0,)
#: Resolutions (nm) of the study; quick mode runs 80 nm, the one whose band (5-60 Hz) is wide.
RESOLUTIONS_NM = (10, 80)
QUICK_RESOLUTIONS_NM = (80,)
#: A change of S_sigma or of TR's gain counts from this many dB (the stage study's threshold).
CHANGE_DB = 1.0
#: The label of the double-precision curves.
DOUBLE = "double"


def grid(quick):
    """``(resolutions nm, words, band frequencies, peak frequencies)`` of the study (Hz)."""
    if quick:
        return QUICK_RESOLUTIONS_NM, QUICK_WORDS, np.array(QUICK_BAND_HZ), np.array(QUICK_PEAK_HZ)
    return RESOLUTIONS_NM, WORDS, np.array(BAND_HZ), np.array(PEAK_HZ)


def study_loops(resolutions_nm):
    """``{(nm, "no TR" | "TR - 2.5 f_c"): loop}`` in double precision."""
    base = stage.stage_loop()
    tr = TimeRegularization.from_crossover(stage.design_fc_hz(), K_TR)
    out = {}
    for nm in resolutions_nm:
        lq = base.with_(sensor=Sensor(Quantizer(q=nm * 1e-9)))
        out[(nm, "no TR")] = lq
        out[(nm, f"TR - {K_TR:g} f_c")] = lq.with_(time_regularization=tr)
    return out


def in_band(f, nm):
    """Which of the frequencies ``f`` (Hz) lie in the experiment's degraded band at ``nm`` (the
    80 nm band where the grid has no point in the 10 nm one)."""
    lo, hi = stage.MEASURED_BANDS_HZ[nm]
    m = (f >= lo) & (f <= hi)
    if not m.any():
        lo, hi = stage.MEASURED_BANDS_HZ[80]
        m = (f >= lo) & (f <= hi)
    return m


def _worst(ps, mask):
    s = np.where(mask, ps.s_meas_db, -np.inf)
    i = int(np.argmax(s))
    return float(ps.s_meas_db[i]), float(ps.freqs_hz[i]), bool(ps.converged[mask].all())


def _change(ps, ref, mask):
    """``(signed difference of largest magnitude, its frequency, points compared)`` of S_sigma
    (dB) between ``ps`` and ``ref`` over the points ``mask`` where both established a steady
    state (elsewhere a value may be too low); NaN where no point qualifies."""
    ok = mask & ps.converged & ref.converged
    if not ok.any():
        return np.nan, np.nan, 0
    d = np.where(ok, ps.s_meas_db - ref.s_meas_db, 0.0)
    i = int(np.argmax(np.abs(d)))
    return float(d[i]), float(ps.freqs_hz[i]), int(ok.sum())


def compare_words(quick=False, threads=None):
    """S_sigma of every (resolution, TR, word length) of the study, and of double precision.

    Returns ``(curves, rows, choices, f)``: the PseudoSensitivity per ``(nm, tr, word)`` (word
    ``DOUBLE`` for double precision, ``"ideal"`` for the unquantized double loop in full
    mode); one row per curve (``nm``, ``tr``, ``word``; ``worst_band_db`` at ``worst_band_hz``
    over the band points (``in_band``) and its difference ``worst_band_vs_double_db``;
    ``change_db`` at ``change_hz``, the largest pointwise difference to double over the band
    points where both have a steady state (``change_points`` of them); ``peak_db`` and
    ``peak_vs_double_db`` over the peak points; the degraded band ``band_hz`` (full mode, else
    ``None``); ``overflows`` over the curve's points; ``band_freqs_hz``, ``band_s_db`` and
    ``band_converged`` of the band points; ``converged``; ``frac_bits`` of the format); the
    ``WordLengthChoice`` per ``(nm, tr, word)``; the frequencies (Hz)."""
    res_nm, words, fb, fp = grid(quick)
    f = np.union1d(fb, fp)
    cases, keys, choices = [], [], {}
    for (nm, tr), loop in study_loops(res_nm).items():
        ranges = signal_ranges(loop, f, AMPLITUDE_M)
        cases.append((loop, f, AMPLITUDE_M, f"{nm} nm, {tr}, {DOUBLE}"))
        keys.append((nm, tr, DOUBLE))
        for w in words:
            ch = choose_fixed_point(loop, ranges=ranges, word_bits=w, headroom_bits=HEADROOM_BITS)
            choices[(nm, tr, w)] = ch
            cases.append((loop.with_(arithmetic=ch.fixed_point), f, AMPLITUDE_M, f"{nm} nm, {tr}, {w} bits"))
            keys.append((nm, tr, w))
    if not quick:
        cases.append((stage.stage_loop(), f, AMPLITUDE_M, "no quantization, double"))
        keys.append((0, "no TR", "ideal"))
    curves = dict(zip(keys, pseudo_sensitivity_batch(cases, threads=threads, what="word-length study")))
    ideal = curves.get((0, "no TR", "ideal"))
    fc = stage.design_fc_hz()
    peak = np.isin(f, fp)
    rows = []
    for (nm, tr, w), ps in curves.items():
        if w == "ideal":
            continue
        band = in_band(f, nm)
        wb, fbw, cb = _worst(ps, band)
        pk, fpk, cp = _worst(ps, peak)
        d = curves[(nm, tr, DOUBLE)]
        db_, _, _ = _worst(d, band)
        dp, _, _ = _worst(d, peak)
        ch, fch, nch = _change(ps, d, band)
        edges = None
        if ideal is not None:
            b = measured_degraded_band(f, ps.s_meas_db, ideal.s_meas_db, ps.floor_db, below_hz=fc)
            edges = None if b.band is None else [float(b.band[0]), float(b.band[1])]
        rows.append({"nm": nm, "tr": tr, "word": w, "worst_band_db": wb, "worst_band_hz": fbw,
                     "worst_band_vs_double_db": wb - db_, "band_points_converged": cb,
                     "change_db": ch, "change_hz": fch, "change_points": nch,
                     "peak_db": pk, "peak_hz": fpk, "peak_vs_double_db": pk - dp, "peak_converged": cp,
                     "band_hz": edges, "overflows": int(np.sum(ps.overflows)), "converged": bool(ps.converged.all()),
                     "band_freqs_hz": [float(x) for x in f[band]], "band_s_db": [float(x) for x in ps.s_meas_db[band]],
                     "band_converged": [bool(x) for x in ps.converged[band]],
                     "frac_bits": None if w == DOUBLE else [int(x) for x in choices[(nm, tr, w)].frac_bits]})
    return curves, rows, choices, f


#: Numbers of a row that may be NaN (``null`` once written to JSON: ``fileio.write_json``).
_MAYBE_NAN = ("worst_band_db", "worst_band_vs_double_db", "change_db", "change_hz", "peak_db", "peak_vs_double_db")


def _read(rows):
    """The rows with ``None`` (NaN read back from JSON) as NaN again."""
    def num(x):
        return np.nan if x is None else x
    return [{**r, **{k: num(r[k]) for k in _MAYBE_NAN}, "band_s_db": [num(x) for x in r["band_s_db"]]} for r in rows]


def tr_gains(rows):
    """``{(nm, word): TR's gain}`` in dB: the largest ``S_sigma(no TR) - S_sigma(TR)`` over the
    band points where both have a steady state (the stage study's gain), NaN where none has."""
    rows = _read(rows)
    by = {(r["nm"], r["tr"], r["word"]): r for r in rows}
    out = {}
    for (nm, tr, w), r in by.items():
        if tr == "no TR":
            t = next(v for (n2, t2, w2), v in by.items() if n2 == nm and w2 == w and t2 != "no TR")
            g = [a - b for a, b, ca, cb in zip(r["band_s_db"], t["band_s_db"], r["band_converged"],
                                                t["band_converged"]) if ca and cb]
            out[(nm, w)] = float(max(g)) if g else float("nan")
    return out


def _band_distance(band, measured):
    """Sum of the edges' distances in decades from the measured band (inf without a band)."""
    if band is None:
        return np.inf
    return float(sum(abs(np.log10(a / b)) for a, b in zip(band, measured)))


def _band_txt(b):
    return "none" if b is None else f"{b[0]:.3g}-{b[1]:.3g} Hz"


def _gain_txt(g):
    return f"{g:.2f} dB" if np.isfinite(g) else "none measurable (no band point in steady state)"


def holding_words(rows, nm):
    """The word lengths (ascending) from which on every fixed-point row at ``nm`` (with and
    without TR) stays within ``CHANGE_DB`` of double precision, band and peak, without overflows."""
    fx = [r for r in _read(rows) if r["nm"] == nm and r["word"] != DOUBLE]
    words = sorted({r["word"] for r in fx})

    def ok(w):
        return all(r["change_points"] > 0 and abs(r["change_db"]) < CHANGE_DB and abs(r["peak_vs_double_db"])
                   < CHANGE_DB and r["overflows"] == 0 for r in fx if r["word"] == w)
    out = []
    for w in reversed(words):
        if not ok(w):
            break
        out.insert(0, w)
    return out


def finding(rows):
    """One line, at 80 nm: the shortest word from which on fixed point stays within ``CHANGE_DB``
    of double (worst in-band S_sigma, peak), how far it moves TR's gain there, what the shorter
    words do, and whether some word brings the degraded band (its edges: full mode) or TR's gain
    towards the experiment's (5-60 Hz, TR improving it)."""
    rows = _read(rows)
    r80 = [r for r in rows if r["nm"] == 80]
    if not r80:
        return "no 80 nm case was run"
    fx = [r for r in r80 if r["word"] != DOUBLE]
    hold = holding_words(rows, 80)
    gains = tr_gains(rows)
    g0 = gains[(80, DOUBLE)]
    dg = {w: gains[(80, w)] - g0 for w in sorted({r["word"] for r in fx})}
    ov = sum(r["overflows"] for r in fx)
    meas = stage.MEASURED_BANDS_HZ[80]
    if hold:
        within = [r for r in fx if r["word"] in hold]
        wb = max(within, key=lambda r: abs(r["change_db"]))
        wp = max(within, key=lambda r: abs(r["peak_vs_double_db"]))
        wg = max(hold, key=lambda w: abs(dg[w]) if np.isfinite(dg[w]) else -1.0)
        head = (f"at 80 nm, words of {hold[0]} bits and more stay within {CHANGE_DB:g} dB of double precision "
                f"(S_sigma in the band {wb['change_db']:+.2f} dB at most, {wb['word']} bits, {wb['tr']}, "
                f"{wb['change_hz']:g} Hz; peak {wp['peak_vs_double_db']:+.2f} dB) and change TR's gain "
                f"({_gain_txt(g0)} in double) by {dg[wg]:+.2f} dB at most ({wg} bits)")
    else:
        head = f"at 80 nm, no word length of the study stays within {CHANGE_DB:g} dB of double precision"
    if any(r["nm"] == 10 for r in rows):
        h10 = holding_words(rows, 10)
        head += f" (at 10 nm {f'from {h10[0]} bits' if h10 else 'no word length'})"
    short = [r for r in fx if r["word"] not in hold]
    if short:
        ws = max(short, key=lambda r: abs(r["change_db"]) if np.isfinite(r["change_db"]) else -1.0)
        moved = (f"by up to {ws['change_db']:+.2f} dB ({ws['word']} bits, {ws['tr']}, {ws['change_hz']:g} Hz)"
                 if np.isfinite(ws["change_db"]) else "by an amount not measurable (no band point in steady state)")
        head += (f"; shorter words move S_sigma in the band {moved}, TR's gain to "
                 + ", ".join(_gain_txt(gains[(80, w)]) + f" at {w} bits" for w in sorted({r['word'] for r in short})))
    toward = [w for w, d in dg.items() if d >= CHANGE_DB]
    closer = []
    if any(r["band_hz"] is not None for r in r80):
        d0 = next(r for r in r80 if r["word"] == DOUBLE and r["tr"] == "no TR")
        dist0 = _band_distance(d0["band_hz"], meas)
        nt = [r for r in fx if r["tr"] == "no TR"]
        closer = [r["word"] for r in nt if _band_distance(r["band_hz"], meas) < dist0 - 0.05]
        head += (f"; the degraded band (no TR) is {_band_txt(d0['band_hz'])} in double, "
                 + ", ".join(f"{_band_txt(r['band_hz'])} at {r['word']} bits" for r in nt))
    else:
        head += "; band edges not measured (quick mode)"
    parts = []
    if closer:
        parts.append(f"the band closer to the experiment's {meas[0]:g}-{meas[1]:g} Hz at "
                     + ", ".join(f"{w} bits" for w in closer))
    if toward:
        parts.append(f"TR's gain {CHANGE_DB:g} dB or more above double's at " + ", ".join(f"{w} bits" for w in toward))
    tail = ("so fixed point moves the results towards the experiment's: " + "; ".join(parts) if parts else
            f"so fixed point moves neither the degraded band nor TR's gain towards the experiment's "
            f"({meas[0]:g}-{meas[1]:g} Hz, TR improving it)")
    return f"{head}; {ov} overflows in all the fixed-point runs; {tail}"


def study_fixed_point(out, quick, threads):
    """Figure ``fixed_point``; returns ``(studies, values)`` with the rows, TR's gains, the
    chosen formats and a one-line finding."""
    curves, rows, choices, f = compare_words(quick, threads)
    line = finding(rows)
    gains = tr_gains(rows)
    res_nm, words, fb, fp = grid(quick)
    fig = plot_word_lengths(rows, gains, list(words), res_nm, DOUBLE, CHANGE_DB,
                            f"Stage, 30 um: the controller in fixed point ({HEADROOM_BITS} bit of headroom)")
    formats = {f"{nm} nm, {tr}, {w} bits": {"fixed_point": ch.fixed_point.describe(), "rows": ch.rows()}
               for (nm, tr, w), ch in choices.items()}
    settings = {"amplitude_m": AMPLITUDE_M, "k_tr": K_TR, "headroom_bits": HEADROOM_BITS, "words": list(words),
                "resolutions_nm": list(res_nm), "freqs_hz": [float(x) for x in f],
                "band_freqs_hz": [float(x) for x in fb], "peak_freqs_hz": [float(x) for x in fp],
                "measured_bands_hz": {str(k): list(v) for k, v in stage.MEASURED_BANDS_HZ.items()},
                "formats": formats}
    study = save_study(out, "fixed_point", fig, ps_rows(curves.values()), settings,
                       "The controller in fixed point (beyond the paper): the largest change of S_sigma over the "
                       "experiment's degraded band against double precision (top; dotted: "
                       f"+-{CHANGE_DB:g} dB) and TR's largest gain there (bottom; dashed: double precision) against the word length, without and with "
                       f"TR - {K_TR:g} f_c, for the stage at 30 um. Formats from the double runs' signal ranges with "
                       f"{HEADROOM_BITS} bit of headroom. Look at the word length below which the changes leave "
                       f"the dotted lines, and whether TR's gain follows. {line[:1].upper() + line[1:]}.")
    values = {"rows": rows, "tr_gain_db": [{"nm": nm, "word": w, "gain_db": g} for (nm, w), g in gains.items()],
              "finding": line, "words": list(words), "resolutions_nm": list(res_nm),
              "band_freqs_hz": [float(x) for x in fb], "peak_freqs_hz": [float(x) for x in fp]}
    return [study], values
