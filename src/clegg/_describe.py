"""One description of every part of a loop, as plain data.

Every component of a ``Loop`` (``Quantizer``, ``Noise``, ``Sensor``, ``TimeRegularization``,
``ResetElement``, ``LinearBlock``, ``ResetController`` and the loop itself) is a dataclass whose
``describe()`` is ``describe_fields(self)``: one entry per dataclass field, read from the fields
themselves, so that a field added to a component is in its description without a change
elsewhere. ``Loop.fingerprint()`` hashes that description, ``Loop.describe()`` is it (plus
derived values), and a component is rebuilt with one field changed by ``with_fields`` (its
``with_`` method, or ``dataclasses.replace``), which keeps every other field.
"""
from __future__ import annotations

import dataclasses

import numpy as np


def describe_value(v):
    """``v`` as plain data (JSON-ready; floats kept exactly).

    A component contributes its ``describe()``; arrays their nested lists; a python-control
    state-space system its ``A, B, C, D``.

    Raises
    ------
    TypeError
        For a value that has no plain-data form (so that nothing is described by accident as
        its ``repr``).
    """
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if hasattr(v, "describe") and callable(v.describe):
        return v.describe()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {str(k): describe_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [describe_value(x) for x in v]
    import control
    if isinstance(v, control.StateSpace):
        return {k: np.asarray(getattr(v, k), dtype=float).tolist() for k in "ABCD"}
    raise TypeError(f"describe: no plain-data form for a {type(v).__name__}")


def describe_fields(obj):
    """``{field name: describe_value(field)}`` for every dataclass field of ``obj``, in order."""
    return {f.name: describe_value(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def with_fields(obj, **changes):
    """A copy of the component ``obj`` with some fields changed and every other field kept:
    its ``with_`` method where it has one (a constructor that does not take the field names),
    else ``dataclasses.replace``."""
    if hasattr(obj, "with_"):
        return obj.with_(**changes)
    return dataclasses.replace(obj, **changes)
