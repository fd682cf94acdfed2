"""Uncertain loops: distributions of plant and sensor parameters, and the loop of each sample.

A ``Distribution`` is a small picklable description (``normal``, ``uniform``, ``lognormal``,
``fixed``), absolute or relative to the nominal value (``relative=True``: the drawn number
multiplies the nominal one). An ``Uncertainty`` assigns distributions to

=================== ============================================================= ============
``gain``            factor on the plant (nominal 1)                               > 0
``mass``            mass ``m`` of a recognised plant form (see below)             > 0
``resonance_hz``    ``f0 = sqrt(k/m_nom) / (2 pi)`` in Hz: the stiffness          > 0
``damping``         ``zeta = c / (2 sqrt(k m_nom))``: the damper                  >= 0
``q``               quantizer step (plant output unit; 0: none)                   >= 0
``noise_level``     sensor noise std (gaussian) or max amplitude (uniform)        >= 0
=================== ============================================================= ============

and, per sample, a noise seed of its own (``noise_seed="per-sample"``, the default) or the
loop's (``"fixed"``).

Recognised plant forms (read from the plant's transfer function, normalised to a monic
denominator; anything else is refused unless ``plant=`` gives a callable):

* ``1/(m s^2)`` times a gain: numerator ``b``, denominator ``s^2`` (``m = 1/b``, ``b > 0``);
  ``mass`` and ``gain`` may vary (there is no resonance or damping to vary).
* ``1/(m s^2 + c s + k)``: numerator ``b > 0``, denominator ``s^2 + a1 s + a0`` with
  ``a0 > 0``, ``a1 >= 0`` (``m = 1/b``, ``c = a1/b``, ``k = a0/b`` in the plant's own units:
  an actuator gain is folded into ``m``, ``c`` and ``k``). ``resonance_hz`` and ``damping``
  are the nominal-mass values, i.e. they set the spring ``k = m_nom (2 pi f0)^2`` and the
  damper ``c = 2 zeta (2 pi f0) m_nom``; a mass change keeps ``k`` and ``c`` (a payload on the
  same flexure), so it also moves the resonance, as ``f0 sqrt(m_nom/m)``.

A sampled plant is rebuilt as the transfer function ``gain / (m s^2 + c s + k)`` (python-control
``tf``); with every factor exactly 1 its coefficients are exactly the nominal ones. With only
``gain`` uncertain the loop's own realization is scaled. ``plant=f`` takes a picklable callable
(a module-level function, so that worker processes can run it) mapping the sample's drawn values
(a dict, including those of ``params``) to a plant; ``gain`` still multiplies its result.

Samples are reproducible: parameter ``name`` of sample ``i`` is drawn from
``numpy.random.default_rng(SeedSequence([seed, i, crc32(name)]))``, so a sample never depends on
the number of samples, the chunking, the workers or the order in which samples run, and adding a
parameter does not change the draws of the others. A draw outside the parameter's domain (a
normal's tail below 0) is redrawn from the same stream: a normal on a positive parameter is
truncated there.
"""
from __future__ import annotations

import hashlib
import inspect
import math
import zlib
from dataclasses import dataclass, field, replace

import control
import numpy as np

from .. import _validate as V
from ..loop import Loop
from ..lti import abcd
from ..sensor import Noise, Quantizer
from .kinds import KINDS

#: Parameters with a built-in meaning: name -> (lowest value, value allowed at the bound).
BUILTIN = {"gain": (0.0, False), "mass": (0.0, False), "resonance_hz": (0.0, False), "damping": (0.0, True),
           "q": (0.0, True), "noise_level": (0.0, True)}
PLANT_PARAMS = ("mass", "resonance_hz", "damping")
NOISE_SEED_POLICIES = ("per-sample", "fixed")
#: Redraws allowed for a value outside its parameter's domain before the distribution is refused.
MAX_REDRAWS = 1000


@dataclass(frozen=True)
class Distribution:
    """A distribution of one parameter.

    Use the factories ``Distribution.normal(mean, std)``, ``.uniform(low, high)``,
    ``.lognormal(median, sigma)``, ``.fixed(value)``.

    Parameters
    ----------
    kind : {"normal", "uniform", "lognormal", "fixed"}
    params : tuple of float
        ``normal``: ``(mean, std)``; ``uniform``: ``(low, high)``; ``lognormal``: ``(median,
        sigma)`` (``median * exp(sigma z)``, z standard normal); ``fixed``: ``(value,)``.
    relative : bool
        The drawn number multiplies the parameter's nominal value (e.g. ``normal(1, 0.05,
        relative=True)``: 5 % standard deviation around the nominal).
    """

    kind: str
    params: tuple
    relative: bool = False

    def __post_init__(self):
        V.choice("kind", self.kind, set(KINDS))
        names = KINDS[self.kind]
        if isinstance(self.params, (str, bytes)) or not hasattr(self.params, "__len__") \
                or len(self.params) != len(names):
            raise ValueError(f"{self.kind}: needs the parameters ({', '.join(names)}), got {self.params!r}")
        p = tuple(V.real_scalar(n, v) for n, v in zip(names, self.params))
        V.boolean("relative", self.relative)
        if self.kind == "normal":
            V.real_scalar("std", p[1], nonnegative=True)
        elif self.kind == "uniform" and p[1] < p[0]:
            raise ValueError(f"uniform: high must be >= low, got low={p[0]!r}, high={p[1]!r}")
        elif self.kind == "lognormal":
            V.real_scalar("median", p[0], positive=True)
            V.real_scalar("sigma", p[1], nonnegative=True)
        object.__setattr__(self, "params", p)

    @classmethod
    def normal(cls, mean, std, relative=False):
        """Normal distribution ``N(mean, std^2)``.

        Parameters
        ----------
        mean : float
            Mean, in the parameter's unit (or a factor of the nominal, with ``relative``).
        std : float
            Standard deviation, same unit, >= 0.
        relative : bool
            The drawn number multiplies the parameter's nominal value (else it replaces it).

        Returns
        -------
        Distribution
        """
        return cls("normal", (mean, std), relative)

    @classmethod
    def uniform(cls, low, high, relative=False):
        """Uniform distribution on ``[low, high]``.

        Parameters
        ----------
        low, high : float
            Bounds, in the parameter's unit (or factors of the nominal, with ``relative``);
            ``high >= low``.
        relative : bool
            The drawn number multiplies the parameter's nominal value (else it replaces it).

        Returns
        -------
        Distribution
        """
        return cls("uniform", (low, high), relative)

    @classmethod
    def lognormal(cls, median, sigma, relative=False):
        """Log-normal distribution ``median * exp(sigma z)``, ``z`` standard normal.

        Parameters
        ----------
        median : float
            Median, > 0, in the parameter's unit (or a factor of the nominal, with ``relative``).
        sigma : float
            Standard deviation of the logarithm (dimensionless), >= 0.
        relative : bool
            The drawn number multiplies the parameter's nominal value (else it replaces it).

        Returns
        -------
        Distribution
        """
        return cls("lognormal", (median, sigma), relative)

    @classmethod
    def fixed(cls, value, relative=False):
        """A fixed value (no spread).

        Parameters
        ----------
        value : float
            The value, in the parameter's unit (or a factor of the nominal, with ``relative``).
        relative : bool
            The drawn number multiplies the parameter's nominal value (else it replaces it).

        Returns
        -------
        Distribution
        """
        return cls("fixed", (value,), relative)

    def draw(self, rng):
        """One number from ``rng`` (a ``numpy.random.Generator``); ``fixed`` draws nothing.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the draw.

        Returns
        -------
        float
            Before ``relative`` scaling.
        """
        a = self.params
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "lognormal":
            return float(a[0] * math.exp(a[1] * rng.standard_normal()))
        return a[0]

    def support(self):
        """``(lowest, highest)`` value a draw can take (before ``relative`` scaling)."""
        a = self.params
        if self.kind == "normal":
            return (-math.inf, math.inf) if a[1] > 0 else (a[0], a[0])
        if self.kind == "uniform":
            return a
        if self.kind == "lognormal":
            return (0.0, math.inf) if a[1] > 0 else (a[0], a[0])
        return (a[0], a[0])

    def to_dict(self):
        return {"dist": self.kind, **dict(zip(KINDS[self.kind], self.params)), "relative": self.relative}

    @classmethod
    def from_dict(cls, d, name="distribution"):
        """From ``{"dist": kind, <its parameters>, "relative": bool}`` (the study-file form).

        Parameters
        ----------
        d : dict or Distribution
            The study-file form (a ``Distribution`` is returned as is).
        name : str
            Name used in error messages.

        Returns
        -------
        Distribution
        """
        if isinstance(d, Distribution):
            return d
        if not isinstance(d, dict) or "dist" not in d:
            raise TypeError(f"{name} must be a clegg.Distribution or a dict with 'dist' (one of "
                            f"{', '.join(KINDS)}), got {d!r}")
        kind = V.choice(f"{name}.dist", d["dist"], set(KINDS))
        want = KINDS[kind]
        extra = set(d) - set(want) - {"dist", "relative"}
        missing = [k for k in want if k not in d]
        if extra or missing:
            raise ValueError(f"{name}: a {kind} distribution takes {', '.join(want)} (and relative), "
                             f"got {sorted(k for k in d if k != 'dist')}")
        return cls(kind, tuple(d[k] for k in want), d.get("relative", False))


def _dist(name, d):
    if d is None:
        return None
    try:
        return Distribution.from_dict(d, f"uncertainty.{name}")
    except (TypeError, ValueError) as exc:
        msg = str(exc)
        raise type(exc)(msg if msg.startswith(f"uncertainty.{name}") else f"uncertainty.{name}: {msg}") from None


def _callable_key(fn):
    """What identifies a plant callable in a result folder's manifest: its qualified name and a
    hash of its source (where Python can find it)."""
    name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', type(fn).__name__)}"
    try:
        src = inspect.getsource(fn)
    except (OSError, TypeError):
        src = ""
    return {"callable": name, "source_sha256": hashlib.sha256(src.encode()).hexdigest()[:16] if src else None}


@dataclass(frozen=True)
class Uncertainty:
    """The spread of a loop's plant and sensor (see the module docs for the parameters).

    Parameters
    ----------
    gain, mass, resonance_hz, damping, q, noise_level : Distribution or dict, optional
        Distributions of the built-in parameters (a dict is the study-file form
        ``{"dist": "normal", "mean": 1.0, "std": 0.05, "relative": True}``).
    noise_seed : {"per-sample", "fixed"}
        Each sample gets its own noise seed (drawn like a parameter), or all keep the loop's.
    noise_kind : {"gaussian", "uniform"}, optional
        Noise of a loop that has none, when ``noise_level`` is uncertain (default gaussian).
    plant : callable, optional
        A plant factory ``plant(values) -> plant`` for plants outside the recognised forms;
        ``values`` is a dict holding the drawn ``params`` by name (and the drawn built-in ones).
        ``gain`` still multiplies its result. Must be picklable (a module-level function) to run
        in worker processes; a lambda is fine in this process.
    params : dict, optional
        Distributions of the factory's own parameters, by names of their own (not the built-in
        ones: ``mass``, ``resonance_hz`` and ``damping`` belong to the recognised forms).

    Examples
    --------
    A plant of any form, with its own uncertain parameters (``examples/own_plant.py``):

    >>> import math, control, clegg
    >>> def two_mass(values):            # resonance in Hz, load position per force
    ...     w = 2 * math.pi * values["f_res_hz"]
    ...     return control.tf([w * w], [1.0, 2 * values["zeta"] * w, w * w, 0.0, 0.0])
    >>> D = clegg.Distribution
    >>> unc = clegg.Uncertainty(plant=two_mass, params={"f_res_hz": D.normal(300.0, 15.0),
    ...                                                 "zeta": D.uniform(0.01, 0.04)})
    >>> sorted(unc.distributions())
    ['f_res_hz', 'zeta']
    """

    gain: Distribution | None = None
    mass: Distribution | None = None
    resonance_hz: Distribution | None = None
    damping: Distribution | None = None
    q: Distribution | None = None
    noise_level: Distribution | None = None
    noise_seed: str = "per-sample"
    noise_kind: str | None = None
    plant: object = None
    params: tuple = field(default=())

    def __post_init__(self):
        for name in BUILTIN:
            object.__setattr__(self, name, _dist(name, getattr(self, name)))
        V.choice("noise_seed", self.noise_seed, set(NOISE_SEED_POLICIES))
        if self.noise_kind is not None:
            V.choice("noise_kind", self.noise_kind, {"gaussian", "uniform"})
        if self.plant is not None and not callable(self.plant):
            raise TypeError(f"uncertainty.plant must be a callable values -> plant, got {type(self.plant).__name__}")
        ps = self.params
        items = ps.items() if isinstance(ps, dict) else ps
        try:
            items = sorted((str(k), v) for k, v in items)
        except (TypeError, ValueError):
            raise TypeError(f"uncertainty.params must be a dict name -> Distribution, got {ps!r}") from None
        out = []
        for k, v in items:
            if k in PLANT_PARAMS:
                raise ValueError(f"uncertainty.params: {k!r} is a parameter of the recognised plant forms; give "
                                 f"the factory's parameter a name of its own (e.g. {k + '_f'!r})")
            if k in BUILTIN or k == "noise_seed":
                raise ValueError(f"uncertainty.params: {k!r} is a built-in parameter; give it as {k}=")
            out.append((k, _dist(f"params.{k}", v)))
        if out and self.plant is None:
            raise ValueError(f"uncertainty.params ({', '.join(k for k, _ in out)}) need plant= (a callable "
                             "values -> plant that uses them)")
        if self.plant is not None and any(getattr(self, p) is not None for p in PLANT_PARAMS):
            raise ValueError("uncertainty: with plant= the callable defines the plant; mass, resonance_hz and "
                             "damping belong to the recognised plant forms: give the callable's parameters in "
                             "params= under names of their own (e.g. params={'f_res_hz': ...})")
        object.__setattr__(self, "params", tuple(out))

    def distributions(self):
        """``{name: Distribution}`` of every uncertain parameter, built-in ones first."""
        d = {k: getattr(self, k) for k in BUILTIN if getattr(self, k) is not None}
        d.update(dict(self.params))
        return d

    def to_dict(self):
        return {**{k: v.to_dict() for k, v in self.distributions().items()}, "noise_seed": self.noise_seed,
                "noise_kind": self.noise_kind, "plant": None if self.plant is None else _callable_key(self.plant),
                "params": sorted(k for k, _ in self.params)}

    @classmethod
    def from_dict(cls, d):
        """From the study-file form: ``{name: {"dist": ...}, "noise_seed": ..., "noise_kind": ...}``.

        Parameters
        ----------
        d : dict
            Parameter name to distribution (a ``Distribution`` or its dict form), and optionally
            ``noise_seed`` and ``noise_kind``; ``None`` values are left out.

        Returns
        -------
        Uncertainty
        """
        keys = set(BUILTIN) | {"noise_seed", "noise_kind"}
        if not isinstance(d, dict):
            raise TypeError(f"uncertainty must be a dict name -> distribution, got {d!r}")
        bad = set(d) - keys
        if bad:
            raise ValueError(f"uncertainty: unknown parameter(s) {sorted(bad)} (allowed: {', '.join(sorted(keys))})")
        return cls(**{k: v for k, v in d.items() if v is not None})


# ------------------------------------------------------------------ the nominal loop and its samples
@dataclass(frozen=True)
class PlantForm:
    """A recognised plant form: ``"mass"`` (``b / s^2``) or ``"second-order"``
    (``b / (s^2 + a1 s + a0)``), coefficients of the monic denominator."""

    kind: str
    b: float
    a1: float = 0.0
    a0: float = 0.0

    @property
    def mass(self):
        return 1.0 / self.b

    @property
    def resonance_hz(self):
        return math.sqrt(self.a0) / (2 * math.pi)

    @property
    def damping(self):
        return self.a1 / (2 * math.sqrt(self.a0))


#: Coefficients of the plant's transfer function below this (relative to the largest numerator
#: coefficient, or absolute for the denominator's a1, a0) count as zero (round-off of ss -> tf).
_ZERO_REL = 1e-9
_ZERO_ABS = 1e-12


def plant_form(plant):
    """The recognised form of a plant (``PlantForm``), or ``None`` (see the module docs)."""
    A, B, C, D = abcd(plant)
    if A.shape[0] != 2:
        return None
    tf = control.ss2tf(A, B, C, D)
    num = np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float)
    if den.size != 3 or den[0] == 0:
        return None
    num, den = num / den[0], den / den[0]
    b = float(num[-1])
    if not b > 0 or np.any(np.abs(num[:-1]) > _ZERO_REL * abs(b)):
        return None
    a1, a0 = (0.0 if abs(x) <= _ZERO_ABS else float(x) for x in den[1:])
    if a1 == 0.0 and a0 == 0.0:
        return PlantForm("mass", b)
    if a0 > 0 and a1 >= 0:
        return PlantForm("second-order", b, a1, a0)
    return None


def _check_domain(name, dist, nominal):
    """Refuse a distribution whose draws fall mostly outside the parameter's domain."""
    low, closed = BUILTIN.get(name, (-math.inf, True))
    lo, hi = dist.support()
    scale = nominal if dist.relative else 1.0
    lo, hi = sorted((lo * scale, hi * scale))
    centre = {"normal": dist.params[0], "uniform": 0.5 * sum(dist.params), "lognormal": dist.params[0],
              "fixed": dist.params[0]}[dist.kind] * scale
    ok = centre > low or (closed and centre == low)
    if dist.kind in ("uniform", "fixed"):
        ok = lo > low or (closed and lo == low)
    if not ok:
        need = f"{'>=' if closed else '>'} {low:g}"
        raise ValueError(f"uncertainty.{name}: {dist.kind}{dist.params}{' relative' if dist.relative else ''} "
                         f"gives values outside {name} {need} (nominal {nominal:g})")


@dataclass(frozen=True)
class Nominal:
    """What samples are built from: the nominal loop and its recognised plant form."""

    loop: Loop
    form: PlantForm | None
    values: dict

    @classmethod
    def of(cls, loop, unc):
        if not isinstance(loop, Loop):
            raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
        if not isinstance(unc, Uncertainty):
            raise TypeError(f"uncertainty must be a clegg.Uncertainty, got {type(unc).__name__}")
        form = plant_form(loop.plant)
        wanted = [p for p in PLANT_PARAMS if getattr(unc, p) is not None]
        if wanted and unc.plant is None:
            if form is None:
                raise ValueError(f"uncertainty.{wanted[0]}: the plant is not of a recognised form (1/(m s^2) or "
                                 "1/(m s^2 + c s + k), times a gain); give a plant factory and its parameters "
                                 "under names of their own: Uncertainty(plant=f, params={'f_res_hz': "
                                 "Distribution.normal(300, 15)}) with f(values) -> plant reading "
                                 "values['f_res_hz'] (examples/own_plant.py)")
            if form.kind == "mass" and wanted != ["mass"]:
                other = [p for p in wanted if p != "mass"][0]
                raise ValueError(f"uncertainty.{other}: the plant 1/(m s^2) has no resonance or damping; only gain "
                                 "and mass can vary")
        nz = loop.sensor.noise
        if unc.noise_kind is not None and nz is not None:
            raise ValueError(f"uncertainty.noise_kind: the loop's sensor noise (kind {nz.kind!r}) and noise_kind="
                             f"{unc.noise_kind!r} both set the kind of the noise; noise_kind is for a sensor without "
                             "noise: give one of them")
        if not unc.distributions() and (nz is None or unc.noise_seed == "fixed"):
            raise ValueError("uncertainty: nothing varies (no distribution is given"
                             + ("" if nz is None else " and the noise seed is fixed")
                             + "): every sample would be the nominal loop; give at least one of "
                             f"{', '.join(BUILTIN)} (or params= with plant=)")
        values = {"gain": 1.0, "q": loop.sensor.q, "noise_level": 0.0 if nz is None else nz.level}
        if form is not None:
            values["mass"] = form.mass
            if form.kind == "second-order":
                values["resonance_hz"], values["damping"] = form.resonance_hz, form.damping
        for name, dist in unc.distributions().items():
            nominal = values.get(name, 1.0)
            if dist.relative and name in BUILTIN and nominal == 0:
                raise ValueError(f"uncertainty.{name}: relative to a nominal {name} of 0; give an absolute "
                                 "distribution (relative=False)")
            if name in BUILTIN:
                _check_domain(name, dist, nominal)
        return cls(loop, form, values)


def _stream(seed, index, name):
    return np.random.default_rng(np.random.SeedSequence([seed, index, zlib.crc32(name.encode())]))


def draw(unc, nominal, seed, index):
    """The drawn values of sample ``index`` (a dict name -> value; ``noise_seed`` an int if drawn).

    Relative draws are returned as the factor times the nominal value; ``factors`` (the second
    value returned) keeps the factor itself, so that a factor of exactly 1 rebuilds the nominal
    plant exactly.
    """
    values, factors = {}, {}
    for name, dist in unc.distributions().items():
        rng = _stream(seed, index, name)
        nom = nominal.values.get(name, 1.0)
        low, closed = BUILTIN.get(name, (-math.inf, True))
        for _ in range(MAX_REDRAWS):
            x = dist.draw(rng)
            v = x * nom if dist.relative else x
            if v > low or (closed and v == low):
                break
        else:
            raise ValueError(f"uncertainty.{name}: {MAX_REDRAWS} draws in a row fell outside its domain")
        values[name] = v
        if name in BUILTIN:
            factors[name] = x if dist.relative else (v / nom if nom != 0 else math.nan)
    has_noise = nominal.loop.sensor.noise is not None or unc.noise_level is not None
    if has_noise and unc.noise_seed == "per-sample":
        values["noise_seed"] = int(_stream(seed, index, "noise_seed").integers(0, 2**63 - 1))
    return values, factors


def _plant_of(form, values, factors):
    """``gain / (m s^2 + c s + k)`` of a sample, from the nominal coefficients and the factors."""
    fm = factors.get("mass", 1.0)
    b = form.b / fm
    if form.kind == "mass":
        return control.tf([b], [1.0, 0.0, 0.0])
    fw = factors.get("resonance_hz", 1.0)
    a0 = form.a0 * fw * fw / fm
    if "damping" in factors and form.damping == 0:  # absolute damping around an undamped nominal
        a1 = 2 * values["damping"] * fw * math.sqrt(form.a0) / fm
    else:
        a1 = form.a1 * factors.get("damping", 1.0) * fw / fm
    return control.tf([b], [1.0, a1, a0])


def sample_loop(unc, nominal, values, factors):
    """The loop of one sample (drawn ``values`` and ``factors`` from ``draw``)."""
    loop = nominal.loop
    changes = {}
    if unc.plant is not None:
        try:
            plant = unc.plant(dict(values))
        except KeyError as exc:  # the factory reads a value that is not drawn
            raise ValueError(f"uncertainty.plant({values}) failed: it reads {exc}, which is not among the drawn "
                             f"values ({', '.join(values)}); give its distribution in params=") from exc
        except Exception as exc:  # the user's function: say whose it is
            raise ValueError(f"uncertainty.plant({values}) failed: {exc}") from exc
        from ..lti import LinearBlock
        try:
            LinearBlock.of(plant, "plant")
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"uncertainty.plant({values}) must return a plant: {str(exc).splitlines()[0]}") from None
        changes["plant"] = plant
    elif any(p in factors for p in PLANT_PARAMS):
        changes["plant"] = _plant_of(nominal.form, values, factors)
    if "gain" in values:  # the gain is a factor itself (nominal 1)
        changes["plant"] = values["gain"] * changes.get("plant", loop.plant)
    s = loop.sensor
    qz, nz = s.quantizer, s.noise
    if "q" in values:
        q = values["q"]
        qz = (Quantizer(q=q) if q > 0 else None) if qz is None else qz.with_(q=q)
    if "noise_level" in values or "noise_seed" in values:
        kind = nz.kind if nz is not None else (unc.noise_kind or "gaussian")
        level = values.get("noise_level", 0.0 if nz is None else nz.level)
        seed = values.get("noise_seed", 0 if nz is None else nz.seed)
        nz = Noise(kind, level, seed) if nz is None else replace(nz, level=level, seed=seed)
    if qz is not s.quantizer or nz is not s.noise:
        changes["sensor"] = replace(s, quantizer=qz, noise=nz)
    return loop.with_(**changes) if changes else loop
