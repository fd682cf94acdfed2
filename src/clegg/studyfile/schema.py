"""Study-file schema: every section and key of a study file, its type, unit and range, in one
table (``KEYS``). The checks, the error messages and the reference table of docs/study-files.md
(``reference_table()``, or ``python -m clegg.studyfile.schema``) are all derived from it.

Why a table and not a schema library: the file is small (six sections, ~40 keys, a few rules
between keys such as "q, or full_scale and bits"), the messages must have one exact shape
(``section.key: what is wrong, got VALUE (allowed ...)``, with the nearest valid key for a
misspelling) and the same rows must print as documentation; a plain table does all three without
a runtime dependency, and a key is added by adding one row.

``validate(d)`` checks a parsed file once and returns it normalised (defaults filled in);
``load(path)`` reads TOML or JSON (or a run's ``settings.json``) and validates it. Every problem
is one ``StudyFileError`` whose message starts with the file, section or ``section.key``.
"""
from __future__ import annotations

import difflib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..scale.kinds import KINDS as DISTRIBUTIONS


class StudyFileError(ValueError):
    """A study file problem: ``section.key: what is wrong``.

    ``problems`` holds every problem found in the file, one message each (a misspelt key and a
    value out of range are both reported); the exception's text is them, one per line.
    """

    def __init__(self, message, problems=()):
        self.problems = tuple(problems) or (str(message),)
        super().__init__("\n".join(self.problems))

    @classmethod
    def combine(cls, errors):
        """One error holding the problems of ``errors`` (in order, each once)."""
        problems = tuple(dict.fromkeys(p for e in errors for p in e.problems))
        return cls(problems[0], problems)


class _Problems:
    """Collects the ``StudyFileError`` of each ``with problems:`` block, so that the checks after
    a failed one still run; ``raise_any()`` raises them all as one."""

    def __init__(self):
        self.found = []

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if isinstance(exc, StudyFileError):
            self.found.append(exc)
            return True
        return False

    def raise_any(self):
        if self.found:
            raise StudyFileError.combine(self.found)


CONTROLLER_TYPES = ("cglp_pid", "design", "matrices")
ALL = CONTROLLER_TYPES


@dataclass(frozen=True)
class Key:
    """One key of a study file.

    ``kind`` is one of ``number``, ``integer``, ``string``, ``numbers`` (a list of numbers),
    ``matrix`` (a list of rows), ``grid`` (``[start, stop, n]``), ``distribution`` (an inline table
    ``{dist = "normal", mean = 1.0, std = 0.05, relative = true}``, ``clegg.Distribution``).
    ``low``/``high`` bound numbers (``open_low``: strictly above ``low``); ``types`` lists the
    controller types a controller key belongs to.
    """

    section: str
    name: str
    kind: str
    unit: str
    doc: str
    required: str = ""        # "" optional; otherwise when it is required ("yes", or a condition)
    default: object = None
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    choices: tuple = ()
    types: tuple = ALL

    @property
    def path(self):
        return self.name if self.section == "" else f"{self.section}.{self.name}"

    def allowed(self):
        """What is allowed, in words (used in messages and in the reference table)."""
        if self.choices:
            return "one of " + ", ".join(json.dumps(c) for c in self.choices)
        if self.kind == "grid":
            return "[start, stop, n]: 0 < start < stop < fs/2, n an integer >= 1 (log-spaced)"
        if self.kind == "distribution":
            return ("a table {dist = ..., relative = false}, dist one of " +
                    ", ".join(f'"{k}" ({", ".join(v)})' for k, v in DISTRIBUTIONS.items()))
        what = {"number": "a number", "integer": "an integer", "string": "a string",
                "numbers": "a non-empty list of numbers", "matrix": "a matrix (list of rows of numbers)"}[self.kind]
        if self.kind == "integer" and self.low is not None and self.high is not None and self.high - self.low < 4:
            return "one of the integers " + ", ".join(str(i) for i in range(int(self.low), int(self.high) + 1))
        rng = []
        if self.low is not None:
            rng.append(f"{'>' if self.open_low else '>='} {self.low:g}")
        if self.high is not None:
            rng.append(f"<= {self.high:g}")
        if rng:
            what += (", each " if self.kind == "numbers" else " ") + " and ".join(rng)
        return what


_CG = ("cglp_pid",)
_DS = ("design",)
_MX = ("matrices",)
_CGDS = ("cglp_pid", "design")

KEYS = (
    Key("", "name", "string", "", "title of the study (default: the file's name)"),
    # plant: num/den or A/B/C
    Key("plant", "num", "numbers", "", "numerator coefficients, descending powers of s", "with den"),
    Key("plant", "den", "numbers", "", "denominator coefficients, descending powers of s", "with num"),
    Key("plant", "A", "matrix", "", "state matrix (n x n)", "with B, C"),
    Key("plant", "B", "matrix", "", "input matrix (n x 1)", "with A, C"),
    Key("plant", "C", "matrix", "", "output matrix (1 x n); the plant is strictly proper", "with A, B"),
    Key("plant", "frf", "string", "", "a measured frequency response (.csv, .mat or .npz, read by clegg.load_frf; "
        "a relative path is from the study file's folder), in place of a model: for the frequency-domain "
        "analyses only (margins, theta_N), so without [study] and [uncertainty], which simulate"),
    Key("plant", "frf_name", "string", "", "name of the measured data (default: the file's stem)", "with frf"),
    # controller
    Key("controller", "type", "string", "", "how the controller is given", default="cglp_pid",
        choices=CONTROLLER_TYPES),
    Key("controller", "K", "number", "", "gain of the CgLp-PID (paper eq. 6)", "yes", low=0, open_low=True,
        types=_CG),
    Key("controller", "wi", "number", "rad/s", "integrator corner", "yes", low=0, types=_CG),
    Key("controller", "wd", "number", "rad/s", "lead zero", "yes", low=0, open_low=True, types=_CG),
    Key("controller", "wt", "number", "rad/s", "lead pole (taming)", "yes", low=0, open_low=True, types=_CG),
    Key("controller", "wr_alpha", "number", "rad/s", "corner of the CgLp's GFORE", "yes", low=0, open_low=True,
        types=_CG),
    Key("controller", "wr", "number", "rad/s", "CgLp lead zero (design: optional, fixes it)", "cglp_pid",
        low=0, open_low=True, types=_CGDS),
    Key("controller", "wf", "number", "rad/s", "CgLp lead pole (design: optional, default wf_factor wc)",
        "cglp_pid", low=0, open_low=True, types=_CGDS),
    Key("controller", "gamma", "number", "", "reset coefficient (design: default 0)", "cglp_pid", low=-1,
        high=1, types=_CGDS),
    Key("controller", "order", "string", "", "where the CgLp sits", default="cglp-first",
        choices=("cglp-first", "pid-first"), types=_CGDS),
    Key("controller", "fc_hz", "number", "Hz", "requested crossover", "yes", low=0, open_low=True, types=_DS),
    Key("controller", "pm_deg", "number", "deg", "requested phase margin (needed unless a and wr are given)",
        low=0, high=180, types=_DS),
    Key("controller", "cglp_share", "number", "", "share of the lead at wc given by the CgLp (default 0.5; not with "
        "a or wr, which fix the split)", low=0, high=1, types=_DS),
    Key("controller", "a", "number", "", "lead ratio of D (wd = wc/a, wt = wc a)", low=1, types=_DS),
    Key("controller", "wi_factor", "number", "", "wi = wc / wi_factor", default=10.0, low=0, open_low=True,
        types=_DS),
    Key("controller", "wf_factor", "number", "", "wf = wf_factor wc (default 10; not with wf)", low=0,
        open_low=True, types=_DS),
    Key("controller", "A", "matrix", "", "controller state matrix, states [non-resetting; resetting]", "yes",
        types=_MX),
    Key("controller", "B", "matrix", "", "controller input matrix", "yes", types=_MX),
    Key("controller", "C", "matrix", "", "controller output matrix", "yes", types=_MX),
    Key("controller", "D", "matrix", "", "controller feedthrough", "yes", types=_MX),
    Key("controller", "A_rho", "matrix", "", "reset matrix (n x n)", "yes", types=_MX),
    Key("controller", "shaping_num", "numbers", "", "shaped reset: numerator of the trigger filter C_s (the reset "
        "fires when C_s times R's input crosses zero), descending powers of s", "with shaping_den"),
    Key("controller", "shaping_den", "numbers", "", "denominator of C_s (proper), descending powers of s",
        "with shaping_num"),
    Key("controller", "reset_law", "string", "", "when R resets (clegg.reset_law): at a zero crossing of its "
        "input v, when v enters the band |v| < reset_delta, at a zero crossing armed once |v| > reset_delta, or "
        "while v w < -reset_delta w^2 (w R's output)", default="zero_crossing",
        choices=("zero_crossing", "band", "hysteresis", "sector")),
    Key("controller", "reset_delta", "number", "R's input unit", "parameter of reset_law: delta of band and "
        "hysteresis (R's input unit: the error's with the CgLp first), eps of sector (default 0)",
        "band, hysteresis", low=0),
    # sensor
    Key("sensor", "q", "number", "plant output unit", "quantization step (0: none)", low=0),
    Key("sensor", "full_scale", "number", "plant output unit", "measurement range (full scale); "
        "q = full_scale / 2**bits", "with bits", low=0, open_low=True),
    Key("sensor", "bits", "integer", "", "quantizer bits", "with full_scale", low=1, high=64),
    Key("sensor", "mode", "string", "", "quantizer: rounding q floor(v/q + 1/2) (the paper's) or truncating "
        "q floor(v/q)", default="round", choices=("round", "floor")),
    Key("sensor", "noise", "string", "", "sensor noise", choices=("gaussian", "uniform")),
    Key("sensor", "noise_level", "number", "plant output unit", "std (gaussian) or max amplitude (uniform)",
        "with noise", low=0),
    Key("sensor", "seed", "integer", "", "noise seed", default=0, low=0, high=2**63 - 1),
    # simulation
    Key("simulation", "fs", "number", "Hz", "controller sampling rate", "yes", low=0, open_low=True),
    Key("simulation", "reset_coordinates", "string", "", "which discrete state the reset acts on",
        default="tustin", choices=("tustin", "physical")),
    Key("simulation", "delay", "integer", "samples", "computational delay", default=0, low=0, high=1),
    # study
    Key("study", "amplitude", "number", "plant output unit", "reference amplitude A", "yes", low=0,
        open_low=True),
    Key("study", "freqs_hz", "grid", "Hz", "S_sigma frequencies", "yes"),
    Key("study", "tr_k", "numbers", "", "TR safety factors k (rho = 1/(2 k f_c)); 0: standard reset",
        default=[0], low=0),
    Key("study", "tr_fc_hz", "number", "Hz", "design crossover f_c of the TR rule (default: the SIDF crossover of "
        "the loop)", low=0, open_low=True),
    Key("study", "max_steps", "number", "loop-steps", "work budget of each S_sigma batch (default: about four "
        "minutes of the kernel); above it the run is refused with the estimate", low=0, open_low=True),
    # uncertainty (optional section: a Monte Carlo run of each tr_k, clegg.monte_carlo)
    Key("uncertainty", "n", "integer", "samples", "number of Monte Carlo samples", "yes", low=1),
    Key("uncertainty", "seed", "integer", "", "seed of the samples (sample i is drawn from (seed, i) alone)",
        default=0, low=0, high=2**63 - 1),
    Key("uncertainty", "gain", "distribution", "", "factor on the plant (nominal 1)"),
    Key("uncertainty", "mass", "distribution", "", "mass m of a plant 1/(m s^2) or 1/(m s^2 + c s + k) in the "
        "plant's own units (1/b of b/(s^2 + a1 s + a0)); the spring and the damper are kept"),
    Key("uncertainty", "resonance_hz", "distribution", "Hz", "resonance at the nominal mass, sqrt(k/m)/(2 pi): "
        "the spring of 1/(m s^2 + c s + k)"),
    Key("uncertainty", "damping", "distribution", "", "damping ratio at the nominal mass: the damper of "
        "1/(m s^2 + c s + k)"),
    Key("uncertainty", "q", "distribution", "plant output unit", "quantizer step (0: none)"),
    Key("uncertainty", "noise_level", "distribution", "plant output unit", "sensor noise std (gaussian) or max "
        "amplitude (uniform)"),
    Key("uncertainty", "noise_seed", "string", "", "noise seed of each sample: its own, or the sensor's",
        default="per-sample", choices=("per-sample", "fixed")),
    Key("uncertainty", "noise_kind", "string", "", "noise of a sensor without one when noise_level varies "
        "(default gaussian)", choices=("gaussian", "uniform")),
    Key("uncertainty", "spec_freqs_hz", "numbers", "Hz", "spec mask: frequencies (increasing), an upper bound on "
        "S_sigma linear in dB over log f between them", "with spec_max_db", low=0, open_low=True),
    Key("uncertainty", "spec_max_db", "numbers", "dB", "spec mask: the bound at each of spec_freqs_hz",
        "with spec_freqs_hz"),
    Key("uncertainty", "chunk", "integer", "samples", "samples per chunk of work (shipped to a worker, stored "
        "for --resume)", default=8, low=1),
    # synthesis (optional section: clegg design STUDY.toml, clegg.synthesize on the study's plant and sensor)
    Key("synthesis", "fc_hz", "number", "Hz", "requested crossover", "yes", low=0, open_low=True),
    Key("synthesis", "pm_deg", "number", "deg", "requested phase margin", "yes", low=0, open_low=True, high=180),
    Key("synthesis", "freqs_hz", "grid", "Hz", "frequencies of the objective (worst S_sigma over them)", "yes"),
    Key("synthesis", "gamma", "numbers", "", "reset coefficients searched, each < 1", default=[-0.4, 0.0, 0.4],
        low=-1, high=1),
    Key("synthesis", "cglp_share", "numbers", "", "CgLp shares of the phase lead searched", default=[0.2, 0.5, 0.8],
        low=0, high=1),
    Key("synthesis", "wi_factor", "numbers", "", "PI corner factors searched (wi = wc / wi_factor)",
        default=[4.0, 10.0], low=0, open_low=True),
    Key("synthesis", "wf_factor", "numbers", "", "CgLp lead-pole factors searched (wf = wf_factor wc)",
        default=[10.0], low=0, open_low=True),
    Key("synthesis", "tr_k", "numbers", "", "TR safety factors searched (0: none)", default=[0.0, 2.5], low=0),
    Key("synthesis", "sampling", "string", "", "every combination, or a seeded Latin hypercube over the ranges",
        default="grid", choices=("grid", "lhs")),
    Key("synthesis", "n_samples", "integer", "candidates", "Latin hypercube points (sampling = \"lhs\")",
        default=32, low=1),
    Key("synthesis", "seed", "integer", "", "seed of the Latin hypercube", default=0, low=0, high=2**63 - 1),
    Key("synthesis", "gm_min_db", "number", "dB", "smallest binding SIDF gain margin |gm_db|", default=3.0, low=0),
    Key("synthesis", "ms_max", "number", "", "largest peak of |S_DF| (noise amplification bound)", low=1),
    Key("synthesis", "certificate", "string", "", "stability certificate a candidate needs (\"none\": none)",
        default="any", choices=("any", "hbeta", "theta_n", "none")),
    Key("synthesis", "n_simulate", "integer", "candidates", "candidates simulated besides the starting design",
        default=6, low=1),
    Key("synthesis", "refine", "integer", "rounds", "local refinement around the best simulated candidate",
        default=0, low=0, high=1),
    Key("synthesis", "min_improvement_db", "number", "dB", "smallest improvement over the starting design that "
        "counts", default=0.5, low=0),
)

SECTIONS = ("plant", "controller", "sensor", "simulation", "study", "uncertainty", "synthesis")
REQUIRED_SECTIONS = ("plant", "controller", "simulation", "study")
_TOP = ("name",) + SECTIONS


def show_value(v, limit=60):
    """A value as the user wrote it (TOML/JSON spelling), shortened."""
    try:
        s = json.dumps(v, ensure_ascii=False, allow_nan=True)
    except (TypeError, ValueError):
        s = repr(v)
    return s if len(s) <= limit else s[:limit - 3] + "..."


def _nearest(word, options):
    """The option nearest to a misspelt ``word`` (case-insensitive), or None."""
    low = {o.lower(): o for o in options}
    m = difflib.get_close_matches(str(word).lower(), list(low), n=1, cutoff=0.5)
    return low[m[0]] if m else None


def _unknown(where, key, options, what="key"):
    near = _nearest(key, options)
    hint = f"did you mean {near!r}? " if near else ""
    path = f"{where}.{key}" if where else str(key)
    return StudyFileError(f"{path}: unknown {what} ({hint}allowed: {', '.join(options)})")


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _bad(key, v, extra=""):
    return StudyFileError(f"{key.path}: must be {key.allowed()}{extra}, got {show_value(v)}")


def _check_number(key, v):
    if not _is_num(v) or (key.kind == "integer" and not isinstance(v, int)) or not math.isfinite(v):
        raise _bad(key, v)
    if key.low is not None and (v < key.low or (key.open_low and v == key.low)):
        raise _bad(key, v)
    if key.high is not None and v > key.high:
        raise _bad(key, v)
    return v


def check_value(key, v):
    """Check one value against its key; returns the value (a plain Python object)."""
    if key.kind in ("number", "integer"):
        return _check_number(key, v)
    if key.kind == "string":
        if not isinstance(v, str) or (key.choices and v not in key.choices):
            raise _bad(key, v)
        return v
    if key.kind == "numbers":
        if not isinstance(v, list) or not v:
            raise _bad(key, v)
        for x in v:
            try:
                _check_number(key, x)
            except StudyFileError:
                raise _bad(key, v, f" (entry {show_value(x)} is not)") from None
        return v
    if key.kind == "matrix":
        rows = [[v]] if _is_num(v) else v
        if (not isinstance(rows, list) or not rows or not all(isinstance(r, list) and r for r in rows)
                or not all(_is_num(x) and math.isfinite(x) for r in rows for x in r)):
            raise _bad(key, v)
        if len({len(r) for r in rows}) != 1:
            raise _bad(key, v, " with rows of equal length")
        return rows
    if key.kind == "distribution":
        return _check_distribution(key, v)
    if key.kind == "grid":
        ok = (isinstance(v, list) and len(v) == 3 and all(_is_num(x) and math.isfinite(x) for x in v)
              and 0 < v[0] < v[1] and isinstance(v[2], int) and v[2] >= 1)
        if not ok:
            raise _bad(key, v)
        return v
    raise AssertionError(key.kind)  # pragma: no cover - the table uses only the kinds above


def _check_distribution(key, v):
    if not isinstance(v, dict) or v.get("dist") not in DISTRIBUTIONS:
        raise _bad(key, v)
    want = DISTRIBUTIONS[v["dist"]]
    for name in v:
        if name not in (*want, "dist", "relative"):
            raise StudyFileError(f"{key.path}: a {v['dist']} distribution takes {', '.join(want)} (and relative), "
                                 f"got {name!r}")
    for name in want:
        if name not in v:
            raise StudyFileError(f"{key.path}.{name}: missing (a {v['dist']} distribution takes {', '.join(want)})")
        if not _is_num(v[name]) or not math.isfinite(v[name]):
            raise StudyFileError(f"{key.path}.{name}: must be a number, got {show_value(v[name])}")
    if not isinstance(v.get("relative", False), bool):
        raise StudyFileError(f"{key.path}.relative: must be true or false, got {show_value(v['relative'])}")
    from ..scale.uncertainty import Distribution
    try:
        Distribution.from_dict(v, key.path)
    except ValueError as exc:
        raise StudyFileError(f"{key.path}: {str(exc).splitlines()[0]}") from None
    return v


def _keys_of(section, ctype=None):
    return {k.name: k for k in KEYS if k.section == section and (ctype is None or ctype in k.types)}


def _shape(key, m):
    return len(m), len(m[0])


def _require_together(sec, d, names):
    have = [n for n in names if n in d]
    if have and len(have) != len(names):
        missing = [n for n in names if n not in d]
        raise StudyFileError(f"{sec}.{missing[0]}: missing (give {', '.join(names)} together; "
                             f"found {', '.join(have)})")


def _check_plant(d):
    keys = _keys_of("plant")
    if "frf_name" in d and "frf" not in d:
        raise StudyFileError("plant.frf_name: needs plant.frf (the measured data it names)")
    if "frf" in d:
        other = [k for k in ("num", "den", "A", "B", "C") if k in d]
        if other:
            raise StudyFileError(f"plant.frf: give measured data (frf) or a model (num and den, or A, B and C), "
                                 f"not both (got frf and {', '.join(other)})")
        if not d["frf"].strip():
            raise _bad(keys["frf"], d["frf"], " naming a file")
    elif "num" in d or "den" in d:
        if any(k in d for k in ("A", "B", "C")):
            raise StudyFileError("plant: give num and den, or A, B and C, not both")
        _require_together("plant", d, ("num", "den"))
        if all(x == 0 for x in d["den"]):
            raise _bad(keys["den"], d["den"], " with a nonzero entry")
        if len(d["num"]) >= len(d["den"]):
            raise StudyFileError(f"plant.num: the plant must be strictly proper (fewer num than den "
                                 f"coefficients), got num {show_value(d['num'])} and den {show_value(d['den'])}")
    elif any(k in d for k in ("A", "B", "C")):
        _require_together("plant", d, ("A", "B", "C"))
        n, m = _shape(keys["A"], d["A"])
        for name, want in (("A", (n, n)), ("B", (n, 1)), ("C", (1, n))):
            got = _shape(keys[name], d[name])
            if n != m or got != want:
                raise StudyFileError(f"plant.{name}: must have shape {want[0]}x{want[1]} "
                                     f"(plant.A is {n}x{m}), got {got[0]}x{got[1]}")
    else:
        raise StudyFileError("plant: give num and den, or A, B and C (or measured data: frf)")


def _check_sensor(d):
    if "q" in d and ("full_scale" in d or "bits" in d):
        raise StudyFileError("sensor.q: give q, or full_scale and bits, not both")
    _require_together("sensor", d, ("full_scale", "bits"))
    if "mode" in d and not {"q", "full_scale"} & set(d):
        raise StudyFileError("sensor.mode: needs a quantizer (sensor.q, or sensor.full_scale and sensor.bits)")
    for k in ("noise_level", "seed"):
        if k in d and "noise" not in d:
            raise StudyFileError(f"sensor.{k}: needs sensor.noise (\"gaussian\" or \"uniform\")")
    if "noise" in d and "noise_level" not in d:
        raise StudyFileError("sensor.noise_level: missing (required with sensor.noise)")


def _section(d, sec, ctype=None):
    """Check the keys of one section (unknown keys, kinds, ranges); fill defaults. Every problem
    of the section is reported (one ``StudyFileError`` holding them all)."""
    if not isinstance(d, dict):
        raise StudyFileError(f"{sec}: must be a table ([{sec}]), got {show_value(d)}")
    keys = _keys_of(sec, ctype)
    out = {}
    problems = _Problems()
    for name, v in d.items():
        with problems:
            if name not in keys:
                other = [t for t in CONTROLLER_TYPES if name in _keys_of(sec, t)] if sec == "controller" else []
                if other:
                    raise StudyFileError(f"controller.{name}: not a key of type {ctype!r} (it belongs to type "
                                         f"{' / '.join(map(repr, other))}; keys of {ctype!r}: {', '.join(keys)})")
                raise _unknown(sec, name, list(keys))
            out[name] = check_value(keys[name], v)
    missing = [name for name, k in keys.items()
               if name not in d and (k.required == "yes" or (ctype and k.required == ctype))]
    for name, k in keys.items():
        if name not in d and name not in missing and k.default is not None:
            out[name] = k.default
    if missing:  # one line for all of them
        why = f"required for type {ctype!r}" if ctype else "required"
        problems.found.append(StudyFileError(f"{sec}.{missing[0]}: missing ({why})" if len(missing) == 1 else
                                             f"{sec}.{missing[0]}: missing, and {', '.join(missing[1:])} ({why})"))
    problems.raise_any()
    return out


def validate(d):
    """Check a parsed study file; returns it normalised (defaults filled in).

    Every section is checked even after a problem in another, and each check between keys runs
    when the keys it needs are valid: one run reports every problem it can see.

    Raises
    ------
    StudyFileError
        Every problem found, each as ``section.key: what is wrong, got VALUE`` (``problems``).
    """
    if not isinstance(d, dict):
        raise StudyFileError(f"study: the file must hold a table of sections, got {show_value(d)}")
    problems = _Problems()
    for name in d:
        with problems:
            if name not in _TOP:
                raise _unknown("", name, list(_TOP), "section")
    out = {}
    if "name" in d:
        with problems:
            out["name"] = check_value(_keys_of("")["name"], d["name"])
    misspelt = {_nearest(name, _TOP) for name in d if name not in _TOP}  # said above, with "did you mean"
    measured = isinstance(d.get("plant"), dict) and "frf" in d["plant"]
    missing = [sec for sec in REQUIRED_SECTIONS if sec not in d and sec not in misspelt
               and not (measured and sec == "study")]
    simulates = [f"[{sec}]" for sec in ("study", "uncertainty") if sec in d]
    if measured and simulates:
        verb = "simulates" if len(simulates) == 1 else "simulate"
        problems.found.append(StudyFileError(
            f"plant.frf: {' and '.join(simulates)} {verb} the loop, which needs a model of the plant, and plant.frf "
            "is measured data: fit one (clegg.fit_tf) and give it as plant.num and plant.den, or leave out "
            f"{' and '.join(simulates)} for the frequency-domain analyses (margins, theta_N)"))
    if missing:  # one line for all of them
        problems.found.append(StudyFileError(f"{missing[0]}: missing section ([{missing[0]}])" if len(missing) == 1
                                             else f"{missing[0]}: missing section, and "
                                             + ", ".join(f"[{m}]" for m in missing[1:])))
    with problems:
        if "plant" in d:
            plant = _section(d["plant"], "plant")
            _check_plant(plant)
            out["plant"] = plant
    with problems:
        if "controller" in d:
            out["controller"] = _controller(d["controller"])
    with problems:
        out["sensor"] = _sensor(d.get("sensor", {}))
    for sec in ("simulation", "study"):
        with problems:
            if sec in d:
                out[sec] = _section(d[sec], sec)
    if "study" in out:
        ks = out["study"]["tr_k"]
        for i, k in enumerate(ks):
            with problems:
                if k in ks[:i]:
                    raise StudyFileError(f"study.tr_k: {show_value(k)} is given twice (each k once), "
                                         f"got {show_value(ks)}")
    if "study" in out and "simulation" in out:
        fr, fs = out["study"]["freqs_hz"], out["simulation"]["fs"]
        with problems:
            if fr[1] >= fs / 2:
                raise StudyFileError(f"study.freqs_hz: stop must be below fs/2 = {fs / 2:g} Hz "
                                     f"(simulation.fs = {fs:g}), got {show_value(fr)}")
        with problems:
            if out["study"].get("tr_fc_hz", 0) >= fs / 2:
                raise StudyFileError(f"study.tr_fc_hz: the design crossover must be below fs/2 = {fs / 2:g} Hz "
                                     f"(simulation.fs = {fs:g}), got {show_value(out['study']['tr_fc_hz'])}")
    if "study" in out and "controller" in out:
        law = out["controller"].get("reset_law", "zero_crossing")
        with problems:
            if law != "zero_crossing" and any(out["study"]["tr_k"]) and "tr_fc_hz" not in out["study"]:
                raise StudyFileError(f"study.tr_fc_hz: missing (required with controller.reset_law = \"{law}\" and a "
                                     "nonzero tr_k: its default, the loop's SIDF crossover, assumes the zero-crossing "
                                     "law)")
    if "uncertainty" in d:
        with problems:
            out["uncertainty"] = _uncertainty(d["uncertainty"], out.get("sensor", d.get("sensor", {})))
    if "synthesis" in d:
        with problems:
            out["synthesis"] = _section(d["synthesis"], "synthesis")
            fs = out.get("simulation", {}).get("fs")
            if fs is not None and out["synthesis"]["freqs_hz"][1] >= fs / 2:
                raise StudyFileError(f"synthesis.freqs_hz: stop must be below fs/2 = {fs / 2:g} Hz "
                                     f"(simulation.fs = {fs:g}), got {show_value(out['synthesis']['freqs_hz'])}")
    problems.raise_any()
    return out


def _controller(c):
    ctype = c.get("type", "cglp_pid") if isinstance(c, dict) else None
    if isinstance(c, dict):
        check_value(_keys_of("controller")["type"], ctype)
    out = _section(c, "controller", ctype)
    problems = _Problems()
    with problems:
        if ctype == "design" and "pm_deg" not in out and not {"a", "wr"} <= set(out):
            raise StudyFileError("controller.pm_deg: missing (required unless both a and wr are given)")
    with problems:
        _require_together("controller", out, ("shaping_num", "shaping_den"))
    for a, b in (("wf", "wf_factor"), ("a", "cglp_share"), ("wr", "cglp_share")):
        with problems:
            if ctype == "design" and a in c and b in c:
                what = "the CgLp lead pole wf" if a == "wf" else "the split of the lead between D and the CgLp"
                raise StudyFileError(f"controller.{b}: controller.{a} and controller.{b} both set {what}; give one "
                                     f"of them (got {a} = {show_value(c[a])}, {b} = {show_value(c[b])})")
    with problems:
        law = out.get("reset_law", "zero_crossing")
        if law == "zero_crossing" and "reset_delta" in out:
            raise StudyFileError("controller.reset_delta: the zero-crossing law has no parameter (give reset_law = "
                                 "\"band\", \"hysteresis\" or \"sector\" with it), got "
                                 f"{show_value(out['reset_delta'])}")
        if law in ("band", "hysteresis") and "reset_delta" not in out:
            raise StudyFileError(f"controller.reset_delta: missing (required with reset_law = \"{law}\": the "
                                 "half-width of the band / the arming level, in R's input unit)")
    with problems:
        if "shaping_den" in out and all(x == 0 for x in out["shaping_den"]):
            raise _bad(_keys_of("controller")["shaping_den"], out["shaping_den"], " with a nonzero entry")
    problems.raise_any()
    return out


def _sensor(d):
    out = _section(d, "sensor")
    _check_sensor(d)  # on the keys the user wrote, not the defaults
    if "mode" in out and not {"q", "full_scale"} & set(out):
        out.pop("mode")  # the mode's default belongs to a quantizer (validate stays idempotent)
    if "noise" not in out:
        out.pop("seed", None)  # the seed's default belongs to a noise (validate stays idempotent)
    return out


def _uncertainty(d, sensor):
    u = _section(d, "uncertainty")
    _require_together("uncertainty", u, ("spec_freqs_hz", "spec_max_db"))
    if "noise_kind" in u and isinstance(sensor, dict) and "noise" in sensor:
        raise StudyFileError(f"uncertainty.noise_kind: sensor.noise = {show_value(sensor['noise'])} and "
                             f"uncertainty.noise_kind = {show_value(u['noise_kind'])} both set the kind of the noise; "
                             "noise_kind is for a sensor without noise: give one of them")
    if "spec_freqs_hz" in u:
        sf, sm = u["spec_freqs_hz"], u["spec_max_db"]
        if len(sf) != len(sm):
            raise StudyFileError(f"uncertainty.spec_max_db: one bound per frequency of spec_freqs_hz "
                                 f"({len(sf)}), got {len(sm)}")
        if any(b <= a for a, b in zip(sf, sf[1:])):
            raise StudyFileError(f"uncertainty.spec_freqs_hz: must be increasing, got {show_value(sf)}")
    return u


def _read_text(p):
    if p.is_dir():
        raise StudyFileError(f"{p}: is a folder, not a study file")
    if not p.exists():
        raise StudyFileError(f"{p}: no such study file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise StudyFileError(f"{p}: cannot read the study file ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8-sig")  # a byte-order mark is not part of the text
    except UnicodeDecodeError as exc:
        raise StudyFileError(f"{p}: not a text study file (not UTF-8: byte 0x{raw[exc.start]:02x} at "
                             f"offset {exc.start})") from None


def load(path):
    """Read a study file (TOML or JSON, or a run's ``settings.json``) and validate it.

    Returns
    -------
    dict
        The normalised study (``validate``).
    """
    p = Path(path)
    text = _read_text(p)
    if "\x00" in text:
        raise StudyFileError(f"{p}: not a text study file (it holds NUL bytes)")
    try:
        d = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, RecursionError) as exc:
        kind = "JSON" if p.suffix == ".json" else "TOML"
        raise StudyFileError(f"{p}: not valid {kind}: {str(exc).splitlines()[0] if str(exc) else 'too deep'}") \
            from None
    if isinstance(d, dict) and "study_file" in d:  # a run's settings.json
        d = d["study_file"]
    out = validate(d)
    frf = out.get("plant", {}).get("frf")
    if frf is not None and not Path(frf).is_absolute():
        out["plant"]["frf"] = str(p.parent / frf)   # from the study file's folder
    return out


def reference_table():
    """The study-file reference as a Markdown table (one row per key)."""
    lines = ["| key | type | unit | allowed | default | required | meaning |",
             "|---|---|---|---|---|---|---|"]
    for k in KEYS:
        scope = "" if k.section != "controller" or k.types == ALL else f" (type {', '.join(k.types)})"
        req = {"": "", "yes": "yes"}.get(k.required, k.required)
        if k.required in CONTROLLER_TYPES:
            req = f"for {k.required}"
        default = "" if k.default is None else show_value(k.default)
        lines.append(f"| `{k.path}` | {k.kind} | {k.unit} | {k.allowed().replace('|', '/')} | {default} | "
                     f"{req} | {k.doc}{scope} |")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    print(reference_table())
