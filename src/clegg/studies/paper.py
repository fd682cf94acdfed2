"""``clegg paper``: regenerate the paper's figures, data and settings into a folder."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import systems
from ..describing import describing_response, loop_margins
from ..plotting import save


def _controllers_study(out: Path, quick: bool):
    """SIDF Bode of both controllers and their SIDF loop margins."""
    w = np.logspace(0, 5, 200 if quick else 800)
    rows = {}
    for key, plant, ctrl in (("mass", systems.mass_plant(), systems.mass_controller()),
                             ("stage", systems.stage_plant(), systems.stage_controller())):
        resp = describing_response(ctrl, w, harmonics=(3, 5))
        save(resp.plot(title=f"SIDF of the {key} CgLp-PID"), out / f"sidf_{key}")
        m = loop_margins(ctrl, plant)
        save(m.plot(title=f"SIDF open loop, {key} system"), out / f"loop_{key}")
        rows[key] = {"controller": ctrl.params, "margins": m.to_dict()}
    (out / "controllers.json").write_text(json.dumps(rows, indent=2, default=float))
    return rows


def run_paper(out: Path, quick=False, jobs=None, quiet=False):
    """Run every study of the paper into ``out``; returns the folder path."""
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    _controllers_study(out, quick)
    return out
