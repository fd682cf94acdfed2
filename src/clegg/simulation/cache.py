"""numba's on-disk cache of the kernels, kept valid.

* A stale kernel: numba keys a cached function on the timestamp of the file that defines it
  only, while a kernel also freezes into its machine code the constants and the inlined
  functions of the modules it imports (``pack``, ``step``, ``products``, ``rng``): after an edit
  of one of those, numba would load the old kernel. So a stamp -- a hash of the text of every
  module compiled into the kernels (``KERNEL_SOURCES``) -- is kept beside each module's cache
  files; at the first kernel call of a process, cache files whose stamp differs from the
  sources' are deleted (numba compiles afresh) and the new stamp is written.
* A damaged file (a truncated index after a kill, a copied-over folder) makes numba raise while
  loading it. Detect that, delete the kernels' cache files, warn once, and compile afresh.
"""
from __future__ import annotations

import hashlib
import os
import traceback
import warnings
from pathlib import Path


class KernelCacheWarning(RuntimeWarning):
    """The kernels' compiled cache was damaged and has been rebuilt."""


_warned = False
#: The modules of ``clegg.simulation`` whose text is compiled into the kernels: a kernel's own
#: module and every module whose functions it inlines or whose constants it reads (the fixed-point
#: kernel's rounding and overflow codes are ``clegg.arithmetic``'s).
KERNEL_SOURCES = ("pack.py", "products.py", "rng.py", "step.py", "scalar.py", "lanes.py", "fixed_step.py", "fixed.py",
                  "../arithmetic.py")
#: Suffix of the stamp file beside a module's cache files (``<module>.<suffix>``).
STAMP_SUFFIX = "clegg-sources"
_stamp = None
_checked = set()


def sources_stamp():
    """Hash of the text of ``KERNEL_SOURCES`` (computed once per process)."""
    global _stamp
    if _stamp is None:
        h = hashlib.blake2b(digest_size=16)
        here = Path(__file__).parent
        for name in KERNEL_SOURCES:
            h.update(name.encode() + b"\0" + (here / name).read_bytes() + b"\0")
        _stamp = h.hexdigest()
    return _stamp


def _cache_location(d):
    """``(cache directory, module file stem)`` of a compiled function, or None without a disk cache."""
    path = getattr(getattr(d, "_cache", None), "_cache_path", None)
    if not path:
        return None
    return Path(path), Path(d.py_func.__code__.co_filename).stem


def ensure_fresh(dispatchers):
    """Delete the cache files of ``dispatchers``' modules that were compiled from other sources
    than today's (their stamp differs from ``sources_stamp()``, or is missing) and write the
    current stamp beside them. Each module is checked once per process; returns the number of
    files deleted."""
    n = 0
    for d in dispatchers:
        loc = _cache_location(d)
        if loc is None or loc in _checked:
            continue
        _checked.add(loc)
        path, stem = loc
        stamp_file = path / f"{stem}.{STAMP_SUFFIX}"
        try:
            fresh = stamp_file.read_text() == sources_stamp()
        except OSError:
            fresh = False
        if fresh:
            continue
        n += purge([d])
        try:
            path.mkdir(parents=True, exist_ok=True)
            tmp = stamp_file.with_name(f"{stamp_file.name}.{os.getpid()}")
            tmp.write_text(sources_stamp())
            os.replace(tmp, stamp_file)
        except OSError:
            pass      # a read-only cache: numba cannot write there either
    return n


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
    """``fn(*args)``, after ``ensure_fresh(dispatchers)``; if numba fails while reading its cache,
    purge ``dispatchers``' cache files, warn (once per process) and call again."""
    global _warned
    ensure_fresh(dispatchers)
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
