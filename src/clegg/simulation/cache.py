"""numba's on-disk cache of the kernels: a damaged file (a truncated index after a kill, a
copied-over folder) makes numba raise while loading it. Detect that, delete the kernels' cache
files, warn once, and compile afresh."""
from __future__ import annotations

import traceback
import warnings
from pathlib import Path


class KernelCacheWarning(RuntimeWarning):
    """The kernels' compiled cache was damaged and has been rebuilt."""


_warned = False


def _from_numba_cache(exc):
    return any(Path(fr.filename).name == "caching.py" and "numba" in fr.filename
               for fr in traceback.extract_tb(exc.__traceback__))


def purge(dispatchers):
    """Delete the cache files (index and data) of ``dispatchers``' modules; returns their count."""
    n = 0
    for d in dispatchers:
        cache = getattr(d, "_cache", None)
        path = getattr(cache, "_cache_path", None)
        if not path:
            continue
        stem = Path(d.py_func.__code__.co_filename).stem + "."
        for f in Path(path).glob(stem + "*"):
            if f.suffix in (".nbi", ".nbc"):
                try:
                    f.unlink()
                    n += 1
                except OSError:
                    pass
    return n


def call_rebuilding(fn, dispatchers, *args):
    """``fn(*args)``; if numba fails while reading its cache, purge ``dispatchers``' cache files,
    warn (once per process) and call again."""
    global _warned
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 -- only those raised from numba's cache loader are handled
        if not _from_numba_cache(exc):
            raise
        n = purge(dispatchers)
        if not _warned:
            warnings.warn(f"the compiled kernel cache was damaged ({type(exc).__name__}: {exc}); deleted {n} cache "
                          "files and compiling afresh", KernelCacheWarning, stacklevel=3)
            _warned = True
        return fn(*args)
