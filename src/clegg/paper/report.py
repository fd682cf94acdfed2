"""The HTML report of the paper studies: claims table (measured, assumption, verdict), the
amplitude ranges per claim, the band law, parameter tables and the figures on a grid of equal
cells, each with a caption that says what to look at."""
from __future__ import annotations

import html
import math
import re
from pathlib import Path

from .._version import __version__
from ..fileio import atomic_write
from ..plotting import with_prefix
from .common import VERDICT_KINDS, verdict_counts, verdict_kind

_CSS = """body{font-family:sans-serif;max-width:1280px;margin:auto;padding:1em;line-height:1.35}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:4px 6px;font-size:13px;vertical-align:top}
td.ok{background:#e6f4e6}td.under{background:#fff6d9}td.not{background:#fbe3e3}
.grid{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:14px}
.grid figure{margin:0;border:1px solid #ddd;padding:6px;display:flex;flex-direction:column}
.grid{align-items:start}.grid figure.tall{grid-column:1/-1;max-width:720px;justify-self:center}
.grid img{width:100%;height:auto;object-fit:contain;background:#fff}
.grid figcaption{font-size:13px;margin-top:4px}
.summary{border:1px solid #bbb;background:#f6f8fa;padding:8px 12px;margin:1em 0}.summary nav{margin-top:6px}"""


def _cell(v):
    return html.escape(str(v))


def _table(rows, cols, classes=None, raw=()):
    """An HTML table; the columns in ``raw`` hold HTML made here (links), the rest is escaped."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in rows:
        tds = []
        for c in cols:
            cls = (classes or {}).get(c, lambda _: "")(r)
            v = str(r.get(c, "")) if c in raw else _cell(r.get(c, ""))
            tds.append(f'<td class="{cls}">{v}</td>' if cls else f"<td>{v}</td>")
        body.append("<tr>" + "".join(tds) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _verdict_class(row):
    return dict(zip(VERDICT_KINDS, ("ok", "under", "not")))[verdict_kind(row.get("verdict", ""))]


#: Where each claim is seen: the paper's figure or table (numbered as in the paper's source)
#: and the report's figures that measure it. Keyed on claim id; every id of the claims table
#: has a row (tests/test_paper.py checks both ways).
CLAIM_FIGURES = {
    "0": ("Table II", ("sidf_stage", "loop_stage")),
    "0m": ("Table I", ("sidf_mass", "loop_mass")),
    "1-all": ("Figs. 2-3", ("mass_amplitude_map", "mass_s_sigma", "mass_periods")),
    "1a": ("Figs. 2-3", ("mass_amplitude_map", "mass_s_sigma", "mass_periods")),
    "1b": ("Figs. 2-3", ("mass_amplitude_map", "mass_s_sigma", "mass_periods")),
    "1c": ("Figs. 2-3", ("mass_amplitude_map", "mass_s_sigma", "mass_periods")),
    "1d": ("Fig. 2", ("mass_s_sigma",)),
    "1e": ("Fig. 2", ("mass_s_sigma", "mass_tr_effects")),
    "2": ("Fig. 4", ("mass_amplitude_map", "mass_s_sigma")),
    "3": ("Fig. 4", ("mass_amplitude_map", "mass_s_sigma")),
    "3b": ("Fig. 4", ("mass_tr_effects",)),
    "3p": ("Fig. 4", ("mass_s_sigma",)),
    "4": ("Fig. 5", ("mass_k_study",)),
    "5": ("Figs. 5-6", ("mass_k_study",)),
    "6a": ("Figs. 9-10", ("stage_10nm", "stage_80nm")),
    "6b": ("Fig. 9", ("stage_10nm",)),
    "6c": ("Fig. 9", ("stage_10nm",)),
    "6d": ("Fig. 10", ("stage_80nm",)),
    "6e": ("Figs. 9-10", ("stage_10nm", "stage_80nm")),
    "7": ("Fig. 11", ("stage_noise_cpsd",)),
}


def _claim_links(cid, names):
    """``(paper's figure, HTML links to the report's figures)`` of claim ``cid``."""
    paper, figs = CLAIM_FIGURES.get(cid, ("", ()))
    links = ", ".join(f'<a href="#fig-{html.escape(f)}">{html.escape(f)}</a>' for f in figs if f in names)
    return paper, links


def claim_order(c):
    """Sort key of claim ids: "0", "0m", "1a", ..., "1e", "1-all", "2", "3", "3b", ..."""
    m = re.match(r"(\d+)(.*)", c["id"])
    return int(m.group(1)), "~" if m.group(2) == "-all" else m.group(2)


def _multitone_section(multi):
    """The sums-of-sines table (TR's gain per tone in the multitone run and alone, the defect), or ""."""
    if not multi:
        return ""
    rows = [{"case": g["case"], "tones": g["tones"], "tone [Hz]": f"{g['freq_hz']:g}",
             "TR gain, multitone [dB]": f"{g['tr_gain_multi_db']:.2f}",
             "TR gain, tone alone [dB]": f"{g['tr_gain_single_db']:.2f}",
             "defect, no TR [dB]": f"{g['defect_no_tr_db']:+.2f}", "defect, TR [dB]": f"{g['defect_tr_db']:+.2f}"}
            for g in multi["gains"]]
    return (f'<h2 id="multitone">Sums of sines (future work of the paper)</h2><p>{html.escape(multi["summary"])}. '
            'The defect is the tone\'s level in the multitone run over its level alone (figure '
            '<a href="#fig-multitone">multitone</a>).</p>' + _table(rows, list(rows[0])))


def _law_rows(rows):
    """The reset-law table's rows (one per loop and law): a value whose point (or, for the worst
    in band, some point of the band) has no established steady state says so beside the number."""
    def val(x, ok, where=""):
        return f"{x:.1f}{where}" + ("" if ok else " (no steady state)")

    out = []
    for r in rows:
        worst = val(r["worst_band_db"], r["worst_band_converged"], f" at {r['worst_band_hz']:.3g} Hz")
        if r["worst_band_converged"] and not r["band_points_converged"]:
            worst += f" ({r['band_points_unsettled']} of {r['band_points']} band points without steady state)"
        resets = f"{r['resets_min']:.3g}-{r['resets_max']:.3g}; {r['resets_mid']:.3g} at {r['mid_hz']:.3g} Hz"
        out.append({"loop": r["loop"], "law": r["law"], "worst in band [dB]": worst,
                    "in band [dB]": val(r["at_mid_db"], r["at_mid_converged"], f" at {r['mid_hz']:.3g} Hz"),
                    "peak [dB]": val(r["peak_db"], r["peak_converged"], f" at {r['peak_hz']:.3g} Hz"),
                    "resets / period": resets + ("" if r["converged"] else " (not all in steady state)"),
                    "noise figure (true-error rms)": _noise_cell(r),
                    "steady state": "yes" if r["converged"] else
                    "no at " + ", ".join(f"{f:.3g}" for f in r["unconverged_hz"]) + " Hz"})
    return out


def _noise_cell(r):
    """The noise figure of a reset-law row: the rms with its unit and, beside the zero crossing's,
    the mean paired ratio to it (percent, +- its standard error over the seeds)."""
    if not math.isfinite(r["noise_rms_m"]):
        return "diverged"
    text = with_prefix(r["noise_rms_m"])
    if r["law"] != "zero crossing" and math.isfinite(r["noise_ratio"]):
        se = "" if not math.isfinite(r["noise_ratio_se"]) else f" +- {100 * r['noise_ratio_se']:.1f}"
        text += f" ({100 * (r['noise_ratio'] - 1):+.1f}{se} %)"
    if r["noise_diverged"]:
        text += f" ({r['noise_diverged']} seeds diverged)"
    return text


def _reset_law_section(laws):
    """The reset-law table over the study's loops (worst S_sigma in the degraded band, in band,
    peak, resets) and a finding per loop, or ""."""
    if not laws:
        return ""
    rows = _law_rows(laws["rows"])
    lo, hi = laws["peak_hz"]
    items = "".join(f"<li><b>{html.escape(i['loop'])}</b>, A = {i['amplitude_m'] * 1e6:.3g} um, degraded band of the "
                    f"zero-crossing loop {i['band_hz'][0]:.3g}-{i['band_hz'][1]:.3g} Hz, sensor noise of the noise "
                    f"figure uniform within +-{html.escape(with_prefix(i['noise_max_m']))}: "
                    f"{html.escape(i['finding'][:1].upper() + i['finding'][1:])}.</li>" for i in laws["loops"])
    return (f'<h2 id="reset-laws">Reset laws (beyond the paper)</h2><p>The paper\'s loops at its quantization '
            f'levels, S_sigma on the measured error; bands and hysteresis in units of each loop\'s Q; peak over '
            f'{lo:g}-{hi:g} Hz (figure <a href="#fig-reset_laws">reset_laws</a>). The noise figure is the paper\'s '
            f'noise study per law: the rms of the true error under white uniform sensor noise with a zero reference '
            f'({laws["noise_duration_s"]:g} s after the transient, the mean over {len(laws["noise_seeds"])} noise seeds; '
            f'in brackets the mean ratio to the zero crossing\'s with the same seed, +- its standard error).</p>'
            f'<ul>{items}</ul>'
            + _table(rows, list(rows[0])))


def _fixed_point_rows(fx):
    """The word-length table's rows: one per (resolution, word length); without and with TR the
    worst S_sigma over the band points and the largest change against double there; TR's gain,
    the peak, the band and the overflows."""
    by = {(r["nm"], r["tr"], r["word"]): r for r in fx["rows"]}
    gains = {(g["nm"], g["word"]): g["gain_db"] for g in fx["tr_gain_db"]}
    trs = list(dict.fromkeys(r["tr"] for r in fx["rows"]))

    def db(x, fmt=".2f"):
        return "-" if x is None or not math.isfinite(x) else format(x, fmt)   # NaN is null in summary.json

    def worst(r):
        x = f"{db(r['worst_band_db'])} at {r['worst_band_hz']:.3g} Hz"
        return x + ("" if r["band_points_converged"] else " (not every point in steady state)")

    def change(r):
        if r["word"] == "double":
            return "-"
        if not r["change_points"]:
            return "no point in steady state"
        return f"{db(r['change_db'], '+.2f')} at {r['change_hz']:.3g} Hz"

    def band(b):
        return "-" if b is None else f"{b[0]:.3g}-{b[1]:.3g}"

    out = []
    for nm in fx["resolutions_nm"]:
        for w in ["double"] + list(fx["words"]):
            a, b = by[(nm, trs[0], w)], by[(nm, trs[1], w)]
            out.append({"encoder": f"{nm} nm", "word [bits]": w,
                        f"{trs[0]}: worst in band [dB]": worst(a), f"{trs[0]}: largest change [dB]": change(a),
                        f"{trs[1]}: worst in band [dB]": worst(b), f"{trs[1]}: largest change [dB]": change(b),
                        "TR gain [dB]": "no point in steady state" if db(gains[(nm, w)]) == "-" else
                        db(gains[(nm, w)]),
                        "peak [dB] (no TR / TR)": f"{db(a['peak_db'])} / {db(b['peak_db'])}",
                        "band, no TR [Hz]": band(a["band_hz"]),
                        "overflows (no TR / TR)": f"{a['overflows']} / {b['overflows']}"})
    return out


def _fixed_point_section(fx):
    """The word-length table (worst S_sigma in the band per word length, with and without TR), or ""."""
    if not fx:
        return ""
    rows = _fixed_point_rows(fx)
    fb = ", ".join(f"{x:g}" for x in fx["band_freqs_hz"])
    fp = ", ".join(f"{x:g}" for x in fx["peak_freqs_hz"])
    return (f'<h2 id="fixed-point">The controller in fixed point (beyond the paper)</h2><p>The stage at 30 um, '
            'its controller in fixed point (<code>clegg.choose_fixed_point</code>: formats from the double runs\' '
            'signal ranges, one bit of headroom); the worst S_sigma over the experiment\'s degraded band '
            f'(points at {fb} Hz; the 80 nm band where none lies in the 10 nm one), the largest change of a band '
            'point against double precision (points in steady state), TR\'s largest gain there and the peak '
            f'(at {fp} Hz) (figure <a href="#fig-fixed_point">fixed_point</a>). '
            f'{html.escape(fx["finding"][:1].upper() + fx["finding"][1:])}.</p>' + _table(rows, list(rows[0])))


def write_report(out: Path, studies, claims, controllers, summary):
    claims = sorted(claims, key=claim_order)
    names = {s["name"] for s in studies}
    claim_rows = []
    for c in claims:
        paper, links = _claim_links(c["id"], names)
        claim_rows.append({"#": c["id"], "the paper says": c["claim"], "paper": paper, "clegg measured": c["measured"],
                           "assumption": c["assumption"] or "-", "verdict": c["verdict"], "figures": links})
    par_rows = []
    for key, d in controllers.items():
        m = d["margins"]
        par_rows.append({"system": key, **{k: (f"{v:.5g}" if isinstance(v, float) else v)
                                           for k, v in d["controller"].items()},
                         "f_c [Hz]": f"{m['fc_hz']:.2f}", "PM [deg]": f"{m['pm_deg']:.2f}",
                         "H_beta": d["hbeta"]["verdict"]})
    pcols = list(dict.fromkeys(k for r in par_rows for k in r))
    law = summary["band_law"]
    lib = law["library"]

    def rng(v):
        return "-" if v is None else f"{v[0]:.3g}-{v[1]:.3g}"

    law_rows = [{"edge": "lower", "fitted c [Q]": f"{law['c_low']:.3g}", "spread": rng(law["c_low_range"]),
                 "library": f"{lib['c_low']:g}", "edges measured": law["n_edges"][0],
                 "exponent d log f / d log(Q/A)": f"{law['exponent_low']:.3f}",
                 "1/n from |S| ~ f^n at the edge": f"{1 / law['slope_at_low_edge']:.3f}"},
                {"edge": "upper", "fitted c [Q]": f"{law['c_high']:.3g}", "spread": rng(law["c_high_range"]),
                 "library": f"{lib['c_high']:g}", "edges measured": law["n_edges"][1],
                 "exponent d log f / d log(Q/A)": f"{law['exponent_high']:.3f}",
                 "1/n from |S| ~ f^n at the edge": f"{1 / law['slope_at_high_edge']:.3f}"}]
    ranges = summary["ranges"]
    rcols = list(ranges[0]) if ranges else []
    figs = []
    for s in studies:
        links = " ".join(f'<a href="{html.escape(s[k])}">{k.upper()}</a>' for k in ("svg", "csv", "json") if k in s)
        w, h = s.get("size", (4.0, 3.0))
        tall = ' class="tall"' if h > w else ""  # a tall multi-panel figure: the row's whole width
        figs.append(f'<figure id="fig-{html.escape(s["name"])}"{tall}><img src="{html.escape(s["png"])}" '
                    f'style="aspect-ratio:{w:.4g}/{h:.4g}" alt="{html.escape(s["name"])}">'
                    f'<figcaption><b>{html.escape(s["name"])}</b>: {html.escape(s.get("caption", ""))} '
                    f'{links}</figcaption></figure>')
    warn = summary["warnings"]
    warn_html = ("<p>None.</p>" if not warn else
                 "<ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warn) + "</ul>")
    times = ", ".join(f"{k}: {v:.1f} s" for k, v in summary["timings_s"].items())
    A = summary["amplitude_m"]
    by_id = {c["id"]: c for c in claims}
    v4, v5 = by_id.get("4", {}).get("values", {}), by_id.get("5", {}).get("values", {})

    def hz(v):
        return "no" if v is None else f"{v:.0f} Hz"

    crossover = (f"The k study shows both. A hold of TR - k f_c with the SIDF crossover equals TR - "
                 f"{summary['fc_sidf_hz'] / summary['fc_design_hz']:.3f} k f_c with the table's: every k of the SIDF "
                 f"variant is a shorter hold, so the smallest k keeping the peak is "
                 f"{v5.get('k_recommended')} with the table's f_c and {v5.get('k_recommended_sidf')} with the SIDF "
                 f"crossover, and TR - 1 f_c's jump starts at {hz(v4.get('jump_start_hz'))} and "
                 f"{hz(v4.get('jump_start_sidf_hz'))} respectively.")
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>clegg: paper reproduction</title>
<style>{_CSS}</style></head><body>
<h1>Time regularization against quantization-induced degradation: reproduction</h1>
<div class="summary"><b>{html.escape(verdict_counts(claims))}.</b>
Generated by clegg {html.escape(__version__)}{' (quick mode: coarse grids, not for conclusions)' if summary['quick'] else ''};
{len(studies)} figures, each with its data (CSV) and settings (JSON) beside it;
{len(warn)} simulation warnings; {sum(summary['timings_s'].values()):.0f} s in all.
<nav>Contents: <a href="#claims">claims</a> · <a href="#ranges">where the mass-system claims hold</a> ·
<a href="#band-law">degraded-band law</a> · <a href="#controllers">controllers</a> ·
{'<a href="#multitone">sums of sines</a> · ' if summary.get("multitone") else ''}{'<a href="#fixed-point">fixed point</a> · ' if summary.get("fixed_point") else ''}{'<a href="#reset-laws">reset laws</a> · ' if summary.get("reset_laws") else ''}<a href="#figures">figures</a> ·
<a href="#warnings">warnings</a></nav></div>
<p><b>Mass system's reference amplitude.</b> The paper does not state it. S_sigma depends on A only through Q/A,
so a map over (f, Q/A) gives for each claim the range of A where it holds (table below). The report uses
<b>A = {A * 1e3:.4g} mm</b> (Q/A = {20 * math.log10(summary['q_m'] / A):.1f} dB), {html.escape(summary['criterion'])}.</p>
<p><b>Design crossover.</b> The tuning rule rho = 1/(2 k f_c) uses the mass table's wc = 942 rad/s
(f_c = {summary['fc_design_hz']:.1f} Hz); with the table's K the SIDF loop crosses at
{summary['fc_sidf_hz']:.1f} Hz. {html.escape(crossover)}</p>
<h2 id="claims">Claims</h2>{_table(claim_rows, ["#", "the paper says", "paper", "clegg measured", "assumption", "verdict",
                                    "figures"], {"verdict": _verdict_class}, raw=("figures",))}
<h2 id="ranges">Where each mass-system claim holds, over the reference amplitude</h2>{_table(ranges, rcols)}
<h2 id="band-law">The degraded-band law</h2>
<p>The band where quantization raises S_sigma 3 dB above max(ideal, Q/A) lies where the ideal error amplitude
|S_DF(jw)| A is between c_low Q and c_high Q (<code>clegg.degraded_band</code>). Measured on the map:</p>
{_table(law_rows, list(law_rows[0]))}
<h2 id="controllers">Controllers</h2>{_table(par_rows, pcols)}
{_multitone_section(summary.get("multitone"))}
{_reset_law_section(summary.get("reset_laws"))}
{_fixed_point_section(summary.get("fixed_point"))}
<h2 id="figures">Figures</h2><div class="grid">{''.join(figs)}</div>
<h2 id="warnings">Simulation warnings</h2>{warn_html}
<p>Time per study: {html.escape(times)}.</p>
</body></html>
"""
    atomic_write(out / "index.html", doc)
    return out / "index.html"
