"""The degraded-band law measured on the amplitude map: where the band's edges sit relative
to the ideal error amplitude ``|S_DF(j w)| A`` in units of Q, and how they move with Q/A."""
from __future__ import annotations

import numpy as np

from ..analysis.bands import BAND_EXCESS_DB, BAND_HIGH_Q, BAND_LOW_Q, degraded_band, measured_degraded_band
from ..analysis.margins import open_loop
from .common import save_study
from .figures import plot_band_law


def _s_df(loop, f):
    return np.abs(1.0 / (1.0 + open_loop(loop.plant, loop.controller, 2 * np.pi * np.asarray(f, float))))


def _log_slope(loop, f):
    """d log|S_DF| / d log f at ``f`` (the local slope n of ``|S| ~ f^n``)."""
    h = 1e-3
    return float((np.log(_s_df(loop, [f * np.exp(h)])[0]) - np.log(_s_df(loop, [f * np.exp(-h)])[0])) / (2 * h))


def measure(m, loop):
    """Per amplitude of the map: the measured band's edges (bracketed ones only) and the ideal
    error amplitude there in units of Q, plus the prediction with the library constants."""
    rows = []
    for i, a in enumerate(m.amplitudes):
        b = measured_degraded_band(m.freqs_hz, m.s_q[i], m.ideal, m.floor[i], below_hz=m.fc_hz / 3)
        p = degraded_band(loop, float(a), q=m.q, freqs_hz=np.logspace(-2, np.log10(m.fc_hz), 3000))
        row = {"amplitude": float(a), "q_over_a": float(m.q / a), "measured": str(b), "predicted": str(p),
               "f_low_hz": np.nan, "f_high_hz": np.nan, "c_low": np.nan, "c_high": np.nan,
               "pred_low_hz": p.lower_hz or np.nan, "pred_high_hz": p.upper_hz or np.nan}
        if b.intervals:
            lo, hi, blo, bhi = b.main()
            if blo:
                row["f_low_hz"], row["c_low"] = lo, float(_s_df(loop, [lo])[0] * a / m.q)
                row["n_low"] = _log_slope(loop, lo)
            if bhi:
                row["f_high_hz"], row["c_high"] = hi, float(_s_df(loop, [hi])[0] * a / m.q)
                row["n_high"] = _log_slope(loop, hi)
        rows.append(row)
    return rows


def _geo_median(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.exp(np.median(np.log(x)))) if x.size else np.nan


def _exponent(rows, key):
    """Fitted d log f_edge / d log(Q/A) over the amplitudes where the edge was measured."""
    x = np.array([r["q_over_a"] for r in rows])
    y = np.array([r[key] for r in rows])
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def fit(rows):
    """The law's constants and exponents measured on ``rows`` (from ``measure``)."""
    cl = [r["c_low"] for r in rows]
    ch = [r["c_high"] for r in rows]
    fin = [v for v in cl if np.isfinite(v)], [v for v in ch if np.isfinite(v)]
    nl = [r.get("n_low", np.nan) for r in rows]
    nh = [r.get("n_high", np.nan) for r in rows]
    return {"c_low": _geo_median(cl), "c_high": _geo_median(ch),
            "c_low_range": [min(fin[0]), max(fin[0])] if fin[0] else None,
            "c_high_range": [min(fin[1]), max(fin[1])] if fin[1] else None,
            "n_edges": [len(fin[0]), len(fin[1])],
            "exponent_low": _exponent(rows, "f_low_hz"), "exponent_high": _exponent(rows, "f_high_hz"),
            "slope_at_low_edge": float(np.nanmedian(nl)) if np.isfinite(nl).any() else np.nan,
            "slope_at_high_edge": float(np.nanmedian(nh)) if np.isfinite(nh).any() else np.nan,
            "library": {"c_low": BAND_LOW_Q, "c_high": BAND_HIGH_Q, "excess_db": BAND_EXCESS_DB}}


def study_band_law(out, m, loop):
    """Measure and fit the law on the map; figure of edges vs Q/A; returns (studies, fit)."""
    rows = measure(m, loop)
    law = fit(rows)
    fig = plot_band_law(rows, law)
    st = save_study(out, "mass_band_law", fig, rows, {"fit": law, "fc_hz": m.fc_hz, "q": m.q},
                    "Where the degraded band's edges sit: measured edges (markers; 3 dB above max(ideal, Q/A)) "
                    "against Q/A, with the band law |S_DF| A = c Q (lines: library constants). Top: edge "
                    "frequencies (their slopes are the exponents 1/n of |S| ~ f^n); bottom: the measured c "
                    "at each edge - look at how flat the lower edge's c is and how the upper edge's spreads.")
    return [st], law, rows
