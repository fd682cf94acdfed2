"""Measured frequency responses from files: ``load_frf`` reads what a dynamic signal analyser or
a chirp identification writes (CSV, MATLAB ``.mat``, numpy ``.npz``) into a
``control.FrequencyResponseData``.

Nothing is guessed: the columns (CSV) or variables (``.mat``/``.npz``) must name their units,

* frequency: ``freq_hz`` (Hz) or ``omega_rad_s`` (rad/s);
* response: ``re`` and ``im``; or a magnitude ``mag`` (absolute) or ``mag_db`` (dB, 20 log10)
  with a phase ``phase_deg`` or ``phase_rad``; or (``.mat``/``.npz`` only) a complex ``frf``.

Column names are case-insensitive and may carry their unit in brackets: ``frequency [Hz]``,
``magnitude [dB]``, ``phase [deg]``, ``real``, ``imag`` are accepted spellings. A malformed file
is a ``ValueError`` naming the line (CSV) or the variable.
"""
from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

#: Accepted spellings (normalised: lower case, ``[unit]`` -> ``_unit``, spaces -> ``_``) of each
#: quantity, with the factor or conversion that its unit needs.
FREQUENCY = {"freq_hz": 2 * math.pi, "frequency_hz": 2 * math.pi, "f_hz": 2 * math.pi,
             "omega_rad_s": 1.0, "omega_rad/s": 1.0, "w_rad_s": 1.0, "w_rad/s": 1.0,
             "frequency_rad_s": 1.0, "frequency_rad/s": 1.0}
REAL = ("re", "real")
IMAG = ("im", "imag", "imaginary")
MAGNITUDE = {"mag": "abs", "magnitude": "abs", "mag_abs": "abs", "magnitude_abs": "abs",
             "mag_db": "db", "magnitude_db": "db"}
PHASE = {"phase_deg": "deg", "phase_degrees": "deg", "phase_rad": "rad", "phase_radians": "rad"}
COMPLEX = ("frf", "response", "h")
_EXAMPLE = "e.g. 'freq_hz, mag_db, phase_deg' or 'freq_hz, re, im'"


def _normal(name):
    s = str(name).strip().lower()
    s = re.sub(r"\s*\[\s*([^\]]*?)\s*\]\s*", r"_\1", s)
    return re.sub(r"\s+", "_", s)


def _columns(names, where, what="column"):
    """``{quantity: original name}`` of the columns (or variables: ``what``), or a ValueError
    naming what is wrong."""
    norm = {_normal(n): str(n).strip() for n in names}
    unknown = [n for k, n in norm.items()
               if k not in FREQUENCY and k not in REAL + IMAG + COMPLEX and k not in MAGNITUDE and k not in PHASE]
    if unknown:
        raise ValueError(f"{where}: unknown {what} {unknown[0]!r} (allowed: a frequency freq_hz or omega_rad_s, then "
                         f"re and im, or mag or mag_db with phase_deg or phase_rad; {_EXAMPLE})")
    found = {}
    for kind, table in (("frequency", FREQUENCY), ("real", REAL), ("imag", IMAG), ("magnitude", MAGNITUDE),
                        ("phase", PHASE), ("complex", COMPLEX)):
        hits = [k for k in norm if k in table]
        if len(hits) > 1:
            raise ValueError(f"{where}: two {kind} {what}s, {norm[hits[0]]!r} and {norm[hits[1]]!r}: give one")
        if hits:
            found[kind] = hits[0]
    if "frequency" not in found:
        raise ValueError(f"{where}: no frequency {what} (freq_hz in Hz or omega_rad_s in rad/s; {_EXAMPLE})")
    forms = [bool({"real", "imag"} & set(found)), bool({"magnitude", "phase"} & set(found)), "complex" in found]
    if sum(forms) != 1:
        raise ValueError(f"{where}: give the response one way: re and im, or a magnitude with a phase"
                         f"{', or a complex frf' if 'complex' in found else ''} ({_EXAMPLE})")
    for a, b in (("real", "imag"), ("magnitude", "phase")):
        if (a in found) != (b in found):
            have, want = (a, b) if a in found else (b, a)
            raise ValueError(f"{where}: a {have} column needs {'an' if want[0] in 'aeiou' else 'a'} {want} column "
                             f"({_EXAMPLE})")
    return found


def _response(get, found):
    """The complex response from the columns ``found`` (``get(key)`` returns the array)."""
    if "real" in found:
        return get(found["real"]) + 1j * get(found["imag"])
    if "complex" in found:
        return np.asarray(get(found["complex"]), complex)
    mag = get(found["magnitude"])
    if MAGNITUDE[found["magnitude"]] == "db":
        mag = 10.0 ** (mag / 20.0)
    ph = get(found["phase"])
    if PHASE[found["phase"]] == "deg":
        ph = np.deg2rad(ph)
    return mag * np.exp(1j * ph)


def _check(omega, resp, where, line_of=None):
    """Finite, positive, strictly increasing frequencies; finite responses; a nonnegative
    magnitude. ``line_of(i)`` names row ``i`` (CSV lines)."""
    def at(i):
        return line_of(i) if line_of else f"{where}: entry {i}"
    if omega.size < 2:
        raise ValueError(f"{where}: needs at least 2 frequencies, got {omega.size}")
    for i in range(omega.size):
        if not (math.isfinite(omega[i]) and omega[i] > 0):
            raise ValueError(f"{at(i)}: the frequency must be a finite number > 0, got {omega[i]:g}")
        if i and omega[i] <= omega[i - 1]:
            raise ValueError(f"{at(i)}: frequencies must increase (one row per frequency), got "
                             f"{omega[i] / (2 * math.pi):g} Hz after {omega[i - 1] / (2 * math.pi):g} Hz")
        if not np.isfinite(resp[i]):
            raise ValueError(f"{at(i)}: the response must be finite, got {resp[i]}")


def _is_number(x):
    try:
        float(x)
    except ValueError:
        return False
    return True


def _read_csv(p):
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a text CSV file (not UTF-8 at byte {exc.start})") from None
    rows = [(n, r) for n, r in enumerate(csv.reader(text.splitlines()), start=1)
            if r and not (len(r) == 1 and not r[0].strip()) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{p}: no data (an empty file, or only comments)")
    n0, header = rows[0]
    if all(_is_number(x) for x in header):
        raise ValueError(f"{p}, line {n0}: a header naming the columns and their units is needed ({_EXAMPLE}); "
                         f"got the numbers {', '.join(h.strip() for h in header)}")
    found = _columns(header, f"{p}, line {n0}")
    index = {_normal(h): j for j, h in enumerate(header)}
    data, lines = [], []
    for n, r in rows[1:]:
        if len(r) != len(header):
            raise ValueError(f"{p}, line {n}: {len(r)} fields, the header has {len(header)}")
        vals = []
        for j, x in enumerate(r):
            try:
                vals.append(float(x))
            except ValueError:
                raise ValueError(f"{p}, line {n}: {header[j].strip()!r} must be a number, got {x.strip()!r}") from None
        data.append(vals)
        lines.append(n)
    if not data:
        raise ValueError(f"{p}: a header and no data rows")
    a = np.array(data)

    def get(key):
        return a[:, index[key]]
    omega = get(found["frequency"]) * FREQUENCY[found["frequency"]]
    return omega, _response(get, found), (lambda i: f"{p}, line {lines[i]}")


def _read_arrays(p, variables):
    where = str(p)
    names = [k for k in variables if not k.startswith("__")]
    found = _columns(names, where, "variable")

    def get(key):
        v = np.asarray(variables[key])
        if v.dtype == object or v.size == 0 or (v.ndim > 1 and sorted(v.shape)[:-1] != [1] * (v.ndim - 1)):
            raise ValueError(f"{where}: variable {key!r} must be a vector of numbers, got shape {v.shape} "
                             f"of {v.dtype}")
        v = v.ravel()
        if key not in COMPLEX and np.iscomplexobj(v):
            raise ValueError(f"{where}: variable {key!r} must be real, got complex values")
        return v if key in COMPLEX else v.astype(float)
    omega = get(found["frequency"]) * FREQUENCY[found["frequency"]]
    resp = _response(get, found)
    if resp.shape != omega.shape:
        raise ValueError(f"{where}: the response has {resp.size} values and the frequency {omega.size}: one per "
                         "frequency")
    return omega, resp, None


def load_frf(path, *, name=None):
    """A measured frequency response from a file, as a ``control.FrequencyResponseData``.

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.csv`` file (a header row naming the columns with their units, then one row per
        frequency; lines starting with ``#`` are comments), a MATLAB ``.mat`` file or a numpy
        ``.npz`` file (variables named like the CSV columns, or ``freq_hz`` and a complex
        ``frf``). Frequencies in Hz (``freq_hz``) or rad/s (``omega_rad_s``), strictly
        increasing; the response as ``re``/``im``, or ``mag`` (absolute) / ``mag_db`` (dB) with
        ``phase_deg`` / ``phase_rad``.
    name : str, optional
        Name of the system (default: the file's stem), shown by python-control's plots.

    Returns
    -------
    control.FrequencyResponseData
        The response at the file's frequencies (``omega`` in rad/s, as python-control keeps it):
        a plant for the frequency-domain analyses (``loop_margins``, ``theta_n_test``,
        ``closed_loop_hosidf``, ``design_cglp_pid``, a ``Loop`` for them), which interpolate
        between the samples and state their accuracy (``docs/notes/measured-plants.md``).

    Raises
    ------
    ValueError
        A missing or unknown column or variable, a row that is not numbers (naming its line), a
        frequency that is not positive or not increasing, a non-finite response.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib, clegg
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "stage.csv"
    >>> _ = p.write_text("freq_hz, mag_db, phase_deg\\n10, 0.0, -90\\n100, -20.0, -135\\n")
    >>> frd = clegg.load_frf(p)
    >>> np.round(frd.omega / (2 * np.pi), 6).tolist(), round(float(abs(frd.eval(2 * np.pi * 100))), 6)
    ([10.0, 100.0], 0.1)
    """
    import control
    if not isinstance(path, (str, Path)):
        raise TypeError(f"path must be a str or pathlib.Path, got {type(path).__name__}")
    if name is not None and not isinstance(name, str):
        raise TypeError(f"name must be a str, got {type(name).__name__}")
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"path: no such file {str(p)!r}" if not p.exists() else f"path: {str(p)!r} is not a file")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        omega, resp, line_of = _read_csv(p)
    elif suffix == ".mat":
        from scipy.io import loadmat
        try:
            variables = loadmat(p, squeeze_me=True)
        except Exception as exc:  # noqa: BLE001 -- scipy raises several kinds for a file that is not .mat
            raise ValueError(f"{p}: not a MATLAB .mat file scipy can read ({type(exc).__name__}: {exc})") from None
        omega, resp, line_of = _read_arrays(p, variables)
    elif suffix == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                variables = {k: z[k] for k in z.files}
        except Exception as exc:  # noqa: BLE001 -- numpy raises several kinds for a file that is not .npz
            raise ValueError(f"{p}: not a numpy .npz file ({type(exc).__name__}: {exc})") from None
        omega, resp, line_of = _read_arrays(p, variables)
    else:
        raise ValueError(f"path: {str(p)!r} has the suffix {p.suffix!r}; allowed: .csv, .mat, .npz")
    _check(omega, resp, str(p), line_of)
    return control.FrequencyResponseData(resp, omega, name=name or p.stem)


__all__ = ["load_frf"]
