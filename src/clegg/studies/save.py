"""Files of a study run: the table, the settings that re-run it, and the summary."""
from __future__ import annotations

import json

from .. import __version__


def save_run(out, study, res, summary):
    """Write ``s_sigma.csv``, ``settings.json`` (re-runs the study) and ``summary.json`` into ``out``."""
    res.to_csv(out / "s_sigma.csv")
    (out / "settings.json").write_text(json.dumps({"study_file": study, "clegg": __version__},
                                                  indent=2, default=float))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
