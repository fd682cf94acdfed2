"""Controller synthesis: search the CgLp-PID's free parameters for the smallest worst S_sigma.

``synthesize`` designs a CgLp-PID (``design_cglp_pid``) for the requested crossover and phase
margin at every point of a grid (or a seeded Latin hypercube) over the reset coefficient
``gamma``, the CgLp's share of the phase lead ``cglp_share``, the PI corner factor ``wi_factor``
and the CgLp lead-pole factor ``wf_factor``, each with every time-regularization safety factor
``k`` (``TimeRegularization.from_crossover(fc_hz, k)``, ``k = 0``: none). The stages:

1. *design and predict* (cheap, per design): ``design_cglp_pid`` (a design that cannot meet the
   request is infeasible, its reason kept), the SIDF margins (``loop_margins``: gain margin and
   ``|S_DF|`` peak bounds), and the ideal-sensor worst S_sigma over ``freqs_hz`` predicted by
   ``closed_loop_hosidf``, with the band law (``degraded_band``) telling how much of
   ``freqs_hz`` quantization is predicted to degrade;
2. *certify* in the order of the prediction: ``hbeta`` on the sampled loop, else
   ``theta_n_test`` (``certificate=``), until enough certified designs are found;
3. *simulate* the most promising ``n_simulate`` candidates (design x k) and the starting design
   (``design_cglp_pid`` with its defaults, no time regularization) in one batched
   ``pseudo_sensitivity`` run with the sensor's quantizer and noise;
4. *refine* (``refine=True``): one round of neighbours of the best simulated candidate, predicted,
   certified and simulated the same way.

The reset law is fixed (the loop's zero-crossing law with its time regularization); a search
over several laws adds one more axis to ``_space`` and one keyword to ``_loop_for``.
"""
from __future__ import annotations

import itertools
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..lti import abcd, as_ss
from ..results import TableResult

__all__ = ["synthesize", "SynthesisResult", "SynthesisWarning"]

#: The chosen candidate must lower the worst simulated S_sigma of the starting design by at least
#: this much (dB) to count as an improvement (``SynthesisResult.improved``); the spread of a
#: quantized loop's per-period maxima is about 1.5 dB at a point, over several points far less.
MIN_IMPROVEMENT_DB = 0.5
#: Default grid.
DEFAULT_GRID = {"gamma": (-0.4, 0.0, 0.4), "cglp_share": (0.2, 0.5, 0.8), "wi_factor": (4.0, 10.0),
                "wf_factor": (10.0,), "k": (0.0, 2.5)}
#: Parameters searched, in the order of a candidate's row.
PARAMS = ("gamma", "cglp_share", "wi_factor", "wf_factor", "k")
#: ``design_cglp_pid``'s defaults: the starting design.
START = {"gamma": 0.0, "cglp_share": 0.5, "wi_factor": 10.0, "wf_factor": 10.0, "k": 0.0}
CERTIFICATES = ("hbeta", "theta_n", "any")


class SynthesisWarning(UserWarning):
    """A synthesis that does not improve on its starting design, or whose chosen loop is doubtful."""


@dataclass(frozen=True)
class SynthesisResult(TableResult):
    """Outcome of ``synthesize``.

    Every candidate is a row (``rows()``): its parameters (``gamma``, ``cglp_share``,
    ``wi_factor``, ``wf_factor``, ``k``), ``origin`` ("start", "grid", "lhs" or "refine"),
    ``status`` ("infeasible", "predicted" or "simulated"), ``reason`` (why infeasible, "" else),
    the SIDF numbers ``fc_hz`` (Hz), ``pm_deg``, ``gm_db``, ``ms`` (peak of ``|S_DF|``),
    ``predicted_db`` (ideal-sensor worst S_sigma over ``freqs_hz`` by ``closed_loop_hosidf``, dB),
    ``prediction_valid`` (every point of that prediction is the loop's two-reset steady state,
    ``ClosedLoopHOSIDF.valid``; where the loop resets more often the prediction is only a ranking),
    ``band_fraction`` (share of ``freqs_hz`` inside the band-law degraded band), ``certificate``
    ("hbeta", "theta_n", "none" or "unchecked"), and, only where ``status == "simulated"``,
    ``objective_db`` (worst simulated S_sigma over ``freqs_hz``, dB; NaN where not simulated,
    ``inf`` where the simulation diverged) and ``converged``; ``pareto`` marks the Pareto front.

    Attributes
    ----------
    candidates : list of dict
        The rows, the starting design first.
    chosen : int or None
        Row of the best feasible simulated candidate (None: no candidate is feasible).
    start : int
        Row of the starting design (``design_cglp_pid`` defaults, no time regularization).
    objective_db, start_objective_db : float
        Worst simulated S_sigma (dB) over ``freqs_hz`` of the chosen and of the starting design.
    improvement_db : float
        ``start_objective_db - objective_db`` (dB; positive is better).
    improved : bool
        Whether the chosen candidate beats the start by at least ``min_improvement_db``; also
        ``bool(result)``. When False, ``controller`` and ``loop`` are still the best feasible
        candidate's, and ``message`` says that it is no improvement.
    message : str
        The outcome, one sentence.
    controller : ResetController or None
        The chosen controller; ``loop`` the chosen loop (with its time regularization).
    plant : control.TransferFunction
        The plant.
    sensor : Sensor
        The sensor of every simulation.
    time_regularization : TimeRegularization or None
        The chosen loop's.
    start_controller : ResetController or None
        The starting design's controller.
    pareto : list of int
        Rows of the Pareto front among the feasible simulated candidates: objective_db vs ms
        (both smaller is better; the phase margin is the request, met by every design).
    freqs_hz : ndarray
        The objective's frequencies in Hz.
    request : dict
        The request (``fc_hz``, ``pm_deg``, ``amplitude``, bounds, settings).
    counts : dict
        Candidates ``total``, ``infeasible``, ``predicted`` (feasible by the prediction),
        ``certified`` checks run, ``simulated``.
    seconds : dict
        Wall time (s) of the stages ``predict``, ``certify``, ``simulate``, ``total``.
    min_improvement_db : float
        The threshold of ``improved`` (dB).
    """

    candidates: list
    chosen: int | None
    start: int
    objective_db: float
    start_objective_db: float
    improvement_db: float
    improved: bool
    message: str
    controller: object = field(default=None, repr=False)
    plant: object = field(default=None, repr=False)
    sensor: object = field(default=None, repr=False)
    time_regularization: object = field(default=None, repr=False)
    start_controller: object = field(default=None, repr=False)
    pareto: list = field(default_factory=list)
    freqs_hz: np.ndarray = field(default=None, repr=False)
    request: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    min_improvement_db: float = MIN_IMPROVEMENT_DB

    _headline = ("improved", "objective_db", "start_objective_db", "improvement_db", "counts")

    def __bool__(self):
        return bool(self.improved)

    @property
    def loop(self):
        """The chosen loop (``clegg.Loop``: plant, controller, ``fs``, sensor and its time
        regularization), or None."""
        if self.controller is None:
            return None
        from ..loop import Loop
        return Loop(self.plant, self.controller, self.request["fs"], self.sensor, self.time_regularization,
                    reset_coordinates=self.request.get("reset_coordinates", "tustin"),
                    delay=self.request.get("delay", 0))

    @property
    def chosen_params(self):
        """The chosen candidate's parameters (dict), or None."""
        return None if self.chosen is None else {p: self.candidates[self.chosen][p] for p in PARAMS}

    def _summary_size(self):
        return f"{len(self.candidates)} candidates, {self.counts.get('simulated', 0)} simulated"

    def _summary_lines(self):
        out = [self.message]
        if self.chosen is not None:
            out.append("chosen: " + ", ".join(f"{p} = {v:g}" for p, v in self.chosen_params.items()))
        out.append(f"Pareto front (objective_db vs ms): rows {self.pareto}")
        return out

    def rows(self):
        return [dict(c) for c in self.candidates]

    def to_dict(self):
        return {"candidates": self.rows(), "chosen": self.chosen, "start": self.start,
                "objective_db": self.objective_db, "start_objective_db": self.start_objective_db,
                "improvement_db": self.improvement_db, "improved": self.improved, "message": self.message,
                "pareto": list(self.pareto), "freqs_hz": np.asarray(self.freqs_hz).tolist(), "request": self.request,
                "counts": self.counts, "seconds": self.seconds, "min_improvement_db": self.min_improvement_db}

    def plot(self, ax=None, title=None):
        """Every candidate's predicted (open) and simulated (filled) worst S_sigma against its
        ``|S_DF|`` peak, the Pareto front joined, the start and the chosen marked; returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
        title : str, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import figure_axes
        fig, ax = figure_axes(ax, (6.4, 4.4))
        ok = [c for c in self.candidates if c["status"] != "infeasible"]
        ax.scatter([c["ms"] for c in ok], [c["predicted_db"] for c in ok], facecolors="none", edgecolors="0.5",
                   label="predicted (ideal sensor)")
        sim = [c for c in self.candidates if c["status"] == "simulated" and np.isfinite(c["objective_db"])]
        ax.scatter([c["ms"] for c in sim], [c["objective_db"] for c in sim], color="C0", label="simulated")
        front = sorted((self.candidates[i] for i in self.pareto), key=lambda c: c["ms"])
        if front:
            ax.plot([c["ms"] for c in front], [c["objective_db"] for c in front], "C0-", lw=1, label="Pareto front")
        s = self.candidates[self.start]
        if np.isfinite(s.get("objective_db", np.nan)):
            ax.plot(s["ms"], s["objective_db"], "ks", ms=8, mfc="none", label="start")
        if self.chosen is not None:
            c = self.candidates[self.chosen]
            ax.plot(c["ms"], c["objective_db"], "r*", ms=12, label="chosen")
        ax.set_xlabel("peak of |S_DF| (ratio)")
        ax.set_ylabel("worst S_sigma over the band (dB)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(title or self.message[:80], fontsize=9)
        return fig


# ----------------------------------------------------------------------------- the search space
def _values(name, value, **checks):
    vals = V.unique(name, V.reals(name, value, what="numbers", **checks))
    if not vals:
        raise ValueError(f"{name} must not be empty")
    return [float(v) for v in vals]


def _space(gamma, cglp_share, wi_factor, wf_factor, k, sampling, n_samples, seed):
    """The candidates' parameters (list of dict) with their origin."""
    axes = {"gamma": _values("gamma", gamma, low=-1.0, high=1.0), "cglp_share": _values("cglp_share", cglp_share,
                                                                                         low=0.0, high=1.0),
            "wi_factor": _values("wi_factor", wi_factor, positive=True),
            "wf_factor": _values("wf_factor", wf_factor, positive=True),
            "k": _values("k", k, nonnegative=True)}
    if any(g == 1.0 for g in axes["gamma"]):
        raise ValueError(f"gamma must be < 1 for a CgLp (gamma = 1 gives no phase lead), got {gamma!r}")
    if sampling == "grid":
        pts = [dict(zip(PARAMS, p)) for p in itertools.product(*(axes[n] for n in PARAMS))]
        return [{**p, "origin": "grid"} for p in pts]
    from scipy.stats import qmc
    cont = [n for n in PARAMS[:-1] if len(axes[n]) > 1]
    lhs = qmc.LatinHypercube(d=len(cont) + 1, seed=np.random.default_rng(seed)).random(n_samples)
    out = []
    for row in lhs:
        p = {n: axes[n][0] for n in PARAMS[:-1]}
        for j, n in enumerate(cont):
            lo, hi = min(axes[n]), max(axes[n])
            if n in ("wi_factor", "wf_factor"):   # factors: log-uniform
                p[n] = float(np.exp(np.log(lo) + row[j] * (np.log(hi) - np.log(lo))))
            else:
                p[n] = float(lo + row[j] * (hi - lo))
        p["k"] = axes["k"][min(int(row[-1] * len(axes["k"])), len(axes["k"]) - 1)]
        out.append({**p, "origin": "lhs"})
    return out


def _design_key(p):
    return tuple(round(p[n], 12) for n in PARAMS[:-1])


# ----------------------------------------------------------------------------- stage 1: design and predict
def _predict(plant, fs, fc_hz, pm_deg, p, freqs_hz, amplitude, q, gm_min_db, ms_max):
    """Design one candidate and its frequency-domain numbers: (row fields, controller or None)."""
    import control

    from ..analysis.bands import degraded_band
    from ..analysis.closed_loop import closed_loop_hosidf
    from ..analysis.margins import loop_margins
    from .cglp_pid import design_cglp_pid
    P = control.ss(*plant) if isinstance(plant, tuple) else plant
    row = {"fc_hz": np.nan, "pm_deg": np.nan, "gm_db": np.nan, "ms": np.nan, "predicted_db": np.nan,
           "prediction_valid": False, "band_fraction": np.nan}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = design_cglp_pid(P, fc_hz, pm_deg, p["gamma"], cglp_share=p["cglp_share"], wi_factor=p["wi_factor"],
                                wf_factor=p["wf_factor"])
    except ValueError as exc:
        return {**row, "reason": f"design: {str(exc).split('. ')[0]}"}, None
    m = loop_margins(P, d.controller)
    row.update(fc_hz=float(m.fc_hz), pm_deg=float(m.pm_deg), gm_db=float(m.gm_db), ms=float(m.ms))
    reasons = []
    if gm_min_db is not None and abs(m.gm_db) < gm_min_db:
        reasons.append(f"gain margin |{m.gm_db:.2f}| dB < gm_min_db = {gm_min_db:g} dB")
    if ms_max is not None and m.ms > ms_max:
        reasons.append(f"peak of |S_DF| {m.ms:.3f} > ms_max = {ms_max:g}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = closed_loop_hosidf(P, d.controller, freqs_hz)
        row["predicted_db"] = float(np.max(c.s_inf_db))
        row["prediction_valid"] = bool(np.all(c.valid))
        if q > 0:    # the band law on the SIDF sensitivity: how much of freqs_hz quantization degrades
            s = np.abs(_sidf_s(P, d.controller, freqs_hz))
            band = degraded_band(s, amplitude, q=q, freqs_hz=np.asarray(freqs_hz))
            lv = band.level
            row["band_fraction"] = float(np.mean((lv >= band.params["c_low"]) & (lv <= band.params["c_high"])))
        else:
            row["band_fraction"] = 0.0
    if reasons:
        return {**row, "reason": "; ".join(reasons)}, None
    return {**row, "reason": ""}, d.controller


def _sidf_s(P, controller, f_hz):
    from ..analysis.margins import open_loop
    return 1.0 / (1.0 + open_loop(P, controller, 2 * np.pi * np.atleast_1d(f_hz)))


# ----------------------------------------------------------------------------- stage 2: certify
def _certify(loop, certificate):
    """"hbeta", "theta_n" or "none" (the first test that certifies the loop without its hold)."""
    from ..analysis.stability import hbeta, theta_n_test
    if certificate in ("hbeta", "any"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if hbeta(loop).certified:
                return "hbeta"
    if certificate in ("theta_n", "any"):
        sampled = loop.sampled_stability()
        if sampled.stable and theta_n_test(loop.plant, loop.controller).certified:
            return "theta_n"
    return "none"


# ----------------------------------------------------------------------------- the search
def synthesize(plant, *, fs, sensor, amplitude, freqs_hz, fc_hz, pm_deg, gamma=DEFAULT_GRID["gamma"],
               cglp_share=DEFAULT_GRID["cglp_share"], wi_factor=DEFAULT_GRID["wi_factor"],
               wf_factor=DEFAULT_GRID["wf_factor"], k=DEFAULT_GRID["k"], reset_coordinates="tustin", delay=0,
               sampling="grid", n_samples=32, seed=0,
               gm_min_db=3.0, ms_max=None, require_certificate=True, certificate="any", n_simulate=6,
               refine=False, min_improvement_db=MIN_IMPROVEMENT_DB, steady=None, threads=None, workers=None,
               executor=None, progress=False):
    """Search the CgLp-PID's free parameters for the smallest worst simulated S_sigma.

    Parameters
    ----------
    plant : linear block
        Strictly proper SISO plant (a model: the search simulates).
    fs : float
        Sampling rate in Hz.
    sensor : Sensor or Quantizer
        The sensor (quantizer and noise) under which S_sigma is simulated.
    amplitude : float
        Reference amplitude (plant output unit, e.g. m), > 0.
    freqs_hz : array_like
        Frequencies in Hz over which the worst S_sigma is the objective.
    fc_hz : float
        Crossover in Hz (every design meets it on its SIDF loop).
    pm_deg : float
        Phase margin in deg, in (0, 180] (every design meets it on its SIDF loop).
    gamma, cglp_share, wi_factor, wf_factor : sequence of float
        Values searched (``design_cglp_pid``'s arguments): ``gamma`` in [-1, 1), ``cglp_share`` in
        [0, 1], the factors > 0. With ``sampling="lhs"`` the range from the smallest to the largest
        value is sampled (the factors log-uniformly).
    k : sequence of float
        Time-regularization safety factors (``rho = 1/(2 k fc_hz)``), 0 for none; each > 0 at most
        ``fs / (2 fc_hz)`` (a shorter hold than one sample does nothing).
    reset_coordinates : {"tustin", "physical"}
        Coordinates the reset acts on in the sampled controller (``clegg.Loop``), for every
        candidate's simulation and certificate.
    delay : int
        Computational delay in samples, 0 or 1 (``clegg.Loop``), for every candidate.
    sampling : {"grid", "lhs"}
        Every combination, or ``n_samples`` points of a Latin hypercube drawn from ``seed``.
    n_samples, seed : int
        For ``sampling="lhs"``.
    gm_min_db : float or None
        Smallest binding SIDF gain margin ``|gm_db|`` (dB) allowed; None: no bound.
    ms_max : float or None
        Largest peak of ``|S_DF|`` allowed (ratio, > 1: the noise amplification bound); None: none.
    require_certificate : bool
        A candidate is feasible only with a stability certificate (default); False keeps
        uncertified ones (their ``certificate`` says "none").
    certificate : {"any", "hbeta", "theta_n"}
        Which test certifies: ``hbeta`` on the sampled loop, ``theta_n_test`` (with a stable
        sampled base-linear loop), or the first of the two that does ("any").
    n_simulate : int
        Candidates simulated besides the starting design (the best predicted certified designs,
        each with every k), >= 1.
    refine : bool
        One more round around the best simulated candidate (half the grid's steps).
    min_improvement_db : float
        Smallest improvement (dB) over the starting design that counts (``improved``).
    steady : optional
        Steady-state options of ``pseudo_sensitivity``.
    threads, workers, executor
        Where the per-design prediction runs (one task per design) and the simulation's kernel
        threads, as for ``tune_time_regularization``; one of the three.
    progress : bool
        One line per stage on stderr and the simulation's bar.

    Returns
    -------
    SynthesisResult

    Warns
    -----
    SynthesisWarning
        When no candidate beats the start by ``min_improvement_db`` (``improved`` False).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> r = clegg.synthesize(systems.stage_plant(), fs=10e3, sensor=clegg.Sensor(clegg.Quantizer(q=80e-9)),
    ...                      amplitude=30e-6, freqs_hz=[40.0], fc_hz=150.0, pm_deg=40.0, gamma=[0.0],
    ...                      cglp_share=[0.2], wi_factor=[4.0], wf_factor=[10.0], k=[0.0], n_simulate=1)
    >>> r.improved, r.improvement_db > 2, r.candidates[r.chosen]["certificate"]
    (True, True, 'hbeta')
    """
    from ..progress import Stages
    from ..scale.executors import InProcessExecutor, executor_for, owned
    from ..sensor import Quantizer, Sensor
    t0 = time.monotonic()
    P = as_ss(plant, "plant")
    fs = V.real_scalar("fs", fs, positive=True)
    if isinstance(sensor, Quantizer):
        sensor = Sensor(quantizer=sensor)
    if not isinstance(sensor, Sensor):
        raise TypeError(f"sensor must be a clegg.Sensor, got {type(sensor).__name__}")
    A = V.real_scalar("amplitude", amplitude, positive=True)
    f = np.unique(V.frequencies_below_nyquist("freqs_hz", freqs_hz, fs))   # a max over them: order is moot
    fc = V.real_scalar("fc_hz", fc_hz, positive=True)
    pm = V.real_scalar("pm_deg", pm_deg, positive=True, high=180.0)
    V.choice("sampling", sampling, {"grid", "lhs"})
    n_samples = V.integer("n_samples", n_samples, low=1)
    seed = V.integer("seed", seed, low=0, high=2**63 - 1)
    gm_min_db = None if gm_min_db is None else V.real_scalar("gm_min_db", gm_min_db, nonnegative=True)
    ms_max = None if ms_max is None else V.real_scalar("ms_max", ms_max, low=1.0)
    require_certificate = V.boolean("require_certificate", require_certificate)
    V.choice("certificate", certificate, set(CERTIFICATES))
    n_simulate = V.integer("n_simulate", n_simulate, low=1)
    refine = V.boolean("refine", refine)
    reset_coordinates = V.choice("reset_coordinates", reset_coordinates, {"tustin", "physical"})
    delay = V.integer("delay", delay, low=0, high=1)
    min_impr = V.real_scalar("min_improvement_db", min_improvement_db, nonnegative=True)
    V.boolean("progress", progress)
    space = _space(gamma, cglp_share, wi_factor, wf_factor, k, sampling, n_samples, seed)
    kmax = fs / (2 * fc)
    bad_k = sorted({p["k"] for p in space if p["k"] > kmax})
    if bad_k:
        raise ValueError(f"k: {', '.join(f'{x:g}' for x in bad_k)} give a hold rho = 1/(2 k fc_hz) shorter than one "
                         f"sample at fs = {fs:g} Hz; k must be 0 (none) or <= fs / (2 fc_hz) = {kmax:.4g}")
    ex = executor_for("synthesize", threads, workers, executor)
    say = Stages(quiet=not progress)
    with owned(ex, executor):
        opts = {"reset_coordinates": reset_coordinates, "delay": delay}
        return _search(P, fs, sensor, A, f, fc, pm, space, gm_min_db, ms_max, require_certificate, certificate,
                       n_simulate, refine, min_impr, steady, ex, say, progress, t0, opts, InProcessExecutor,
                       {"gamma": gamma, "cglp_share": cglp_share, "wi_factor": wi_factor, "wf_factor": wf_factor})


def _search(P, fs, sensor, A, f, fc, pm, space, gm_min_db, ms_max, require_cert, certificate, n_simulate, refine,
            min_impr, steady, ex, say, progress, t0, opts, InProcessExecutor, axes):
    from ..loop import Loop as _Loop
    from ..timereg import TimeRegularization

    def Loop(P, C, fs, *args):     # noqa: N802 -- every candidate's loop, with the user's loop options
        return _Loop(P, C, fs, *args, **opts)
    cands = [{**START, "origin": "start"}] + [p for p in space if {n: p[n] for n in PARAMS} != START]
    designs = {}      # design key -> (row fields, controller)
    secs = {"predict": 0.0, "certify": 0.0, "simulate": 0.0}
    plant_data = tuple(np.array(m) for m in abcd(P))
    certs = {}        # design key -> certificate

    def predict(rows):
        t = time.monotonic()
        todo = [r for r in rows if _design_key(r) not in designs]
        keys = list(dict.fromkeys(_design_key(r) for r in todo))
        first = {}
        for r in todo:
            first.setdefault(_design_key(r), r)
        futs = [ex.submit(_predict, plant_data, fs, fc, pm, first[kk], f, A, sensor.q, gm_min_db, ms_max)
                for kk in keys]
        for kk, fu in zip(keys, futs):
            designs[kk] = fu.result()
        for r in rows:
            fields, _ = designs[_design_key(r)]
            r.update(fields)
            r.setdefault("certificate", "unchecked")
            r["status"] = "infeasible" if r["reason"] else "predicted"
            r.setdefault("objective_db", np.nan)
            r.setdefault("converged", None)
        secs["predict"] += time.monotonic() - t

    def loop_for(r):
        C = designs[_design_key(r)][1]
        tr = None if r["k"] == 0 else TimeRegularization.from_crossover(fc, r["k"])
        return Loop(P, C, fs, sensor, tr)

    def certify(r):
        """Certify ``r``'s design once; the verdict goes to every row of that design."""
        kk = _design_key(r)
        if kk not in certs:
            t = time.monotonic()
            certs[kk] = _certify(Loop(P, designs[kk][1], fs), certificate)
            secs["certify"] += time.monotonic() - t
        for o in cands:
            if _design_key(o) == kk and o["status"] != "infeasible":
                o["certificate"] = certs[kk]
                if require_cert and certs[kk] == "none":
                    o["status"], o["reason"] = "infeasible", f"no stability certificate ({certificate})"

    def pick(rows, n):
        """The best predicted certified designs, each with every k among ``rows``, n candidates in all."""
        order = sorted((r for r in rows if r["status"] == "predicted"), key=lambda r: (r["predicted_db"],
                                                                                        r["band_fraction"]))
        out, seen = [], []
        for r in order:
            if len(out) >= n:
                break
            kk = _design_key(r)
            if kk in seen:
                continue
            certify(r)
            if r["status"] == "infeasible":
                continue
            seen.append(kk)
            out += [o for o in rows if _design_key(o) == kk and o["status"] == "predicted"]
        return out[:max(n, 1)]

    def simulate(rows):
        from ..simulation.metrics import pseudo_sensitivity_batch
        t = time.monotonic()
        loops = [loop_for(r) for r in rows]
        cases = [(lp, f, A, f"candidate {cands.index(r)}") for lp, r in zip(loops, rows)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if isinstance(ex, InProcessExecutor):
                res = pseudo_sensitivity_batch(cases, steady=steady, threads=ex.threads, progress=progress,
                                               what="synthesize")
            else:
                futs = [ex.submit(pseudo_sensitivity_batch, [c], steady=steady, threads=1, what="synthesize")
                        for c in cases]
                res = [fu.result()[0] for fu in futs]
        for r, ps in zip(rows, res):
            r["status"] = "simulated"
            r["objective_db"] = float("inf") if np.any(ps.diverged) else float(np.nanmax(ps.s_meas_db))
            r["converged"] = bool(np.all(ps.converged))
            if np.any(ps.diverged) and r["reason"] == "":
                r["reason"] = "diverged in simulation"
        secs["simulate"] += time.monotonic() - t
        return res

    with say(f"synthesize: design and predict {len(cands)} candidates"):
        predict(cands)
    start = cands[0]
    start_ctrl = designs[_design_key(start)][1]
    if start["status"] != "infeasible":
        certify(start)
    with say(f"synthesize: certify the best predicted, then simulate up to {n_simulate} + the start"):
        chosen_rows = [r for r in pick(cands[1:], n_simulate) if r is not start]
        sim_rows = ([start] if designs[_design_key(start)][1] is not None else []) + chosen_rows
        if sim_rows:
            simulate(sim_rows)
    if refine:
        best = _best(cands, require_cert, start)
        if best is not None:
            new = _neighbours(cands[best], axes, cands)
            if new:
                with say(f"synthesize: refine around candidate {best} ({len(new)} neighbours)"):
                    cands += new
                    predict(new)
                    extra = pick(new, max(1, n_simulate // 2))
                    if extra:
                        simulate(extra)
    best = _best(cands, require_cert, start)
    s_obj = float(start["objective_db"]) if start["status"] == "simulated" else float("nan")
    obj = float(cands[best]["objective_db"]) if best is not None else float("nan")
    gain = s_obj - obj if best is not None else float("nan")
    improved = bool(best is not None and np.isfinite(gain) and gain >= min_impr) or \
        bool(best is not None and not np.isfinite(s_obj) and np.isfinite(obj))
    pareto = _pareto(cands)
    for i, r in enumerate(cands):
        r["pareto"] = i in pareto
        r["row"] = i
    if best is None:
        msg = "no feasible candidate: none met the bounds with a certificate and a bounded simulation"
    elif not np.isfinite(s_obj):
        msg = (f"the starting design has no simulated objective ({start['reason'] or 'not simulated'}); candidate "
               f"{best} gives {obj:.2f} dB over {f.min():g}-{f.max():g} Hz")
    elif improved:
        msg = (f"candidate {best} lowers the worst S_sigma over {f.min():g}-{f.max():g} Hz from {s_obj:.2f} dB "
               f"(start) to {obj:.2f} dB ({gain:+.2f} dB)")
    else:
        msg = (f"no candidate beats the starting design by {min_impr:g} dB: the best feasible one (candidate {best}) "
               f"gives {obj:.2f} dB against the start's {s_obj:.2f} dB ({gain:+.2f} dB)")
    if not improved:
        warnings.warn(f"synthesize: {msg}", SynthesisWarning, stacklevel=3)
    ctrl = designs[_design_key(cands[best])][1] if best is not None else None
    tr = loop_for(cands[best]).time_regularization if best is not None else None
    counts = {"total": len(cands), "designs": len(designs),
              "infeasible": sum(r["status"] == "infeasible" for r in cands),
              "predicted": sum(bool(np.isfinite(r["predicted_db"])) for r in cands),
              "certificate_checks": len(certs), "simulated": sum(r["status"] == "simulated" for r in cands)}
    secs["total"] = time.monotonic() - t0
    req = {"fc_hz": fc, "pm_deg": pm, "amplitude": A, "fs": fs, "q": sensor.q, "gm_min_db": gm_min_db,
           "ms_max": ms_max, "require_certificate": require_cert, "certificate": certificate,
           "n_simulate": n_simulate, "refine": refine, **opts}
    return SynthesisResult(cands, best, 0, obj, s_obj, gain, improved, msg, ctrl, _as_tf(P), sensor, tr,
                           start_ctrl, pareto, f, req, counts, secs, min_impr)


def _as_tf(P):
    """The plant as a transfer function (what a result file holds), without the round-off leading
    numerator coefficients of a state-space conversion (relative 1e-12 of the largest: a strictly
    proper plant's leading zeros)."""
    import control
    tf = control.ss2tf(P)
    num, den = np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)
    num = np.where(np.abs(num) <= 1e-12 * np.max(np.abs(num)), 0.0, num)
    return control.tf(np.trim_zeros(num, "f"), den)


def _feasible_simulated(r, require_cert):
    return (r["status"] == "simulated" and r["reason"] == "" and np.isfinite(r["objective_db"])
            and (r["certificate"] not in ("none", "unchecked") or not require_cert))


def _best(cands, require_cert, start):
    ok = [i for i, r in enumerate(cands) if _feasible_simulated(r, require_cert)]
    if not ok:
        return None
    return min(ok, key=lambda i: (cands[i]["objective_db"], i))


def _pareto(cands):
    """Rows of the non-dominated feasible simulated candidates in (objective_db, ms)."""
    pts = [(i, r["objective_db"], r["ms"]) for i, r in enumerate(cands)
           if r["status"] == "simulated" and r["reason"] == "" and np.isfinite(r["objective_db"])]
    out = []
    for i, a, b in pts:
        if not any((a2 <= a and b2 <= b) and (a2 < a or b2 < b) for j, a2, b2 in pts if j != i):
            out.append(i)
    return out


def _step(values, x, log=False):
    v = sorted(set(float(y) for y in values))
    if len(v) < 2:
        return 0.0
    d = np.diff(np.log(v) if log else v)
    return float(np.min(d)) / 2


def _neighbours(r, axes, cands):
    """One round of neighbours of row ``r``: each continuous parameter moved by half the grid's step."""
    seen = {tuple(round(c[n], 12) for n in PARAMS) for c in cands}
    out = []
    for n, lo, hi in (("gamma", -1.0, 0.999), ("cglp_share", 0.0, 1.0), ("wi_factor", None, None),
                      ("wf_factor", None, None)):
        log = n.endswith("factor")
        h = _step(V.reals(n, axes[n]), r[n], log)
        if h == 0:
            continue
        for s in (-1, 1):
            x = float(r[n] * np.exp(s * h)) if log else float(np.clip(r[n] + s * h, lo, hi))
            p = {m: r[m] for m in PARAMS}
            p[n] = x
            key = tuple(round(p[m], 12) for m in PARAMS)
            if key not in seen:
                seen.add(key)
                out.append({**p, "origin": "refine"})
    return out
