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

    For an integer export (``precision == "fixed"``) ``step`` and ``run`` take the error in the
    input format's integers ``E`` and return the integer outputs ``U``; ``input`` and ``output``
    call ``NAME_input`` / ``NAME_output``; ``x`` is the integer state and ``overflows`` the
    state's overflow counter.

    Parameters
    ----------
    export : CExport
    library : path, optional
        Already compiled library (default: compile now with ``compile_shared``).
    """

    def __init__(self, export, library=None):
        lib_path = Path(library) if library is not None else compile_shared(export)
        self.export = export
        self.fixed = export.precision == "fixed"
        if self.fixed:
            self._real, self._dtype = ctypes.c_int32, np.int32
        elif export.precision == "single":
            self._real, self._dtype = ctypes.c_float, np.float32
        else:
            self._real, self._dtype = ctypes.c_double, np.float64

        armed = [("armed", ctypes.c_int)] if export.loop["reset_law"]["law"] == "hysteresis" else []
        counter = [("overflows", ctypes.c_uint64)] if self.fixed else []

        class State(ctypes.Structure):
            _fields_ = [("x", self._real * export.nstates), ("last_sign", ctypes.c_int),
                        ("since", ctypes.c_ulong)] + armed + counter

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
        if self.fixed:
            self._input = getattr(self.lib, f"{n}_input")
            self._input.argtypes, self._input.restype = [ptr, ctypes.c_double], ctypes.c_int32
            self._output = getattr(self.lib, f"{n}_output")
            self._output.argtypes, self._output.restype = [ctypes.c_int32], ctypes.c_double
        self.state = State()
        self.init()

    def init(self):
        """``NAME_init``: back to the initial state."""
        self._init(ctypes.byref(self.state))

    def step(self, e):
        """``NAME_step`` for one error sample (an integer ``E`` for an integer export)."""
        r = self._step(ctypes.byref(self.state), e)
        return int(r) if self.fixed else float(r)

    def run(self, e):
        """``NAME_run`` over an array (converted to the export's type); returns ``u`` as float64, or
        ``U`` as int64 for an integer export (whose ``e`` must be integers of ``int32_t``)."""
        if self.fixed:
            ev = np.asarray(e)
            if ev.dtype.kind not in "iu" or (ev.size and (ev.min() < -2**31 or ev.max() > 2**31 - 1)):
                raise ValueError("e: an integer export's run takes integers of int32_t (the error in the input "
                                 "format)")
        ev = np.ascontiguousarray(e, dtype=self._dtype)
        u = np.empty_like(ev)
        rp = ctypes.POINTER(self._real)
        self._run(ctypes.byref(self.state), ev.ctypes.data_as(rp), u.ctypes.data_as(rp), ev.size)
        return u.astype(np.int64 if self.fixed else float)

    def input(self, e):
        """Integer export: ``NAME_input``, the double ``e`` as the input format's integer ``E``."""
        return int(self._input(ctypes.byref(self.state), float(e)))

    def output(self, U):
        """Integer export: ``NAME_output``, the integer ``U`` as the double ``u``."""
        return float(self._output(int(U)))

    @property
    def x(self):
        """The state's ``x`` (int64 for an integer export, else float64)."""
        return np.array(self.state.x[:], dtype=np.int64 if self.fixed else float)

    @property
    def overflows(self):
        """Integer export: the state's overflow counter."""
        return int(self.state.overflows)
