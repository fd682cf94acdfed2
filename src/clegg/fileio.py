"""Files that are whole or absent: every file clegg writes (manifests, chunks, CSV, JSON,
figures, saved results) goes through ``atomic_path``: written to a temporary file in the same
folder, flushed to disk (fsync) and renamed over the target. A kill at any moment leaves either
the old file or the new one, never a truncated one.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path


class OutputFolderError(ValueError):
    """An output folder that cannot be used: names the path and why."""


class OutputWriteError(OSError):
    """A file that could not be written (disk full, permission denied, read-only file system, ...):
    ``filename`` is the file meant, ``errno``/``strerror`` the reason. One line as text."""

    def __str__(self):
        return f"cannot write {self.filename}: {self.strerror}"


def _write_error(exc, path):
    if isinstance(exc, OutputWriteError):
        return exc
    return OutputWriteError(exc.errno, exc.strerror or str(exc), str(path))


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _umask():
    old = os.umask(0o022)
    os.umask(old)
    return old


#: Permissions of the files written (what ``open`` would give under the process's umask;
#: ``tempfile`` alone would make them private).
FILE_MODE = 0o666 & ~_umask()


def remove_stale_temps(folder):
    """Remove the temporary files that an interrupted ``atomic_path`` left in ``folder``."""
    for p in Path(folder).glob(".*.tmp"):
        with contextlib.suppress(OSError):
            p.unlink()


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The caller writes the whole file to the yielded path (by name, e.g. ``fig.savefig(tmp)``).
    On an exception the temporary file is removed and ``path`` is left as it was; an ``OSError``
    (a full disk, permissions, a read-only file system, ...) is raised as ``OutputWriteError``
    naming ``path``.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        os.chmod(tmp, FILE_MODE)
    except OSError as exc:
        raise _write_error(exc, path) from None
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            fh.flush()
            os.fsync(fh.fileno())
        _commit(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_error(exc, path) from None
        raise


def _commit(tmp, path):
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write(path, data):
    """Write ``data`` (str as UTF-8, or bytes) to ``path`` atomically; returns the path."""
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            _write_bytes(fh, payload)
    return Path(path)


def _write_bytes(fh, payload):
    fh.write(payload)


def _json_safe(obj):
    """Replace NaN and infinities (not valid JSON) by None, recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return _json_safe(obj.tolist())
    return obj


def dumps_json(obj, indent=None):
    """Strict JSON (NaN and infinities become ``null``)."""
    return json.dumps(_json_safe(obj), indent=indent, allow_nan=False, default=str)


def dumps_exact(obj):
    """JSON for clegg's own files (chunks, saved tables): NaN and infinities are kept as
    Python's ``json`` writes them, so that numbers round-trip exactly."""
    return json.dumps(obj, allow_nan=True, default=float)


def write_json(path, obj, indent=2):
    """Write ``obj`` as strict JSON (``dumps_json``), atomically."""
    return atomic_write(path, dumps_json(obj, indent=indent) + "\n")


def write_csv(path, rows):
    """Write a list of dicts as CSV (columns: the union of the rows' keys, in first-seen order)."""
    import csv
    import io
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    return atomic_write(path, buf.getvalue())


#: Bytes the write check of an output folder writes and syncs (one page: a full disk refuses it).
PROBE_BYTES = 4096


def ensure_folder(path, name="out"):
    """Create the output folder ``path`` (and its parents) and check that files can be written there.

    The check writes ``PROBE_BYTES`` bytes to a temporary file and flushes them to disk
    (``fsync``), so that a full disk fails here, not after a run, as well as a folder without
    write permission or on a read-only file system.

    Raises
    ------
    OutputFolderError
        One line naming ``name``, the path and the reason (a file in the way, permissions, a full
        disk, ...).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or pathlib.Path), got {path!r} ({type(path).__name__})")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputFolderError(f"{name} {str(p)!r}: is a file, not a folder")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputFolderError(f"{name} {str(p)!r}: {str(parent)!r} is a file, not a folder")
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".clegg-write-test.", dir=p)
        try:
            data = b"\0" * PROBE_BYTES
            while data:
                data = data[os.write(fd, data):]
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{name} {str(p)!r}: cannot write there ({exc.strerror or exc})") from None
    return p
