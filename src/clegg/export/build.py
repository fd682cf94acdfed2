"""Compile exported C with the host's C compiler and call it through ctypes: to check an export
against clegg's simulation on the development machine (tests, benchmarks, your own scripts)."""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .c99 import CExport

#: Flags under which a double-precision export reproduces clegg bit for bit (gcc, clang).
EXACT_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math")
#: Warnings the generated code is kept clean of.
STRICT_FLAGS = ("-Wall", "-Wextra", "-Werror", "-pedantic")


class CompilerNotFound(RuntimeError):
    """No C compiler on this machine (``$CC``, ``cc``, ``gcc`` or ``clang``)."""


def find_compiler():
    """Path of the C compiler: ``$CC`` if set, else the first of ``cc``, ``gcc``, ``clang`` found.

    Raises
    ------
    CompilerNotFound
    """
    names = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for n in names:
        p = shutil.which(n)
        if p:
            return p
    raise CompilerNotFound(f"no C compiler found (looked for {', '.join(names)} on PATH)")


def compile_shared(export, out=None, flags=EXACT_FLAGS + STRICT_FLAGS, cc=None):
    """Compile ``export.source`` into a shared library; returns its path.

    Parameters
    ----------
    export : CExport
    out : path, optional
        Library file (default: ``NAME.so`` beside the source).
    flags : sequence of str
        Compiler flags (``-fPIC -shared`` are added).
    cc : str, optional
        Compiler (default: ``find_compiler()``).

    Raises
    ------
    CompilerNotFound, RuntimeError
        No compiler, or the compilation failed (its message included).
    """
    if not isinstance(export, CExport):
        raise TypeError(f"export must be the CExport returned by clegg.export_c, got {type(export).__name__}")
    cc = cc or find_compiler()
    out = Path(out) if out is not None else export.source.with_suffix(".so")
    cmd = [cc, *flags, "-fPIC", "-shared", str(export.source), "-o", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"compiling {export.source.name} failed ({' '.join(cmd)}):\n{p.stderr}")
    return out


class CompiledController:
    """An exported controller compiled and loaded with ctypes: ``init``, ``step``, ``run``.

    Parameters
    ----------
    export : CExport
    library : path, optional
        Already compiled library (default: compile now with ``compile_shared``).
    """

    def __init__(self, export, library=None):
        lib_path = Path(library) if library is not None else compile_shared(export)
        self.export = export
        self._real = ctypes.c_float if export.precision == "single" else ctypes.c_double
        self._dtype = np.float32 if export.precision == "single" else np.float64

        armed = [("armed", ctypes.c_int)] if export.loop["reset_law"]["law"] == "hysteresis" else []

        class State(ctypes.Structure):
            _fields_ = [("x", self._real * export.nstates), ("last_sign", ctypes.c_int),
                        ("since", ctypes.c_ulong)] + armed

        self.lib = ctypes.CDLL(str(lib_path))
        n = export.name
        self._init = getattr(self.lib, f"{n}_init")
        self._step = getattr(self.lib, f"{n}_step")
        self._run = getattr(self.lib, f"{n}_run")
        ptr = ctypes.POINTER(State)
        self._init.argtypes, self._init.restype = [ptr], None
        self._step.argtypes, self._step.restype = [ptr, self._real], self._real
        rp = ctypes.POINTER(self._real)
        self._run.argtypes, self._run.restype = [ptr, rp, rp, ctypes.c_size_t], None
        self.state = State()
        self.init()

    def init(self):
        """``NAME_init``: back to the initial state."""
        self._init(ctypes.byref(self.state))

    def step(self, e):
        """``NAME_step`` for one error sample."""
        return float(self._step(ctypes.byref(self.state), e))

    def run(self, e):
        """``NAME_run`` over an array (converted to the export's precision); returns ``u`` as float64."""
        ev = np.ascontiguousarray(e, dtype=self._dtype)
        u = np.empty_like(ev)
        rp = ctypes.POINTER(self._real)
        self._run(ctypes.byref(self.state), ev.ctypes.data_as(rp), u.ctypes.data_as(rp), ev.size)
        return u.astype(float)

    @property
    def x(self):
        return np.array(self.state.x[:], dtype=float)
