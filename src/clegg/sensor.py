"""Sensor model (method notes: ``docs/notes/quantization.md``): ``y_m = q(y + n)``.

``q`` is a rounding quantizer ``q(v) = Q floor(v/Q + 1/2)`` (not round-half-even)
and ``n`` seeded sensor noise. Lengths are in the plant's output unit (m for the
paper's systems).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from . import _validate as V
from ._describe import describe_fields

NOISE_KINDS = {"none": 0, "gaussian": 1, "uniform": 2}
QUANTIZER_MODES = ("round", "floor")
#: Smallest quantization step: the smallest normal double. Below it ``v / q`` overflows for any
#: signal above ~1e-16 of the plant's unit, and ``q`` itself has lost its precision.
MIN_STEP = float(np.finfo(float).tiny)


def quantizer_step(q, name="q"):
    """A quantization step: ``0`` (no quantization) or a finite number >= ``MIN_STEP``."""
    q = V.real_scalar(name, q, nonnegative=True)
    if 0 < q < MIN_STEP:
        raise ValueError(f"{name} must be 0 (no quantization) or >= {MIN_STEP:.4g} (the smallest normal "
                         f"double: signal / q overflows below it), got {q!r}")
    return q


@dataclass(frozen=True, init=False)
class Quantizer:
    """Quantizer with step ``q``, or ``full_scale / 2**bits``: rounding (the paper's) or truncating.

    Parameters
    ----------
    q : float, optional
        Quantization step (resolution), in the plant output unit. ``0`` means no quantization.
    full_scale : float, optional
        Measurement range (full scale) of the sensor, in the plant output unit; with ``bits`` it
        gives ``q = full_scale / 2**bits``.
    bits : int, optional
        Number of bits, >= 1.
    mode : {"round", "floor"}
        ``"round"``: ``Q floor(v/Q + 1/2)`` (the paper's quantizer, error within +-Q/2);
        ``"floor"``: ``Q floor(v/Q)``, a truncating encoder (error in [0, Q), mean Q/2).

    Examples
    --------
    >>> Quantizer(full_scale=5000e-6, bits=9).q
    9.765625e-06
    """

    q: float | None
    full_scale: float | None
    bits: int | None
    mode: str

    def __init__(self, q=None, full_scale=None, bits=None, mode="round"):
        V.choice("mode", mode, set(QUANTIZER_MODES))
        if q is not None:
            if full_scale is not None or bits is not None:
                raise ValueError("Quantizer: give either q, or full_scale and bits, not both "
                                 f"(got q={q!r}, full_scale={full_scale!r}, bits={bits!r})")
            q = quantizer_step(q)
        else:
            if full_scale is None or bits is None:
                raise ValueError("Quantizer needs q, or both full_scale and bits "
                                 f"(got full_scale={full_scale!r}, bits={bits!r})")
            full_scale = V.real_scalar("full_scale", full_scale, positive=True)
            bits = V.integer("bits", bits, low=1, high=64)
            q = quantizer_step(full_scale / 2.0**bits, "q = full_scale / 2**bits")
        for k, v in (("q", q), ("full_scale", full_scale), ("bits", bits), ("mode", mode)):
            object.__setattr__(self, k, v)

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``)."""
        return describe_fields(self)

    def with_(self, **changes):
        """Copy with some fields changed and the others (e.g. ``mode``) kept.

        Setting ``q`` gives the step directly (``full_scale`` and ``bits`` become None); setting
        ``full_scale`` or ``bits`` recomputes ``q`` from both.

        Examples
        --------
        >>> Quantizer(full_scale=1.0, bits=2, mode="floor").with_(bits=3)
        Quantizer(q=0.125, full_scale=1.0, bits=3, mode='floor')
        """
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise TypeError(f"Quantizer.with_: unknown field {unknown[0]!r} (fields: {', '.join(kw)})")
        if "q" in changes and ({"full_scale", "bits"} & set(changes)):
            raise ValueError("Quantizer.with_: give q, or full_scale and/or bits, not both "
                             f"(got {', '.join(f'{k}={v!r}' for k, v in changes.items())})")
        kw.update(changes)
        if "q" in changes:
            kw["full_scale"] = kw["bits"] = None
        elif kw["full_scale"] is not None or kw["bits"] is not None:
            kw["q"] = None
        return Quantizer(**kw)

    def __call__(self, v):
        return quantize(v, self.q, self.mode)


def quantize(v, q, mode="round"):
    """``q * floor(v/q + 1/2)`` (``mode="round"``) or ``q * floor(v/q)`` (``"floor"``);
    ``q = 0`` returns ``v`` unchanged.

    Parameters
    ----------
    v : float or array_like
        Finite real values, any shape (the plant output unit).
    q : float
        Quantization step, ``0`` or >= ``MIN_STEP`` (the smallest normal double), same unit.
    mode : {"round", "floor"}

    Returns
    -------
    ndarray of float
        The quantized values (a copy).

    Examples
    --------
    >>> quantize([0.49, 0.5, -0.5, 1.5, 2.5], 1.0)      # halves round up, not to even
    array([0., 1., 0., 2., 3.])
    >>> quantize([0.49, 1.7], 1.0, mode="floor")
    array([0., 1.])
    """
    V.choice("mode", mode, set(QUANTIZER_MODES))
    q = quantizer_step(q)
    v = V.array("v", v, ndim=None, min_size=0)
    if q == 0:
        return v.copy()
    if mode == "floor":
        return q * np.floor(v / q)
    return q * np.floor(v / q + 0.5)


@dataclass(frozen=True)
class Noise:
    """Seeded white sensor noise, in the plant output unit.

    Parameters
    ----------
    kind : {"gaussian", "uniform"}
        White Gaussian noise with standard deviation ``level``, or uniform on
        ``[-level, level]`` (``level`` is then the maximum amplitude).
    level : float
        The kind's own parameter, >= 0: the standard deviation (gaussian) or the maximum amplitude
        (uniform). ``std`` and ``max_amplitude`` give both quantities for either kind.
    seed : int
        Seed; the same seed gives the same sequence in every run and batch.

    Examples
    --------
    >>> n = uniform_noise(700e-9)
    >>> n.max_amplitude, round(n.std * 1e9, 1)
    (7e-07, 404.1)
    >>> white_noise(2e-9).std, white_noise(2e-9).max_amplitude
    (2e-09, inf)
    """

    kind: str = "gaussian"
    level: float = 0.0
    seed: int = 0

    def __post_init__(self):
        V.choice("kind", self.kind, set(NOISE_KINDS) - {"none"})
        object.__setattr__(self, "level", V.real_scalar("level", self.level, nonnegative=True))
        object.__setattr__(self, "seed", V.integer("seed", self.seed, low=0, high=2**63 - 1))

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``)."""
        return describe_fields(self)

    @property
    def std(self) -> float:
        """Standard deviation (plant output unit): ``level`` (gaussian) or ``level / sqrt(3)`` (uniform)."""
        return self.level if self.kind == "gaussian" else self.level / math.sqrt(3.0)

    @property
    def max_amplitude(self) -> float:
        """Largest possible magnitude of one sample: ``level`` (uniform), ``inf`` (gaussian, unbounded)."""
        return self.level if self.kind == "uniform" else math.inf


def white_noise(sigma, seed=0):
    """White Gaussian sensor noise with standard deviation ``sigma`` (plant output unit).

    Parameters
    ----------
    sigma : float
        Standard deviation, in the plant output's unit (e.g. m), >= 0.
    seed : int
        Seed, >= 0; the same seed gives the same sequence in every run and batch.

    Returns
    -------
    Noise
        ``kind="gaussian"``, ``level = std = sigma``.

    Examples
    --------
    >>> white_noise(2e-9, seed=7)
    Noise(kind='gaussian', level=2e-09, seed=7)
    """
    return Noise("gaussian", sigma, seed)


def uniform_noise(max_amplitude, seed=0):
    """White uniform sensor noise on ``[-max_amplitude, max_amplitude]`` (plant output unit).

    Parameters
    ----------
    max_amplitude : float
        Half-width of the uniform distribution, in the plant output's unit (e.g. m), >= 0.
    seed : int
        Seed, >= 0; the same seed gives the same sequence in every run and batch.

    Returns
    -------
    Noise
        ``kind="uniform"``, ``level = max_amplitude``, ``std = max_amplitude / sqrt(3)``.

    Examples
    --------
    >>> uniform_noise(700e-9).max_amplitude
    7e-07
    """
    return Noise("uniform", max_amplitude, seed)


@dataclass(frozen=True)
class Sensor:
    """Position sensor: optional quantizer and optional noise, ``y_m = q(y + n)``.

    Parameters
    ----------
    quantizer : Quantizer, optional
        Quantizer ``q`` of the measured output; ``None``: no quantization.
    noise : Noise, optional
        Additive noise ``n`` before the quantizer; ``None``: no noise.
    """

    quantizer: Quantizer | None = None
    noise: Noise | None = None

    def __post_init__(self):
        if self.quantizer is not None and not isinstance(self.quantizer, Quantizer):
            raise TypeError(f"quantizer must be a clegg.Quantizer, got {type(self.quantizer).__name__}")
        if self.noise is not None and not isinstance(self.noise, Noise):
            raise TypeError(f"noise must be a clegg.Noise, got {type(self.noise).__name__}")

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``)."""
        return describe_fields(self)

    @property
    def q(self) -> float:
        """Quantization step, 0 without quantizer."""
        return 0.0 if self.quantizer is None else float(self.quantizer.q)

    @property
    def noise_level(self) -> float:
        """``Noise.level`` (std for gaussian, maximum amplitude for uniform noise), 0 without noise."""
        return 0.0 if self.noise is None else float(self.noise.level)

    @property
    def is_ideal(self) -> bool:
        return self.q == 0 and self.noise_level == 0
