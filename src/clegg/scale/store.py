"""A folder of incremental results: a manifest that says which computation the folder holds,
and one file per finished chunk, so that an interrupted computation resumes where it stopped.

The manifest is a set of named parts (the loop's realization, the grid, the frequencies, the
analysis options, ...) with a hash each; a folder holding another computation is refused with
the names of the parts that differ. Every chunk file carries the manifest's hash, its row count
and a checksum of its rows: a damaged or truncated chunk (or manifest) is named in a
``ResultStoreWarning`` and rebuilt from what is valid. All files are written atomically
(``clegg.fileio``).
"""
from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from ..fileio import atomic_write, dumps_exact, dumps_json, ensure_folder, remove_stale_temps


class ResultStoreWarning(UserWarning):
    """A result folder held a damaged file; it was set aside and its content is recomputed."""


class StoreMismatch(ValueError):
    """The folder holds results of another computation; ``differ`` names the parts."""

    def __init__(self, folder, differ, what="sweep"):
        self.folder = Path(folder)
        self.differ = list(differ)
        super().__init__(f"out={str(folder)!r} holds the results of a different {what} ({describe_differ(differ)}); "
                         "use another folder, or resume=False to replace them")


def describe_differ(differ):
    return ", ".join(differ) + (" differs" if len(differ) == 1 else " differ")


def digest(obj):
    """Short hash of plain data (strict JSON with sorted keys)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# Chunk files are a cache that only clegg reads: non-finite numbers (a diverged point's NaN, a
# floor of -inf) are kept (``dumps_exact``), so that rows round-trip exactly.
def _rows_digest(rows):
    return hashlib.sha256(dumps_exact(rows).encode()).hexdigest()


class ChunkStore:
    """``folder/sweep.json`` (the manifest) and ``folder/chunk_NNNNN.json`` (one per chunk).

    Parameters
    ----------
    folder : path
        Created if missing.
    parts : dict
        Named parts of plain data that identify the computation (their hashes are compared).
    n_chunks : int
        Number of chunks: a chunk file with an index outside ``0 .. n_chunks - 1`` is damaged.
    rows_per_chunk : int, sequence of int or callable
        Rows of every chunk, or of each chunk by index (a sequence, or a function of the index): a
        chunk file with another row count is damaged.
    resume : bool
        Keep the finished chunks of the same computation (``True``), or start over.
    what : str
        What the folder holds, for messages ("sweep", "Monte Carlo run").
    """

    MANIFEST = "sweep.json"

    def __init__(self, folder, parts, *, n_chunks, rows_per_chunk, resume=True, what="sweep"):
        self.folder = ensure_folder(folder, "out")
        self.parts = parts
        self.part_hashes = {k: digest(v) for k, v in parts.items()}
        self.hash = digest(self.part_hashes)
        self.n_chunks = n_chunks
        self.rows_per_chunk = rows_per_chunk
        self.resume = resume
        self.what = what

    def _rows_of(self, index):
        r = self.rows_per_chunk
        if isinstance(r, int):
            return r
        return r(index) if callable(r) else r[index]

    def _chunk_path(self, index):
        return self.folder / f"chunk_{index:05d}.json"

    def _damaged(self, path, why):
        warnings.warn(f"{path}: damaged ({why}); set aside as {path.name}.damaged and recomputed",
                      ResultStoreWarning, stacklevel=4)
        path.replace(path.with_name(path.name + ".damaged"))

    def _read_manifest(self, mpath):
        try:
            old = json.loads(mpath.read_text())
            if not isinstance(old, dict) or not isinstance(old.get("part_hashes"), dict) or "hash" not in old:
                raise ValueError("not a clegg sweep manifest")
            return old
        except (ValueError, UnicodeDecodeError) as exc:
            self._damaged(mpath, str(exc).splitlines()[0] or type(exc).__name__)
            return None

    def _read_chunk(self, path):
        """The rows of a valid chunk of this computation, or None (named in a warning)."""
        try:
            d = json.loads(path.read_text())
            rows = d["rows"]
            if d["sweep"] != self.hash:
                raise ValueError(f"it belongs to sweep {d['sweep']}, not {self.hash}")
            if not (isinstance(d["index"], int) and 0 <= d["index"] < self.n_chunks):
                raise ValueError(f"index {d['index']!r} outside 0..{self.n_chunks - 1}")
            if len(rows) != d["n_rows"] or len(rows) != self._rows_of(d["index"]):
                raise ValueError(f"it holds {len(rows)} of its {self._rows_of(d['index'])} rows")
            if _rows_digest(rows) != d["sha256"]:
                raise ValueError("checksum mismatch")
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            self._damaged(path, str(exc).splitlines()[0] or type(exc).__name__)
            return None
        return d["index"], rows

    def read(self):
        """Check the folder against the manifest and return the finished chunks ``{index: rows}``
        (none with ``resume=False``), changing nothing but setting damaged files aside: a
        computation refused after ``read`` (e.g. over its work budget) leaves the folder as it was.

        Raises
        ------
        StoreMismatch
            With ``resume=True``, when the folder's manifest describes another computation.
        """
        done = {}
        remove_stale_temps(self.folder)
        mpath = self.folder / self.MANIFEST
        old = self._read_manifest(mpath) if mpath.exists() else None
        self._old_hash = None if old is None else old["hash"]
        if self.resume and old is not None and old["hash"] != self.hash:
            theirs = old["part_hashes"]
            differ = [k for k in dict.fromkeys([*self.part_hashes, *theirs])
                      if self.part_hashes.get(k) != theirs.get(k)]
            raise StoreMismatch(self.folder, differ or ["the manifest"], self.what)
        if self.resume:
            for p in sorted(self.folder.glob("chunk_*.json")):
                got = self._read_chunk(p)
                if got is not None:
                    done[got[0]] = got[1]
        return done

    def prepare(self):
        """Make the folder this computation's (after ``read``): without ``resume`` remove the
        chunk files found there; write the manifest."""
        if not self.resume:
            for p in sorted(self.folder.glob("chunk_*.json")):
                p.unlink()
        if self._old_hash != self.hash:
            atomic_write(self.folder / self.MANIFEST, dumps_json({"hash": self.hash, "part_hashes": self.part_hashes,
                                                                  **self.parts}, indent=1))

    def open(self):
        """``read()`` then ``prepare()``: the finished chunks ``{index: rows}``."""
        done = self.read()
        self.prepare()
        return done

    def save(self, index, rows):
        """Store the rows of one finished chunk (atomically, with row count and checksum)."""
        atomic_write(self._chunk_path(index), dumps_exact({"index": index, "sweep": self.hash, "n_rows": len(rows),
                                                         "sha256": _rows_digest(rows), "rows": rows}))
