"""Sensor model (SPEC section 6): ``y_m = q(y + n)``.

``q`` is a rounding quantizer ``q(v) = Q floor(v/Q + 1/2)`` (not round-half-even)
and ``n`` seeded sensor noise. Lengths are in the plant's output unit (m for the
paper's systems).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as V

NOISE_KINDS = {"none": 0, "gaussian": 1, "uniform": 2}
QUANTIZER_MODES = ("round", "floor")


@dataclass(frozen=True)
class Quantizer:
    """Quantizer with step ``q``, or ``range / 2**bits``: rounding (SPEC section 6) or truncating.

    Parameters
    ----------
    q : float, optional
        Quantization step (resolution). ``0`` means no quantization.
    range : float, optional
        Measurement range; with ``bits`` gives ``q = range / 2**bits``.
    bits : int, optional
        Number of bits, >= 1.
    mode : {"round", "floor"}
        ``"round"``: ``Q floor(v/Q + 1/2)`` (the paper's quantizer, error within +-Q/2);
        ``"floor"``: ``Q floor(v/Q)``, a truncating encoder (error in [0, Q), mean Q/2).

    Examples
    --------
    >>> Quantizer(range=5000e-6, bits=9).q
    9.765625e-06
    """

    q: float | None = None
    range: float | None = None
    bits: int | None = None
    mode: str = "round"

    def __post_init__(self):
        V.choice("mode", self.mode, set(QUANTIZER_MODES))
        if self.q is not None:
            if self.range is not None or self.bits is not None:
                raise ValueError("Quantizer: give either q, or range and bits, not both "
                                 f"(got q={self.q!r}, range={self.range!r}, bits={self.bits!r})")
            object.__setattr__(self, "q", V.real_scalar("q", self.q, nonnegative=True))
        else:
            if self.range is None or self.bits is None:
                raise ValueError("Quantizer needs q, or both range and bits "
                                 f"(got range={self.range!r}, bits={self.bits!r})")
            r = V.real_scalar("range", self.range, positive=True)
            b = V.integer("bits", self.bits, low=1, high=64)
            object.__setattr__(self, "range", r)
            object.__setattr__(self, "bits", b)
            object.__setattr__(self, "q", r / 2.0**b)

    def __call__(self, v):
        return quantize(v, self.q, self.mode)


def quantize(v, q, mode="round"):
    """``q * floor(v/q + 1/2)`` (``mode="round"``) or ``q * floor(v/q)`` (``"floor"``);
    ``q = 0`` returns ``v`` unchanged."""
    V.choice("mode", mode, set(QUANTIZER_MODES))
    v = np.asarray(v, dtype=float)
    if q == 0:
        return v.copy()
    if mode == "floor":
        return q * np.floor(v / q)
    return q * np.floor(v / q + 0.5)


@dataclass(frozen=True)
class Noise:
    """Seeded sensor noise.

    Parameters
    ----------
    kind : {"gaussian", "uniform"}
        White Gaussian with standard deviation ``level``, or uniform on
        ``[-level, level]`` (``level`` is the maximum amplitude).
    level : float
        Standard deviation (gaussian) or maximum amplitude (uniform), >= 0.
    seed : int
        Seed; the same seed gives the same sequence in every run and batch.
    """

    kind: str = "gaussian"
    level: float = 0.0
    seed: int = 0

    def __post_init__(self):
        V.choice("kind", self.kind, set(NOISE_KINDS) - {"none"})
        object.__setattr__(self, "level", V.real_scalar("level", self.level, nonnegative=True))
        object.__setattr__(self, "seed", V.integer("seed", self.seed, low=0, high=2**63 - 1))


def white_noise(sigma, seed=0):
    """White Gaussian sensor noise with standard deviation ``sigma``."""
    return Noise("gaussian", sigma, seed)


def uniform_noise(max_amplitude, seed=0):
    """White uniform sensor noise on ``[-max_amplitude, max_amplitude]``."""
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
        """Noise std or maximum amplitude, 0 without noise."""
        return 0.0 if self.noise is None else float(self.noise.level)

    @property
    def is_ideal(self) -> bool:
        return self.q == 0 and self.noise_level == 0
