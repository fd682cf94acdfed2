"""``clegg run``: margins, H_beta and the S_sigma sweep of a study file, into a folder."""
from __future__ import annotations

from pathlib import Path

from .build import build
from .plot import curves_from_sweep, plot_study
from .save import save_run
from .schema import load


def run_study(path, out, resume=False, jobs=None, quiet=False):
    """Run a study file into ``out``; returns ``(out, summary dict)``."""
    from ..stability import hbeta
    from ..sweeps import sweep
    d = load(path)
    loop, opt = build(d)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    m = loop.margins()
    try:
        hb = hbeta(loop).to_dict() if loop.controller.realization().n_reset else None
    except ValueError as exc:
        hb = {"verdict": "undecided", "reason": str(exc)}
    res = sweep(loop, {"k": opt["tr_k"]}, opt["freqs_hz"], opt["amplitude"], out=out / "sweep", resume=resume,
                jobs=jobs, progress=not quiet, fc_hz=opt["tr_fc_hz"])
    name = d.get("name", Path(path).stem)
    curves = curves_from_sweep(res, opt["tr_k"], opt["freqs_hz"], opt["amplitude"])
    plot_study(curves, f"S_sigma: {name}", out / "s_sigma")
    summary = {"name": name, "margins": m.to_dict(), "hbeta": hb,
               "peaks_db": {c.label: c.peak_db for c in curves}}
    save_run(out, d, res, summary)
    return out, summary
