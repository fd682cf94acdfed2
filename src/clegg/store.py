"""A folder of incremental results: a manifest that says which computation the folder
holds, and one file per finished chunk, so that an interrupted computation resumes where it
stopped."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path


def manifest_hash(d):
    """Short hash of a plain-data manifest (JSON with sorted keys)."""
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


class ChunkStore:
    """``folder/sweep.json`` (the manifest) and ``folder/chunk_NNNNN.json`` (one per chunk).

    Parameters
    ----------
    folder : path
        Created if missing.
    manifest : dict
        Plain data describing the computation; its hash identifies the folder's content.
    resume : bool
        Keep the finished chunks of the same computation (``True``), or start over.
    """

    MANIFEST = "sweep.json"

    def __init__(self, folder, manifest, resume=True):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.manifest = {**manifest, "hash": manifest_hash(manifest)}
        self.resume = resume

    @property
    def hash(self):
        return self.manifest["hash"]

    def open(self):
        """Check the folder against the manifest and return the finished chunks ``{index: rows}``."""
        done = {}
        mpath = self.folder / self.MANIFEST
        if self.resume and mpath.exists():
            old = json.loads(mpath.read_text())
            if old.get("hash") != self.hash:
                raise ValueError(f"out={str(self.folder)!r} holds a different sweep (manifest hash "
                                 f"{old.get('hash')}); use another folder or resume=False")
            for p in self.folder.glob("chunk_*.json"):
                d = json.loads(p.read_text())
                done[d["index"]] = d["rows"]
        elif not self.resume:
            for p in self.folder.glob("chunk_*.json"):
                p.unlink()
        mpath.write_text(json.dumps(self.manifest, indent=1, default=str))
        return done

    def save(self, index, rows):
        tmp = self.folder / f".chunk_{index:05d}.tmp"
        tmp.write_text(json.dumps({"index": index, "rows": rows}, default=float))
        os.replace(tmp, self.folder / f"chunk_{index:05d}.json")
