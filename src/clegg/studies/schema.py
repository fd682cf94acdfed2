"""Study-file schema: the sections and keys of a study file and their checks.

Every problem is reported as one ``StudyFileError`` naming the key.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

SECTIONS = {"name", "plant", "controller", "sensor", "simulation", "study"}
CGLP_KEYS = ("K", "wi", "wd", "wt", "wr_alpha", "wr", "wf", "gamma")


class StudyFileError(ValueError):
    """A study file problem: ``key: what is wrong``."""


def _num(d, key, where, *, positive=False, nonneg=False, default=None, integer=False):
    if key not in d:
        if default is not None:
            return default
        raise StudyFileError(f"{where}.{key}: missing (required)")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise StudyFileError(f"{where}.{key}: must be a{'n integer' if integer else ' number'}, got {v!r}")
    if not np.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        raise StudyFileError(f"{where}.{key}: must be {'> 0' if positive else '>= 0' if nonneg else 'finite'}, got {v!r}")
    return v


def _list(d, key, where, n=None):
    v = d.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float, list)) and not isinstance(x, bool)
                                                    for x in v):
        raise StudyFileError(f"{where}.{key}: must be a non-empty list of numbers, got {v!r}")
    if n is not None and len(v) != n:
        raise StudyFileError(f"{where}.{key}: must have {n} entries, got {len(v)}")
    return v


def load(path):
    """Read a study file (TOML or JSON) into a plain dict."""
    p = Path(path)
    if not p.is_file():
        raise StudyFileError(f"{path}: no such study file")
    try:
        if p.suffix == ".json":
            d = json.loads(p.read_text())
        else:
            d = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise StudyFileError(f"{path}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}") from None
    if isinstance(d, dict) and "study_file" in d:  # a run's settings.json
        d = d["study_file"]
    return validate(d)


def validate(d):
    if not isinstance(d, dict):
        raise StudyFileError("study: the file must hold a table of sections")
    unknown = set(d) - SECTIONS
    if unknown:
        raise StudyFileError(f"{sorted(unknown)[0]}: unknown section (allowed: {', '.join(sorted(SECTIONS))})")
    for sec in ("plant", "controller", "simulation", "study"):
        if not isinstance(d.get(sec), dict):
            raise StudyFileError(f"{sec}: missing section")
    from .build import build
    build(d)  # every semantic check happens while building
    return d


