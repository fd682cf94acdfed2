"""What every result type can do: ``to_dict()``, ``save(path)`` / ``load(path)``, and for tabular
results ``to_pandas()``.

A result type is a (frozen) dataclass that inherits ``Result`` (or ``TableResult``). ``save``
writes every field, nested results, controllers and linear blocks included, in one of two
formats chosen by the file's suffix:

- ``.npz`` (the default; ``.npz`` is added to any other name): the arrays as NumPy arrays, the
  rest as JSON beside them;
- ``.json``: everything as JSON (arrays as ``{"__ndarray__": ...}`` with their dtype and shape).

Both are exact: ``load`` gives back the same numbers bit for bit (floats are written with
``repr``, NaN and infinities included), the same dtypes and shapes, tuples as tuples. The file
names the type it holds by its class name, never its module (``saved_types``), so a type moved to
another module still loads; ``load`` only rebuilds dataclasses of the ``clegg`` package and refuses
a file holding another type. Files are written atomically (``clegg.fileio.atomic_path``).
"""
from __future__ import annotations

import dataclasses
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from .fileio import atomic_path, atomic_write

FORMAT = "clegg-result"
#: Version of the file layout; ``load`` reads this version only. Types are named by class name
#: (``"LoopMargins"``), never by module path, so moving a module keeps every saved file readable.
FORMAT_VERSION = 2
_META = "__clegg_result__"


class ResultFileError(ValueError):
    """A file that ``load`` cannot read as the result type asked for: names the path and why."""


# ----------------------------------------------------------------------------- encoding
def saved_types():
    """The registry of the types a result file may hold: ``{class name: set of classes}`` of
    every dataclass of the ``clegg`` package in a loaded module.

    A file names each type by its class name only (never its module), so moving a type to
    another module keeps every saved file readable; two clegg dataclasses with one name would be
    ambiguous, and ``save`` refuses them (``tests/test_results.py`` checks there are none).
    A name not among the loaded modules' types is looked up again after the modules of the public
    API are loaded (``import clegg`` loads them on first use only): ``_load_public_modules``.
    """
    import sys
    registry = {}
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "clegg" or name.startswith("clegg.")):
            continue
        for obj in list(vars(module).values()):
            if (isinstance(obj, type) and dataclasses.is_dataclass(obj)
                    and str(getattr(obj, "__module__", "")).split(".")[0] == "clegg"):
                registry.setdefault(obj.__qualname__, set()).add(obj)
    return registry


def _type_name(cls):
    """The name a file holds for ``cls``: its class name, which must name it alone."""
    found = saved_types().get(cls.__qualname__, set())
    if found != {cls}:
        why = "not a clegg type" if not found or cls not in found else "two clegg types have that name"
        raise TypeError(f"cannot save a {cls.__qualname__} ({why})")
    return cls.__qualname__


def _load_public_modules():
    """Import every module of clegg's public API (``clegg._EXPORTS``), whose types a result file
    may hold: a file read in a new process may hold a type (a ``ResetController``, a
    ``Sensor``) whose module nothing has imported yet."""
    import importlib
    import sys
    package = sys.modules[__package__]     # loaded already: this module is part of it
    for module in package._EXPORTS:
        importlib.import_module(f"{__package__}.{module}")


def _resolve(name, path):
    """The class a file's type name stands for."""
    found = saved_types().get(str(name), set())
    if not found:
        _load_public_modules()
        found = saved_types().get(str(name), set())
    if len(found) != 1:
        raise ResultFileError(f"{path}: holds {str(name)!r}, which is not a clegg result type")
    return next(iter(found))


class _Encoder:
    """Turns a result into JSON-able data; arrays go to ``arrays`` (npz) or inline (json)."""

    def __init__(self, inline):
        self.inline = inline
        self.arrays = {}

    def __call__(self, v):
        import control
        if v is None or isinstance(v, (bool, str)):
            return v
        if isinstance(v, np.generic):              # a NumPy scalar comes back as one, same dtype
            return {"__scalar__": self._array(np.asarray(v))}
        if isinstance(v, (int, float)):
            return v
        if isinstance(v, complex):
            return {"__complex__": [v.real, v.imag]}
        if isinstance(v, np.ndarray):
            return self._array(v)
        if isinstance(v, tuple):
            return {"__tuple__": [self(x) for x in v]}
        if isinstance(v, list):
            return [self(x) for x in v]
        if isinstance(v, dict):
            if all(isinstance(k, str) for k in v):
                return {"__dict__": {k: self(x) for k, x in v.items()}}
            return {"__items__": [[self(k), self(x)] for k, x in v.items()]}
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {"__dataclass__": _type_name(type(v)),
                    "fields": {f.name: self(getattr(v, f.name)) for f in dataclasses.fields(v)}}
        if isinstance(v, control.TransferFunction) and v.issiso():
            return {"__tf__": [self(np.asarray(v.num[0][0], float)), self(np.asarray(v.den[0][0], float))]}
        raise TypeError(f"cannot save a {type(v).__name__} ({v!r:.60})")

    def _array(self, a):
        if a.dtype == object:
            raise TypeError(f"cannot save an object array (shape {a.shape})")
        if not self.inline:
            key = f"a{len(self.arrays)}"
            self.arrays[key] = a
            return {"__ndarray__": key}
        data = a.ravel()
        if a.dtype.kind == "c":
            data = np.column_stack([data.real, data.imag])
        return {"__ndarray__": {"dtype": a.dtype.str, "shape": list(a.shape), "data": data.tolist()}}


def _decode(v, arrays, path):
    if isinstance(v, list):
        return [_decode(x, arrays, path) for x in v]
    if not isinstance(v, dict):
        return v
    if "__dataclass__" in v:
        cls = _resolve(v["__dataclass__"], path)
        return _build(cls, {k: _decode(x, arrays, path) for k, x in v["fields"].items()}, path)
    (tag, body), = v.items()
    if tag == "__ndarray__":
        if isinstance(body, str):
            return arrays[body]
        dt = np.dtype(body["dtype"])
        if dt.kind != "c":
            return np.asarray(body["data"], dtype=dt).reshape(body["shape"])
        pairs = np.asarray(body["data"], dtype=float).reshape(-1, 2)
        out = np.empty(len(pairs), dt)
        out.real, out.imag = pairs[:, 0], pairs[:, 1]      # exact, signed zeros included
        return out.reshape(body["shape"])
    if tag == "__scalar__":
        return _decode(body, arrays, path)[()]
    if tag == "__complex__":
        return complex(*body)
    if tag == "__tuple__":
        return tuple(_decode(x, arrays, path) for x in body)
    if tag == "__dict__":
        return {k: _decode(x, arrays, path) for k, x in body.items()}
    if tag == "__items__":
        return {_decode(k, arrays, path): _decode(x, arrays, path) for k, x in body}
    if tag == "__tf__":
        import control
        num, den = (_decode(x, arrays, path) for x in body)
        return control.tf(num, den)
    raise ResultFileError(f"{path}: unknown entry {tag!r}")


def _build(cls, fields, path):
    """An instance of ``cls`` with exactly these field values (its ``__post_init__``, which only
    normalises, runs again; a constructor with other arguments is bypassed). ``save`` writes
    every field: a file without one is refused."""
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = set(fields) - set(known)
    if unknown:
        raise ResultFileError(f"{path}: {cls.__name__} has no field(s) {sorted(unknown)}")
    obj = object.__new__(cls)
    for name in known:
        if name not in fields:
            raise ResultFileError(f"{path}: {cls.__name__} field {name!r} is missing")
        object.__setattr__(obj, name, fields[name])
    if hasattr(obj, "__post_init__"):
        obj.__post_init__()
    return obj


def plain(v):
    """``v`` as plain data for JSON: arrays as lists (complex values as ``{"re", "im"}``), tuples
    as lists, results and other dataclasses as their ``to_dict()`` (or their fields)."""
    import control
    if isinstance(v, np.ndarray):
        if v.dtype.kind == "c":
            return {"re": v.real.tolist(), "im": v.imag.tolist()}
        return v.tolist()
    if isinstance(v, (complex, np.complexfloating)):
        return {"re": float(v.real), "im": float(v.imag)}
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, dict):
        return {(k if isinstance(k, str) else str(k)): plain(x) for k, x in v.items()}
    if hasattr(v, "to_dict"):
        return v.to_dict()
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, control.TransferFunction) and v.issiso():
        return {"num": np.asarray(v.num[0][0], float).tolist(), "den": np.asarray(v.den[0][0], float).tolist()}
    return v


def _path(path):
    """``path`` as a ``Path`` (a str or ``os.PathLike``; anything else is refused)."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a path (str or pathlib.Path), got {path!r} ({type(path).__name__})")
    return Path(path)


def _check_writable(path):
    """Refuse, naming ``path``, a target that is a folder or whose folder does not exist."""
    if path.is_dir():
        raise ResultFileError(f"{path}: cannot write (it is a folder)")
    if not path.parent.is_dir():
        raise ResultFileError(f"{path}: cannot write (no folder {str(path.parent)!r})")


def _npz_path(path):
    path = Path(path)
    return path if path.suffix.lower() == ".npz" else path.with_name(path.name + ".npz")


# ----------------------------------------------------------------------------- summaries
#: ``repr`` of a result is at most this many characters (a summary, never the arrays).
REPR_MAX_CHARS = 2000
_LINE = 96


def _short(value):
    """A short text for one headline value (numbers to 4 significant digits), or None to leave it out."""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.4g}"
    if isinstance(value, (complex, np.complexfloating)):
        return f"{complex(value):.4g}"
    if isinstance(value, str):
        return repr(value if len(value) <= 60 else value[:57] + "...")
    if value is None:
        return "None"
    if isinstance(value, tuple) and len(value) <= 4 and all(isinstance(v, (int, float, np.number, str, tuple))
                                                            for v in value):
        parts = [_short(v) for v in value]
        return None if None in parts else "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"
    if isinstance(value, dict) and len(value) <= 12 and all(isinstance(v, (int, float, np.number, str, type(None)))
                                                            for v in value.values()):
        return "{" + ", ".join(f"{k}: {_short(v)}" for k, v in value.items()) + "}"
    return None


def _described(value):
    """How a non-headline value is shown: an array as its shape, another object as its type."""
    if isinstance(value, np.ndarray):
        dt = "" if value.dtype == np.float64 else f" {value.dtype}"
        return f"{value.shape}{dt}"
    if isinstance(value, (list, tuple, dict)):
        return f"{type(value).__name__} of {len(value)}"
    return type(value).__name__


def _wrap(items, indent="  "):
    lines, cur = [], indent
    for it in items:
        if cur.strip() and len(cur) + len(it) + 2 > _LINE:
            lines.append(cur.rstrip(", "))
            cur = indent
        cur += it + ", "
    if cur.strip():
        lines.append(cur.rstrip(", "))
    return lines


def frequency_span(freqs, unit="Hz"):
    """``"N frequencies, a .. b Hz"`` of a frequency array (the size line of a summary)."""
    f = np.asarray(freqs, float).ravel()
    if f.size == 0:
        return "no frequencies"
    return f"{f.size} frequenc{'y' if f.size == 1 else 'ies'}, {f.min():.4g} .. {f.max():.4g} {unit}"


def summary_text(obj, size="", headline=None, lines=()):
    """A result's short summary: ``Type (size)``, the headline numbers, then the other fields by
    shape or type; never an array's values, at most ``REPR_MAX_CHARS`` characters.

    Parameters
    ----------
    obj : dataclass instance
    size : str
        What it holds, e.g. ``"400 frequencies, 0.1 .. 1e4 Hz"``.
    headline : sequence of str, optional
        Attribute names (fields or properties) shown with their values first; default every
        field with a short value.
    lines : sequence of str
        Extra lines (e.g. a verdict and its reason), shown after the title.
    """
    title = type(obj).__name__ + (f" ({size})" if size else "")
    fields = [f.name for f in dataclasses.fields(obj) if f.repr] if dataclasses.is_dataclass(obj) else []
    names = list(headline) if headline is not None else [n for n in fields if _short(getattr(obj, n)) is not None]
    shown = []
    for n in names:
        try:
            text = _short(getattr(obj, n))
        except (ValueError, TypeError, AttributeError, KeyError):
            continue
        if text is not None:
            shown.append(f"{n}={text}")
    rest = [f"{n}: {_described(getattr(obj, n))}" for n in fields
            if n not in names and _short(getattr(obj, n)) is None and getattr(obj, n) is not None]
    out = [title, *[f"  {ln}" for ln in lines], *_wrap(shown)]
    if rest:
        out += _wrap(rest, "  ")
    text = "\n".join(out)
    if len(text) > REPR_MAX_CHARS:
        text = text[:REPR_MAX_CHARS - 4] + " ..."
    return text


def ambiguous_truth(obj, use):
    """Raise the ``TypeError`` of ``bool()`` on a result whose verdict has more than two values
    (``"certified"``, ``"not certified"``, ``"undecided"``): ``if result:`` would read an undecided
    or a failed test as a pass. ``use`` names what to test instead."""
    raise TypeError(f"the truth value of a {type(obj).__name__} is ambiguous (its verdict is "
                    f"{getattr(obj, 'verdict', '?')!r}, one of three values): use {use}")


def html_table(rows, title, max_rows=12):
    """A small HTML table of ``rows`` (list of dicts) under ``title``: the first and last rows when
    there are more than ``max_rows`` (like pandas), numbers to 4 significant digits."""
    import html
    cols = list(dict.fromkeys(k for r in rows for k in r))

    def cell(v):
        s = _short(v)
        return html.escape(s.strip("'") if s is not None else _described(v))

    n = len(rows)
    keep = list(range(n)) if n <= max_rows else [*range(max_rows // 2), None, *range(n - max_rows // 2, n)]
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = []
    for i in keep:
        if i is None:
            body.append("<tr>" + "".join("<td>...</td>" for _ in cols) + "</tr>")
        else:
            body.append("<tr>" + "".join(f"<td>{cell(rows[i].get(c, ''))}</td>" for c in cols) + "</tr>")
    return (f"<div><pre>{html.escape(title)}</pre><table border=\"1\"><thead><tr>{head}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table><p>{n} rows x {len(cols)} columns</p></div>")


# ----------------------------------------------------------------------------- the mixins
class Result:
    """Mixin of the result types: ``to_dict()``, ``save(path)``, ``load(path)``.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> m = clegg.loop_margins(systems.stage_plant(), systems.stage_controller())
    >>> path = m.save("margins")                          # margins.npz
    >>> back = clegg.LoopMargins.load(path)
    >>> back.pm_deg == m.pm_deg and bool((back.L == m.L).all())
    True
    """

    __slots__ = ()
    #: Attribute names the summary (``repr``) shows with their values; None: every short field.
    _headline = None

    def __init_subclass__(cls, **kwargs):
        # The summary ``repr`` unless the type writes its own: ``@dataclass`` keeps a ``__repr__``
        # found in the class itself, so the generated one (every array in full) is not used.
        super().__init_subclass__(**kwargs)
        if "__repr__" not in cls.__dict__:
            cls.__repr__ = cls.__repr__

    def __repr__(self):
        return summary_text(self, self._summary_size(), self._headline, self._summary_lines())

    def _summary_size(self):
        """What the result holds, for the first line of its summary."""
        for name, unit in (("freqs_hz", "Hz"), ("omega", "rad/s")):
            if isinstance(getattr(self, name, None), np.ndarray):
                return frequency_span(getattr(self, name), unit)
        t = getattr(self, "t", None)
        if isinstance(t, np.ndarray) and t.size:
            return f"{t.size} samples, t = {t[0]:.4g} .. {t[-1]:.4g} s"
        return ""

    def _summary_lines(self):
        """Extra summary lines (e.g. a verdict and its reason)."""
        return ()

    def to_dict(self):
        """Every field as plain data (arrays as lists, complex values as ``{"re", "im"}``).

        Returns
        -------
        dict
        """
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def save(self, path):
        """Write the result to ``path``, exactly (see ``clegg.results``), atomically.

        Parameters
        ----------
        path : str or Path
            ``*.json`` for a JSON file; any other name is an ``.npz`` file (``.npz`` is added to a
            name that does not end in it).

        Returns
        -------
        Path
            The file written.
        """
        path = _path(path)
        inline = path.suffix.lower() == ".json"
        enc = _Encoder(inline)
        head = {"format": FORMAT, "version": FORMAT_VERSION, "type": _type_name(type(self)),
                "fields": enc(self)["fields"]}
        text = json.dumps(head, allow_nan=True)
        if not inline:
            path = _npz_path(path)
        _check_writable(path)
        try:
            if inline:
                return atomic_write(path, text + "\n")
            with atomic_path(path) as tmp, open(tmp, "wb") as fh:
                np.savez(fh, **enc.arrays, **{_META: np.array(text)})
        except OSError as exc:
            raise ResultFileError(f"{path}: cannot write ({exc.strerror or exc})") from None
        return path

    @classmethod
    def load(cls, path):
        """Read a result written by ``save``: the same numbers, bit for bit.

        Parameters
        ----------
        path : str or Path
            A file written by ``save`` of this type (``.npz`` or ``.json``).

        Returns
        -------
        Result
            An instance of this type.

        Raises
        ------
        ResultFileError
            When the file is not a saved clegg result, or holds another type.
        """
        path = _path(path)
        if not path.exists() and path.suffix != ".npz" and _npz_path(path).exists():
            path = _npz_path(path)
        head, arrays = _read(path)
        if head is None:
            raise ResultFileError(f"{path}: not a clegg result file")
        version = head.get("version", 0)
        if head.get("format") != FORMAT or not isinstance(version, int) or version != FORMAT_VERSION:
            raise ResultFileError(f"{path}: not a clegg result file of version {FORMAT_VERSION}")
        if not isinstance(head.get("type"), str) or not isinstance(head.get("fields"), dict):
            raise ResultFileError(f"{path}: damaged clegg result file (no 'type' or 'fields' entry)")
        held = _resolve(head["type"], path)
        if not issubclass(held, cls):
            raise ResultFileError(f"{path}: holds a {held.__name__}, not a {cls.__name__}")
        try:
            return _build(held, {k: _decode(x, arrays, path) for k, x in head["fields"].items()}, path)
        except ResultFileError:
            raise
        except (KeyError, ValueError, TypeError, AttributeError, IndexError) as exc:
            raise ResultFileError(f"{path}: damaged {held.__name__} file ({type(exc).__name__}: "
                                  f"{str(exc).splitlines()[0] if str(exc) else 'unreadable entry'})") from None


def _read(path):
    """``(header or None, arrays)`` of a saved result; ``None`` for a file that is not one."""
    try:
        with open(path, "rb") as fh:
            magic = fh.read(6)
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if magic.startswith(b"PK"):
        try:
            with np.load(path, allow_pickle=False) as z:
                if _META not in z.files:
                    return None, {}
                arrays = {k: z[k] for k in z.files if k != _META}
                return json.loads(str(z[_META])), arrays
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:  # truncated or damaged
            raise ResultFileError(f"{path}: damaged .npz file ({str(exc).splitlines()[0] or type(exc).__name__})") \
                from None
    try:
        head = json.loads(Path(path).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ResultFileError(f"{path}: neither an .npz nor a JSON file") from None
    return (head if isinstance(head, dict) and head.get("format") == FORMAT else None), {}


def import_pandas():
    """The ``pandas`` module, or an ``ImportError`` saying how to install it (the ``clegg[pandas]``
    extra); every ``to_pandas`` calls it."""
    try:
        import pandas
    except ImportError:
        raise ImportError("to_pandas needs pandas, which is not installed: pip install 'clegg[pandas]'") from None
    return pandas


class TableResult(Result):
    """A result with a table: ``to_pandas()`` (pandas, the optional ``clegg[pandas]``).

    The table is ``rows()`` (a list of dicts, one per row) where the type has one, else the
    arrays named in ``_columns`` (``{column: attribute}``), one row per element.
    """

    __slots__ = ()
    _columns: dict = {}

    def _column_arrays(self):
        """The table as ``{column: 1-D array}`` (from ``_columns``)."""
        return {c: np.asarray(getattr(self, a)) for c, a in self._columns.items()}

    def to_pandas(self):
        """The table as a ``pandas.DataFrame``.

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        ImportError
            When pandas is not installed (``pip install 'clegg[pandas]'``).
        """
        pd = import_pandas()
        rows = self._table_rows()
        if rows is not None:
            return pd.DataFrame(rows)
        return pd.DataFrame(self._column_arrays())

    def _table_rows(self):
        """``rows()`` (or the ``rows`` field) as a list of dicts, or None when the type has none."""
        rows = getattr(self, "rows", None)
        if callable(rows):
            rows = rows()
        return rows if isinstance(rows, list) else None

    def _repr_html_(self):
        """The summary and the first and last rows of the table (Jupyter's view)."""
        rows = self._table_rows()
        if rows is None:
            cols = self._column_arrays()
            if not cols:
                return None
            n = min(a.size for a in cols.values())
            rows = [{c: a.ravel()[i] for c, a in cols.items()} for i in range(n)]
        return html_table(rows, repr(self))
