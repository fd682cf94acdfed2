"""Sensor model (method notes: ``docs/notes/quantization.md``): ``y_m = q(y + n)``.

``q`` is a rounding quantizer ``q(v) = Q floor(v/Q + 1/2)`` (not round-half-even)
and ``n`` seeded sensor noise. Lengths are in the plant's output unit (m for the
paper's systems).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _validate as V

NOISE_KINDS = {"none": 0, "gaussian": 1, "uniform": 2}
QUANTIZER_MODES = ("round", "floor")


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
            q = V.real_scalar("q", q, nonnegative=True)
        else:
            if full_scale is None or bits is None:
                raise ValueError("Quantizer needs q, or both full_scale and bits "
                                 f"(got full_scale={full_scale!r}, bits={bits!r})")
            full_scale = V.real_scalar("full_scale", full_scale, positive=True)
            bits = V.integer("bits", bits, low=1, high=64)
            q = full_scale / 2.0**bits
        for k, v in (("q", q), ("full_scale", full_scale), ("bits", bits), ("mode", mode)):
            object.__setattr__(self, k, v)

    def __call__(self, v):
        return quantize(v, self.q, self.mode)


def quantize(v, q, mode="round"):
    """``q * floor(v/q + 1/2)`` (``mode="round"``) or ``q * floor(v/q)`` (``"floor"``);
    ``q = 0`` returns ``v`` unchanged.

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
    v = np.asarray(v, dtype=float)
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
    """Position sensor: optional quantizer and optional noise, ``y_m = q(y + n)``."""

    quantizer: Quantizer | None = None
    noise: Noise | None = None

    def __post_init__(self):
        if self.quantizer is not None and not isinstance(self.quantizer, Quantizer):
            raise TypeError(f"quantizer must be a clegg.Quantizer, got {type(self.quantizer).__name__}")
        if self.noise is not None and not isinstance(self.noise, Noise):
            raise TypeError(f"noise must be a clegg.Noise, got {type(self.noise).__name__}")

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
