"""Order-dependent linear algebra of the kernels, specialised by numba on fixed-size tuples.

The per-step recursion of a loop is a chain of small matrix-vector products (a 2-state plant
and a 4-state controller in the paper). Written as loops over arrays of unknown size, their
bookkeeping costs more than the arithmetic; unrolled into scalar code with every entry in a
register they run 2-3x faster. Here the unrolling is numba's own: each function below is an
``overload`` whose implementation is chosen by the *type* of the vector argument,

* a ``UniTuple(float64, n)`` (the fast path): an unrolled expression for that ``n``, compiled
  once per order and cached by numba like any other specialisation;
* a *view* ``(pointer, length)`` into a float64 buffer (the generic kernel, the oracle of the
  fast path): plain loops. ``load`` with a 1-D array as the shape marker returns views into the
  packed buffers, ``buffer`` views of a work buffer; a state update ``affine_update`` computes
  into the work buffer and copies back, so that a sample allocates nothing. Views are plain
  values to numba (no reference count), which keeps the per-sample loop free of the atomic
  reference-count updates that array arguments of inlined functions cost;
* a 1-D array (the per-sample stepper, ``clegg.export.stepper``): the same loops, through views
  of the arrays; ``affine_update`` updates the array in place.

All evaluate every sum in the same order, left to right (``acc + c0 x0 + c1 x1 + ...``), so
that with fastmath off they give bit-identical results. That order is part of the contract
the per-sample stepper and the generated C code follow (see ``clegg.simulation.step``).

Vectors are passed as tuples, views or arrays; an ``n x n`` matrix as its ``n*n`` entries
row-major. A view is valid while the buffer it points into is alive: the generic kernel takes
them of its arguments only.
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic, overload


def is_view(t):
    """True for the numba type of a view ``(CPointer(float64), int64)``."""
    return isinstance(t, types.Tuple) and len(t) == 2 and isinstance(t.types[0], types.CPointer)


def is_tuple(t):
    """True for a numba tuple type of values (homogeneous or not; not a view): how the
    generated products tell a tuple of matrix entries from an array or a view."""
    return isinstance(t, (types.UniTuple, types.Tuple)) and not is_view(t)


def compile_source(src):
    """The function ``impl`` defined by the Python source ``src`` (built from integers by the
    generators of this module and of ``lanes``)."""
    ns = {}
    exec(src, ns)  # noqa: S102 -- the source is built here from integers only
    return ns["impl"]


def _tuple_src(args, items):
    return f"def impl({args}):\n    return (" + "".join(f"{x}, " for x in items) + ")\n"


# ----------------------------------------------------------------------------- stubs
# Plain-Python definitions, used when the kernels run without the JIT (NUMBA_DISABLE_JIT=1,
# for debugging and coverage; arrays stand for views there); under the JIT the overloads below
# replace them.

def load(row, off, like):
    """``like``-shaped vector read from ``row[off:]`` (for an array ``like``, a view of it)."""
    if isinstance(like, tuple):
        return tuple(float(row[off + i]) for i in range(len(like)))
    return row[off:off + like.shape[0]].copy()


def load_square(row, off, like):
    """Row-major ``n x n`` matrix (``n = len(like)``) read from ``row[off:]``, flat."""
    n = len(like)
    if isinstance(like, tuple):
        return tuple(float(row[off + i]) for i in range(n * n))
    return row[off:off + n * n].copy()


def buffer(buf, off, like):
    """The work buffer of ``affine_update`` for vectors like ``like`` in ``buf[off:]`` (a view;
    for a tuple ``like``, ``like`` itself, unused)."""
    if isinstance(like, tuple):
        return like
    return buf[off:off + like.shape[0]]


def scratch(x):
    """A new work buffer of ``affine_update`` for the array ``x`` (for a tuple, ``x`` itself,
    unused)."""
    if isinstance(x, tuple):
        return x
    return np.empty_like(x)


def store(row, off, x):
    """Write the vector ``x`` to ``row[off:]``."""
    for i in range(len(x)):
        row[off + i] = x[i]


def dot(c, x):
    """``c0 x0 + c1 x1 + ...`` (left to right)."""
    acc = c[0] * x[0]
    for j in range(1, len(x)):
        acc = acc + c[j] * x[j]
    return acc


def dot_acc(acc, c, x):
    """``acc + c0 x0 + c1 x1 + ...`` (left to right)."""
    for j in range(len(x)):
        acc = acc + c[j] * x[j]
    return acc


def affine(M, v, x, inp):
    """``M x + v inp``, row i evaluated as ``v_i inp + M_i0 x0 + M_i1 x1 + ...`` (tuples and arrays)."""
    n = len(x)
    out = [dot_acc(v[i] * inp, M[i * n:(i + 1) * n], x) for i in range(n)]
    if isinstance(x, tuple):
        return tuple(out)
    return np.array(out)


def affine_update(M, v, x, inp, work):
    """``affine(M, v, x, inp)`` as a state update: a view or an array ``x`` is overwritten with
    the result (computed into the work buffer ``work``, then copied) and returned; a tuple gives
    a new tuple (``work`` unused)."""
    if isinstance(x, tuple):
        return affine(M, v, x, inp)
    n = len(x)
    for i in range(n):
        work[i] = dot_acc(v[i] * inp, M[i * n:(i + 1) * n], x)
    x[:] = work
    return x


def select(c, a, b):
    """``a`` where ``c`` else ``b``, element by element (a branch-free choice between vectors)."""
    if isinstance(a, tuple):
        return a if c else b
    return np.where(c, a, b)


# ----------------------------------------------------------------------------- views

@intrinsic
def _pointer(typingctx, arr, off):
    """Address of ``arr[off]`` (a C-contiguous 1-D float64 array) as a ``CPointer(float64)``."""
    if not (isinstance(arr, types.Array) and arr.ndim == 1 and arr.layout == "C" and arr.dtype == types.float64):
        return None
    sig = types.CPointer(arr.dtype)(arr, off)

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.gep(ary.data, [args[1]])
    return sig, codegen


@njit(cache=True, inline="always")
def view(a, off, n):
    """The view ``(pointer to a[off], n)`` of the 1-D float64 array ``a`` (no bounds check: the
    callers take it of their own packed buffers, whose layout bounds it)."""
    return (_pointer(a, off), np.int64(n))


@njit(cache=True)
def _dot_view(c, x):
    p, n = x
    q = c[0]
    acc = q[0] * p[0]
    for j in range(1, n):
        acc = acc + q[j] * p[j]
    return acc


@njit(cache=True)
def _dot_acc_view(acc, c, x):
    p, n = x
    q = c[0]
    for j in range(n):
        acc = acc + q[j] * p[j]
    return acc


@njit(cache=True)
def _affine_view(out, M, v, x, inp):
    p, n = x
    m = M[0]
    b = v[0]
    o = out[0]
    for i in range(n):
        acc = b[i] * inp
        for j in range(n):
            acc = acc + m[i * n + j] * p[j]
        o[i] = acc


@njit(cache=True)
def _copy_view(dst, src):
    p, n = src
    d = dst[0]
    for i in range(n):
        d[i] = p[i]


# ----------------------------------------------------------------------------- arrays (through views)

@njit(cache=True)
def _dot_acc_arrays(acc, c, x):
    return _dot_acc_view(acc, view(c, 0, c.shape[0]), view(x, 0, x.shape[0]))


@njit(cache=True)
def _affine_arrays(out, M, v, x, inp):
    """``out = M x + v inp`` for arrays (``out`` not ``x``)."""
    n = x.shape[0]
    _affine_view(view(out, 0, n), view(M, 0, n * n), view(v, 0, n), view(x, 0, n), inp)


@njit(cache=True)
def _store_array(row, off, x):
    for i in range(x.shape[0]):
        row[off + i] = x[i]


# ----------------------------------------------------------------------------- overloads

@overload(load, inline="always")
def _ov_load(row, off, like):
    if is_tuple(like):
        return compile_source(_tuple_src("row, off, like", [f"row[off + {i}]" for i in range(len(like))]))

    def impl(row, off, like):
        return view(row, off, like.shape[0])
    return impl


@overload(load_square, inline="always")
def _ov_load_square(row, off, like):
    if is_tuple(like):
        n = len(like)
        return compile_source(_tuple_src("row, off, like", [f"row[off + {i}]" for i in range(n * n)]))

    def impl(row, off, like):
        n = like.shape[0]
        return view(row, off, n * n)
    return impl


@overload(buffer, inline="always")
def _ov_buffer(buf, off, like):
    if is_tuple(like):
        return lambda buf, off, like: like

    def impl(buf, off, like):
        return view(buf, off, like.shape[0])
    return impl


@overload(scratch, inline="always")
def _ov_scratch(x):
    if is_tuple(x):
        return lambda x: x

    def impl(x):
        return np.empty_like(x)
    return impl


@overload(store, inline="always")
def _ov_store(row, off, x):
    if is_tuple(x):
        body = "".join(f"    row[off + {i}] = x[{i}]\n" for i in range(len(x)))
        return compile_source("def impl(row, off, x):\n" + (body or "    pass\n"))
    if is_view(x):
        def impl(row, off, x):
            _copy_view(view(row, off, x[1]), x)
        return impl

    def impl(row, off, x):
        _store_array(row, off, x)
    return impl


@overload(dot, inline="always")
def _ov_dot(c, x):
    if is_tuple(x):
        n = len(x)
        terms = " + ".join(f"c[{j}] * x[{j}]" for j in range(n)) or "0.0"
        return compile_source("def impl(c, x):\n    return " + terms + "\n")
    if is_view(x):
        return lambda c, x: _dot_view(c, x)

    def impl(c, x):
        return _dot_view(view(c, 0, c.shape[0]), view(x, 0, x.shape[0]))
    return impl


@overload(dot_acc, inline="always")
def _ov_dot_acc(acc, c, x):
    if is_tuple(x):
        terms = "".join(f" + c[{j}] * x[{j}]" for j in range(len(x)))
        return compile_source("def impl(acc, c, x):\n    return acc" + terms + "\n")
    if is_view(x):
        return lambda acc, c, x: _dot_acc_view(acc, c, x)

    def impl(acc, c, x):
        return _dot_acc_arrays(acc, c, x)
    return impl


@overload(affine, inline="always")
def _ov_affine(M, v, x, inp):
    if is_tuple(x):
        n = len(x)
        rows = [f"v[{i}] * inp" + "".join(f" + M[{i * n + j}] * x[{j}]" for j in range(n)) for i in range(n)]
        return compile_source(_tuple_src("M, v, x, inp", rows))
    if is_view(x):
        return None

    def impl(M, v, x, inp):
        out = np.empty_like(x)
        _affine_arrays(out, M, v, x, inp)
        return out
    return impl


@overload(affine_update, inline="always")
def _ov_affine_update(M, v, x, inp, work):
    if is_tuple(x):
        def impl(M, v, x, inp, work):
            return affine(M, v, x, inp)
        return impl
    if is_view(x):
        def impl(M, v, x, inp, work):
            _affine_view(work, M, v, x, inp)
            _copy_view(x, work)
            return x
        return impl

    def impl(M, v, x, inp, work):
        _affine_arrays(work, M, v, x, inp)
        _store_array(x, 0, work)
        return x
    return impl


@overload(select, inline="always")
def _ov_select(c, a, b):
    if is_tuple(a):
        return compile_source(_tuple_src("c, a, b", [f"a[{i}] if c else b[{i}]" for i in range(len(a))]))
    if is_view(a):
        return None

    def impl(c, a, b):
        return a.copy() if c else b.copy()
    return impl
