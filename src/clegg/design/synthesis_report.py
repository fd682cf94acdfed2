"""The report page of a synthesis (``clegg design --out DIR``): the chosen loop beside the
starting design, the Pareto front and the table of candidates.

``write_synthesis_report(result, folder)`` writes ``index.html``, the figures (PNG and SVG),
``candidates.csv`` / ``candidates.json`` and ``designs.json``. It simulates the two loops once
more (one ``pseudo_sensitivity_batch`` run over the objective's frequencies) for their S_sigma
and resets per period at each frequency: the result keeps only each candidate's worst value.
"""
from __future__ import annotations

import html
import warnings

import numpy as np

from .._version import __version__
from ..fileio import atomic_write, write_csv, write_json

__all__ = ["write_synthesis_report", "report_loops"]

_CSS = """body{font-family:sans-serif;max-width:1280px;margin:auto;padding:1em;line-height:1.35}
table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #bbb;padding:4px 6px;font-size:13px;vertical-align:top}
.scroll{overflow-x:auto;max-width:100%}
.grid{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:14px;align-items:start}
.grid figure{margin:0;border:1px solid #ddd;padding:6px}
.grid img{width:100%;height:auto;background:#fff}.grid figcaption{font-size:13px;margin-top:4px}
tr.chosen{background:#e6f4e6}tr.start{background:#eef2fb}
.summary{border:1px solid #bbb;background:#f6f8fa;padding:8px 12px;margin:1em 0}"""


def _table(rows, cols, row_class=None):
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in rows:
        cls = row_class(r) if row_class else ""
        tds = "".join(f"<td>{html.escape(str(r.get(c, '')))}</td>" for c in cols)
        body.append(f'<tr class="{cls}">{tds}</tr>' if cls else f"<tr>{tds}</tr>")
    return f'<div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table></div>'


def report_loops(result):
    """The loops the report compares: ``{"start": Loop or None, "chosen": Loop or None}``.

    The starting design's loop has no time regularization; the chosen one is ``result.loop``.
    """
    from ..loop import Loop
    start = None
    if result.start_controller is not None:
        start = Loop(result.plant, result.start_controller, result.request["fs"], result.sensor,
                     reset_coordinates=result.request.get("reset_coordinates", "tustin"),
                     delay=result.request.get("delay", 0))
    return {"start": start, "chosen": result.loop}


def _num(v, fmt=".2f"):
    if v is None:
        return "-"
    v = float(v)
    return format(v, fmt) if np.isfinite(v) else ("inf" if v > 0 else "-" if np.isnan(v) else "-inf")


def _bode_figure(result, loops):
    """SIDF loop gains ``L(j 2 pi f)`` of the two designs, magnitude and phase over f in Hz."""
    import matplotlib.pyplot as plt

    from ..analysis.margins import open_loop
    fc = result.request["fc_hz"]
    f = np.geomspace(fc / 100, min(fc * 30, 0.49 * result.request["fs"]), 400)
    fig, (am, ap) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 4.8), layout="constrained")
    for key, style in (("start", "k--"), ("chosen", "C0-")):
        lp = loops[key]
        if lp is None:
            continue
        L = open_loop(result.plant, lp.controller, 2 * np.pi * f)
        am.semilogx(f, 20 * np.log10(np.abs(L)), style, label=key)
        ap.semilogx(f, np.degrees(np.unwrap(np.angle(L))), style, label=key)
    fo = np.asarray(result.freqs_hz)
    for a in (am, ap):   # the objective's frequencies
        a.axvspan(fo.min(), fo.max(), color="C1", alpha=0.12, lw=0, label="objective" if a is am else None)
    am.axhline(0, color="0.6", lw=0.8)
    ap.axhline(-180, color="0.6", lw=0.8)
    am.set_ylabel("|L_DF| (dB)")
    ap.set_ylabel("phase (deg)")
    ap.set_xlabel("frequency (Hz)")
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
    am.legend(fontsize=8)
    am.set_title("SIDF loop gain of the two designs", fontsize=9)
    return fig


def _s_sigma_figure(result, sims):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    for key, style in (("start", "ks--"), ("chosen", "C0o-")):
        ps = sims.get(key)
        if ps is not None:
            ax.semilogx(ps.freqs_hz, ps.s_meas_db, style, label=key)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("S_sigma (dB)")
    ax.grid(True, which="both", alpha=0.3)
    if sims:
        ax.legend(fontsize=8)
    ax.set_title("simulated S_sigma over the objective's frequencies" if sims else
                 "no loop to simulate: neither design is feasible", fontsize=9)
    return fig


def write_synthesis_report(result, folder, op_counts=None, *, threads=None):
    """Write the report page of ``result`` into ``folder``.

    Parameters
    ----------
    result : SynthesisResult
    folder : str or Path
        An existing, writable folder.
    op_counts : dict, optional
        ``{"start": {...}, "chosen": {...}}``, each with ``worst`` and ``no_reset`` (dicts of
        ``multiplies``, ``adds``, ``compares``: the cost of one controller step, as
        ``clegg.export_c`` counts it); left out of the page when None.
    threads : int, optional
        Kernel threads of the simulation of the two loops.

    Returns
    -------
    pathlib.Path
        The page, ``folder / "index.html"``.
    """
    from pathlib import Path

    from ..plotting import save
    from ..simulation.metrics import pseudo_sensitivity_batch
    from .synthesis import PARAMS, SynthesisResult
    if not isinstance(result, SynthesisResult):
        raise TypeError(f"result must be a clegg.SynthesisResult, got {type(result).__name__}")
    out = Path(folder)
    loops = report_loops(result)
    keys = [k for k in ("start", "chosen") if loops[k] is not None]
    A = result.request["amplitude"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = pseudo_sensitivity_batch([(loops[k], result.freqs_hz, A, k) for k in keys],
                                       threads=threads) if keys else []
    sims = dict(zip(keys, res))
    rows = {"start": result.candidates[result.start],
            "chosen": None if result.chosen is None else result.candidates[result.chosen]}
    designs = {}
    for key in ("start", "chosen"):
        r = rows[key]
        if r is None:
            continue
        ps = sims.get(key)
        d = {"row": result.start if key == "start" else result.chosen, **{p: r[p] for p in PARAMS},
             "fc_hz": r["fc_hz"], "pm_deg": r["pm_deg"], "gm_db": r["gm_db"], "ms": r["ms"],
             "certificate": r["certificate"], "predicted_db": r["predicted_db"], "objective_db": r["objective_db"],
             "reason": r["reason"]}
        if ps is not None:
            d.update(freqs_hz=np.asarray(ps.freqs_hz).tolist(), s_sigma_db=np.asarray(ps.s_meas_db).tolist(),
                     resets_per_period=np.asarray(ps.resets_per_period).tolist(), diverged=bool(np.any(ps.diverged)))
        if op_counts and key in op_counts:
            d["ops"] = op_counts[key]
        designs[key] = d
    write_json(out / "designs.json", {"message": result.message, "improved": result.improved,
                                      "improvement_db": result.improvement_db, "designs": designs})
    cand = result.rows()
    write_csv(out / "candidates.csv", cand)
    write_json(out / "candidates.json", cand)
    figs = [("pareto", result.plot(), "every candidate's predicted (open) and simulated (filled) worst S_sigma "
             "against its peak of |S_DF|; the Pareto front joined, the start (square) and the chosen (star)"),
            ("bode", _bode_figure(result, loops), "SIDF loop gain L_DF(j 2 pi f) of the starting and the chosen "
             "design, over f in Hz; the objective's frequencies shaded"),
            ("s_sigma", _s_sigma_figure(result, sims), "S_sigma of the two loops simulated over the objective's "
             "frequencies with the sensor's quantizer and noise")]
    for name, fig, _ in figs:
        save(fig, out / name)

    def ops(d, which):
        o = d.get("ops", {}).get(which)
        return "-" if not o else f"{o['multiplies']} mul, {o['adds']} add, {o['compares']} cmp"

    comp = []
    def param(p):
        return lambda d: f"{d[p]:g}"

    for label, get in (("row", lambda d: d["row"]), *((p, param(p)) for p in PARAMS),
                       ("SIDF crossover [Hz]", lambda d: _num(d["fc_hz"])),
                       ("phase margin [deg]", lambda d: _num(d["pm_deg"])),
                       ("gain margin [dB]", lambda d: _num(d["gm_db"])),
                       ("peak |S_DF|", lambda d: _num(d["ms"], ".3f")),
                       ("certificate", lambda d: d["certificate"]),
                       ("predicted worst S_sigma (ideal sensor) [dB]", lambda d: _num(d["predicted_db"])),
                       ("simulated worst S_sigma [dB]", lambda d: _num(d["objective_db"])),
                       ("resets per period (min-max)", lambda d: "-" if "resets_per_period" not in d else
                        f"{np.nanmin(d['resets_per_period']):.2f}-{np.nanmax(d['resets_per_period']):.2f}"),
                       ("C step, worst case", lambda d: ops(d, "worst")),
                       ("C step, no reset", lambda d: ops(d, "no_reset")),
                       ("remark", lambda d: d["reason"] or "-")):
        comp.append({"": label, **{k: str(get(d)) for k, d in designs.items()}})
    per_f = []
    for i, fz in enumerate(result.freqs_hz):
        r = {"f [Hz]": f"{fz:g}"}
        for k, d in designs.items():
            if "s_sigma_db" in d:
                r[f"{k}: S_sigma [dB]"] = _num(d["s_sigma_db"][i])
                r[f"{k}: resets/period"] = _num(d["resets_per_period"][i])
        per_f.append(r)
    cols = ["row", "origin", "status", *PARAMS, "certificate", "ms", "gm_db", "predicted_db", "objective_db",
            "pareto", "reason"]
    table = []
    for r in cand:
        t = {c: r.get(c, "") for c in cols}
        for c in ("ms", "gm_db", "predicted_db", "objective_db"):
            t[c] = _num(r.get(c), ".3f" if c == "ms" else ".2f")
        t["status"] = {"simulated": "simulated", "predicted": "predicted only"}.get(r["status"], r["status"])
        table.append(t)

    def row_class(t):
        return "chosen" if t["row"] == result.chosen else "start" if t["row"] == result.start else ""

    fig_html = "".join(
        f'<figure id="fig-{n}"><img src="{n}.png" alt="{n}"><figcaption><b>{n}</b>: {html.escape(cap)} '
        f'<a href="{n}.svg">SVG</a></figcaption></figure>' for n, _, cap in figs)
    req = result.request
    f = np.asarray(result.freqs_hz)
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>clegg design: synthesis report</title>
<style>{_CSS}</style></head><body>
<h1>CgLp-PID synthesis: the chosen loop beside the starting design</h1>
<div class="summary"><b>{html.escape(result.message)}.</b>
{'Improved' if result.improved else 'NOT improved'} (threshold {result.min_improvement_db:g} dB).
Request: crossover {req['fc_hz']:g} Hz, phase margin {req['pm_deg']:g} deg,
reference amplitude {req['amplitude']:g} (plant output unit), fs = {req['fs']:g} Hz,
quantizer q = {req['q']:g} (plant output unit); objective: worst S_sigma over {f.size} frequencies
from {f.min():g} to {f.max():g} Hz. {result.counts.get('total', 0)} candidates,
{result.counts.get('simulated', 0)} simulated, {result.seconds.get('total', 0.0):.1f} s. Generated by clegg
{html.escape(__version__)}. Data: <a href="candidates.csv">candidates.csv</a>,
<a href="candidates.json">candidates.json</a>, <a href="designs.json">designs.json</a>.</div>
<h2 id="designs">The two designs</h2>
<p>The starting design is <code>design_cglp_pid</code> with its defaults and no time regularization.
S_sigma and resets per period are simulated again for this page (one batched run of the two loops, the same
seeded simulation as the search's: its worst value is the row's simulated worst S_sigma).
The C step cost is what <code>clegg export</code> would write for each loop.</p>
{_table(comp, ["", *designs])}
<h2 id="per-frequency">Per frequency</h2>{_table(per_f, list(per_f[0]) if per_f else [])}
<h2 id="figures">Figures</h2><div class="grid">{fig_html}</div>
<h2 id="candidates">Candidates</h2>
<p>"simulated": the worst S_sigma is simulated; "predicted only": only the ideal-sensor prediction
(<code>closed_loop_hosidf</code>) was computed. The start is shaded blue, the chosen green.</p>
{_table(table, cols, row_class)}
</body></html>
"""
    return atomic_write(out / "index.html", doc)
