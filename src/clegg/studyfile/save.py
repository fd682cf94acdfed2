"""Files of a study run: the table, the settings that re-run it, and the summary."""
from __future__ import annotations

from .._version import __version__
from ..fileio import write_json


def save_run(out, study, res, summary, loop):
    """Write ``s_sigma.csv``, ``settings.json`` (re-runs the study; with the nominal loop's full
    description, ``Loop.describe()``) and ``summary.json`` into ``out``."""
    res.to_csv(out / "s_sigma.csv")
    write_json(out / "settings.json", {"study_file": study, "loop": loop.describe(), "clegg": __version__})
    write_json(out / "summary.json", summary)
