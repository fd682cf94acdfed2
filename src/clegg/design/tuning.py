"""Time-regularization tuning (paper section IV-B/C): the hold ``rho = 1/(2 k f_c)``
and the trade-off between low-frequency improvement and the S_sigma peak."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..analysis.margins import loop_margins
from ..loop import Loop
from ..results import Result, TableResult
from ..scale.executors import executor_for, owned
from ..scale.sweeps import apply_setting, sweep
from ..sensor import Sensor
from ..simulation.metrics import pseudo_sensitivity
from ..timereg import hold_samples, rho_for

__all__ = ["rho_for", "tune_time_regularization", "TRTuning", "RobustTRChoice"]

#: A k is recommended only when it lowers S_sigma over the degraded band by at least this much on
#: average (dB); below it, "time regularization does not help here" (``TRTuning.helps`` False).
MIN_IMPROVEMENT_DB = 1.0
#: Peak refinement: rounds, frequencies added between the neighbours of each local maximum per
#: round (each round narrows the bracket by a factor (REFINE_POINTS + 1) / 2 = 3), and how far below
#: a curve's maximum (dB) a local maximum is still refined (a narrow resonance peak that the grid
#: only grazes may lie beside another grid maximum).
REFINE_ROUNDS = 3
REFINE_POINTS = 5
REFINE_WINDOW_DB = 3.0
#: Of a rise curve (a k's S_sigma minus the no-TR one) only its largest maximum is refined: the
#: difference of two quantized curves has many small local maxima within the window, and each
#: refined one costs a simulation of every k at every added frequency.
REFINE_PER_RISE = 1


@dataclass(frozen=True)
class RobustTRChoice(Result):
    """The k chosen over a spread of plants and sensors (``tune_time_regularization(uncertainty=...)``).

    The statistic: for each k (and without TR) a Monte Carlo run over the same samples gives the
    ``percentile``-th percentile S_sigma curve. A k is *admissible* when that curve's peak stays
    within ``peak_tol_db`` of the same peak without TR; the robust choice is the admissible k
    with the largest mean reduction of that percentile over the degraded band (``band_hz`` of the
    nominal study), ties going to the smaller k (the longer hold). Without a band it is the
    smallest admissible k, as the nominal rule on the percentile curves.

    Attributes
    ----------
    percentile, n, seed : the statistic and the samples (drawn from ``(seed, index)``).
    k : the safety factors tried.
    peak_pct_db : the percentile curve's peak (dB) per k (``inf`` when more samples diverged
        than the percentile leaves out).
    peak_pct_no_tr_db : the same peak (dB) without TR.
    lf_improvement_pct_db : the percentile curve's mean reduction (dB) over the band per k.
    admissible : per k, whether the percentile peak holds.
    recommended_k : the robust choice (None if no k is admissible).
    nominal_k : the nominal rule's choice; ``differ`` whether the two differ.
    note : the two choices compared, one sentence.
    diverged_fraction : per k (and ``no_tr``) the fraction of samples that diverged.
    runs : the Monte Carlo results, the no-TR run first.
    """

    percentile: float
    n: int
    seed: int
    k: np.ndarray
    peak_pct_db: np.ndarray
    peak_pct_no_tr_db: float
    lf_improvement_pct_db: np.ndarray
    admissible: np.ndarray
    recommended_k: float | None
    nominal_k: float | None
    note: str
    diverged_fraction: dict
    runs: tuple = field(default=(), repr=False)

    @property
    def differ(self):
        return self.recommended_k != self.nominal_k

    def to_dict(self):
        return {"percentile": self.percentile, "n": self.n, "seed": self.seed, "k": self.k.tolist(),
                "peak_pct_db": self.peak_pct_db.tolist(), "peak_pct_no_tr_db": self.peak_pct_no_tr_db,
                "lf_improvement_pct_db": self.lf_improvement_pct_db.tolist(), "admissible": self.admissible.tolist(),
                "recommended_k": self.recommended_k, "nominal_k": self.nominal_k, "differ": self.differ,
                "note": self.note, "diverged_fraction": self.diverged_fraction}


@dataclass(frozen=True)
class TRTuning(TableResult):
    """Outcome of ``tune_time_regularization``.

    Attributes
    ----------
    k, rho : safety factors and the holds they give (s), from the design crossover ``fc_hz`` (Hz;
        the nominal SIDF crossover unless one was given).
    fc_hz : the design crossover in Hz of the tuning rule.
    peak_db : S_sigma peak (dB) per k.
    peak_no_tr_db : S_sigma peak (dB) without time regularization.
    band_hz : ``(low, high)`` in Hz of the band where quantization degrades the loop (None: none).
    lf_improvement_db : mean S_sigma reduction (dB) over ``band_hz``, the band where
        quantization raises S_sigma by more than ``band_excess_db`` above max(ideal, floor).
    recommended_k : smallest k (longest hold) whose peak stays within ``peak_tol_db`` of
        the loop without TR and whose band improvement is at least ``min_improvement_db``;
        ``None`` when no k does ("time regularization does not help here", ``helps`` False).
    peak_tol_db : the ``peak_tol_db`` used (dB).
    max_rise_db, max_rise_hz : per k, the largest pointwise rise of S_sigma against no TR (dB;
        negative when TR lowers S_sigma everywhere) and the frequency (Hz) where it is.
    helps : whether a k is recommended; also the result's truth value (``bool(result)``).
    message : the recommendation, or why there is none, one sentence.
    min_improvement_db : the ``min_improvement_db`` used (dB).
    freqs_hz : the frequencies (Hz) the peaks and rises are taken on: ``freqs_hz`` asked for and
        the refinement around each curve's local maxima and each k's largest rises
        (``REFINE_ROUNDS`` rounds of ``REFINE_POINTS`` frequencies between a maximum's neighbours).
    s_meas_db : ``(1 + len(k), len(freqs_hz))`` S_sigma (dB, measured error) on ``freqs_hz``,
        without TR (row 0) and per k.
    robustness : one row per plant gain: the peaks with and without TR at the
        recommended k (rho kept at its nominal value), and whether the peak still holds.
    table : the whole sweep (SweepResult), one row per (gain, k, frequency).
    robust : RobustTRChoice over the ``uncertainty`` given (None without one).
    """

    k: np.ndarray
    rho: np.ndarray
    peak_db: np.ndarray
    lf_improvement_db: np.ndarray
    peak_no_tr_db: float
    band_hz: tuple | None
    recommended_k: float | None
    peak_tol_db: float
    fc_hz: float
    robustness: list = field(default_factory=list)
    table: object = field(default=None, repr=False)
    robust: RobustTRChoice | None = None
    max_rise_db: np.ndarray | None = None
    max_rise_hz: np.ndarray | None = None
    helps: bool = True
    message: str = ""
    min_improvement_db: float = MIN_IMPROVEMENT_DB
    freqs_hz: np.ndarray | None = None
    s_meas_db: np.ndarray | None = None

    _headline = ("recommended_k", "helps", "fc_hz", "peak_no_tr_db", "band_hz", "peak_tol_db", "min_improvement_db")

    def __bool__(self):
        return bool(self.helps)

    def _summary_size(self):
        return f"{self.k.size} k x {self.freqs_hz.size if self.freqs_hz is not None else '?'} frequencies"

    def _summary_lines(self):
        out = [self.message] if self.message else []
        for i, k in enumerate(self.k):
            rise = "" if self.max_rise_db is None else \
                f", largest rise {self.max_rise_db[i]:+.2f} dB at {self.max_rise_hz[i]:.4g} Hz"
            out.append(f"k = {k:g}: peak {self.peak_db[i]:.2f} dB, band improvement {self.lf_improvement_db[i]:.2f} dB"
                       + rise)
        return out[:12]

    def rows(self):
        rise = self.max_rise_db if self.max_rise_db is not None else np.full(self.k.size, np.nan)
        at = self.max_rise_hz if self.max_rise_hz is not None else np.full(self.k.size, np.nan)
        return [{"k": float(k), "rho_s": float(r), "peak_db": float(p), "lf_improvement_db": float(i),
                 "max_rise_db": float(m), "max_rise_hz": float(h)}
                for k, r, p, i, m, h in zip(self.k, self.rho, self.peak_db, self.lf_improvement_db, rise, at)]

    def to_dict(self):
        return {"rows": self.rows(), "peak_no_tr_db": self.peak_no_tr_db, "band_hz": self.band_hz,
                "recommended_k": self.recommended_k, "helps": self.helps, "message": self.message,
                "min_improvement_db": self.min_improvement_db, "peak_tol_db": self.peak_tol_db, "fc_hz": self.fc_hz,
                "robustness": self.robustness, "robust": None if self.robust is None else self.robust.to_dict()}

    def plot(self, **kwargs):
        from ..plotting import plot_tr_tuning
        return plot_tr_tuning(self, **kwargs)


def tune_time_regularization(loop, k_grid, freqs_hz, amplitude, *, peak_tol_db=0.5, band_excess_db=3.0,
                             min_improvement_db=MIN_IMPROVEMENT_DB, refine=True,
                             gains=None, fc_hz=None, threads=None, workers=None, executor=None, progress=False,
                             out=None,
                             uncertainty=None, n=64, seed=0, percentile=95.0):
    """Run the paper's k study on ``loop`` and recommend a safety factor.

    Parameters
    ----------
    loop : Loop
        The loop with its sensor (quantizer, noise), without time regularization.
    k_grid : sequence of float
        Safety factors to try, > 0, each once (``rho = 1/(2 k f_c)``, ``f_c = fc_hz``), and at most
        ``fs / (2 f_c)``: a larger k gives a hold shorter than one sample, which does nothing, and
        is refused (``ValueError`` naming the k).
    freqs_hz : array_like
        S_sigma frequencies in Hz.
    amplitude : float
        Reference amplitude.
    peak_tol_db : float
        How far above the no-TR peak a k may raise the S_sigma peak.
    band_excess_db : float
        Excess over max(ideal S_sigma, quantization floor) that marks the band where
        quantization degrades the loop.
    min_improvement_db : float
        Smallest mean S_sigma reduction (dB) over that band for which a k is recommended; below
        it the answer is "time regularization does not help here" (``recommended_k`` None).
    refine : bool
        Refine each curve's peaks and each k's largest rise between the grid's frequencies
        (default); False reads every curve on ``freqs_hz`` alone (a study on its own dense grid).
    gains : sequence of float, optional
        Plant gains for the robustness check (e.g. 0.7 .. 1.3), > 0, each once; rho stays at its
        nominal value.
    fc_hz : float, optional
        Design crossover in Hz of the tuning rule; default: the SIDF crossover of ``loop``. The
        band of low-frequency improvement is taken below it.
    out : path, optional
        Folder for the sweep's incremental results (resumable); the Monte Carlo runs go to its
        subfolders ``mc_k_<k>``.
    uncertainty : Uncertainty, optional
        Also choose k over this spread (``RobustTRChoice``): ``n`` samples drawn from ``seed``, the
        same samples for every k (rho kept at its nominal value), judged on their ``percentile``-th
        percentile S_sigma curve.
    n : int
        Monte Carlo samples per k with ``uncertainty`` (ignored without it).
    seed : int
        Seed of the samples with ``uncertainty``.
    percentile : float
        Percentile (in [0, 100]) of S_sigma on which the k are judged with ``uncertainty``.
    progress : bool
        Show a progress bar.
    threads, workers, executor
        Where the sweep and the Monte Carlo chunks run, as for ``sweep``: kernel threads in this
        process (default: all cores), that many worker processes, or any
        ``concurrent.futures.Executor``; one of the three.

    Returns
    -------
    TRTuning

    Examples
    --------
    >>> import numpy as np, clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
    ...                   clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    >>> tu = clegg.tune_time_regularization(loop, [1, 2.5], np.logspace(0, 3, 12), 1e-3)
    >>> tu.recommended_k, tu.peak_db.round(1).tolist()
    (2.5, [8.3, 4.7])
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    ks = np.array(V.unique("k_grid", V.reals("k_grid", k_grid, what="numbers > 0", positive=True)), float)
    if ks.size == 0:
        raise ValueError("k_grid must not be empty")
    tol = V.real_scalar("peak_tol_db", peak_tol_db, nonnegative=True)
    min_impr = V.real_scalar("min_improvement_db", min_improvement_db, nonnegative=True)
    band_excess_db = V.real_scalar("band_excess_db", band_excess_db, nonnegative=True)
    gl = [1.0] + [g for g in V.unique("gains", V.reals("gains", [] if gains is None else gains, what="numbers > 0",
                                                       positive=True)) if g != 1.0]
    V.boolean("progress", progress)
    refine = V.boolean("refine", refine)
    nominal = loop.with_(time_regularization=None)
    if fc_hz is not None:
        fc_hz = V.real_scalar("fc_hz", fc_hz, positive=True)
    if fc_hz is None and loop.reset_law.kind != "zero_crossing":
        raise ValueError(f"fc_hz: its default, the loop's SIDF crossover (loop_margins), assumes the zero-crossing "
                         f"reset law, but the loop's reset_law is {loop.reset_law!r}; give fc_hz (Hz), e.g. the "
                         "crossover of the loop with the zero crossing")
    fc = loop_margins(nominal.with_(arithmetic=None)).fc_hz if fc_hz is None else fc_hz  # the ideal design crossover
    idle = [float(k) for k in ks if hold_samples(rho_for(fc, k), loop.fs) == 0]
    if idle:  # TR asked for by name, that cannot act: a refusal, not a row equal to the no-TR one
        raise ValueError(f"k_grid: k = {', '.join(f'{k:g}' for k in idle)} give rho = 1/(2 k fc_hz) shorter than one "
                         f"sample at fs = {loop.fs:g} Hz (fc_hz = {fc:.4g} Hz), a hold of 0 samples: no time "
                         f"regularization; k must be <= fs / (2 fc_hz) = {loop.fs / (2 * fc):.4g}")
    A = V.real_scalar("amplitude", amplitude, positive=True)
    ex = executor_for("tune_time_regularization", threads, workers, executor)  # one for every run below
    n = V.integer("n", n, low=1)  # checked with or without an uncertainty: a typo is never ignored
    seed = V.integer("seed", seed, low=0, high=2**63 - 1)
    percentile = V.real_scalar("percentile", percentile, low=0.0, high=100.0)
    if uncertainty is not None:  # checked before the nominal sweep runs
        from ..scale.uncertainty import Nominal
        Nominal.of(nominal, uncertainty)
    with owned(ex, executor):
        return _tune(nominal, uncertainty, ks, gl, freqs_hz, A, fc, fc_hz, tol, min_impr, band_excess_db, n=n,
                     seed=seed, percentile=percentile, threads=threads, executor=ex, progress=progress, out=out,
                     refine=refine)


def _tune(nominal, uncertainty, ks, gl, freqs_hz, A, fc, fc_hz, tol, min_impr, band_excess_db, *, n, seed, percentile,
          threads, executor, progress, out, refine):
    res = sweep(nominal, {"plant_gain": gl, "k": [0.0] + ks.tolist()}, freqs_hz, A, executor=executor,
                progress=progress, out=out, fc_hz=fc_hz)
    f = res.freqs_hz
    ideal = pseudo_sensitivity(nominal.with_(sensor=Sensor()), f, A, threads=threads)

    def curve(g, k):
        return res.select(plant_gain=g, k=k).column("s_meas_db")

    base = curve(1.0, 0.0)
    floor = res.rows[0]["floor_db"]
    band = (base - np.maximum(ideal.s_meas_db, floor) > band_excess_db) & (f < fc)
    impr = np.array([np.mean((base - curve(1.0, k))[band]) if band.any() else np.nan for k in ks])
    loops = [nominal] + [apply_setting(nominal, "k", float(k), fc) for k in ks]
    curves = np.array([base] + [curve(1.0, k) for k in ks])
    fr, s = _refined(loops, f, curves, A, threads) if refine else (f, curves)
    peak0 = float(np.nanmax(s[0]))
    peaks = np.nanmax(s[1:], axis=1)
    with np.errstate(invalid="ignore"):
        rise = s[1:] - s[0]
    at = np.array([np.nanargmax(r) if np.isfinite(r).any() else 0 for r in rise])
    max_rise = np.array([r[i] for r, i in zip(rise, at)])
    ok = [k for k, p, g in zip(ks, peaks, impr) if p <= peak0 + tol and np.isfinite(g) and g >= min_impr]
    k_rec = float(min(ok)) if ok else None
    message = _message(ks, peaks, peak0, impr, max_rise, fr[at], band.any(), k_rec, tol, min_impr, fc)
    rob = []
    for g in gl:
        p0 = float(np.nanmax(curve(g, 0.0)))
        pr = float(np.nanmax(curve(g, k_rec))) if k_rec is not None else np.nan
        rob.append({"plant_gain": g, "peak_no_tr_db": p0, "peak_recommended_db": pr,
                    "holds": bool(k_rec is not None and pr <= p0 + tol)})
    band_hz = (float(f[band].min()), float(f[band].max())) if band.any() else None
    robust = None
    if uncertainty is not None:
        robust = _robust_choice(nominal, uncertainty, ks, f, A, fc, band, tol, k_rec, n=n, seed=seed,
                                percentile=percentile, executor=executor, progress=progress, out=out)
    return TRTuning(ks, np.array([rho_for(fc, k) for k in ks]), peaks, impr, peak0, band_hz, k_rec, tol, fc, rob, res,
                    robust, max_rise, fr[at], k_rec is not None, message, min_impr, fr, s)


def _refined(loops, f, s, A, threads):
    """S_sigma curves (dB) of ``loops`` (no TR first) on ``f`` and refined around each curve's
    local maxima and each TR curve's local maxima of its rise over the first (those within
    ``REFINE_WINDOW_DB`` of the largest): ``REFINE_ROUNDS`` rounds, each adding ``REFINE_POINTS``
    log-spaced frequencies strictly between the neighbours of every such maximum (as
    ``loop_margins`` refines its crossings), the same frequencies for every curve so that rises
    compare like with like. Returns ``(frequencies, curves)``, sorted by frequency."""
    f = np.asarray(f, float)
    for _ in range(REFINE_ROUNDS):
        with np.errstate(invalid="ignore"):
            rises = [c - s[0] for c in s[1:]]
        idx = set().union(*(_local_maxima(c, REFINE_WINDOW_DB) for c in s),
                          *(_local_maxima(c, REFINE_WINDOW_DB, REFINE_PER_RISE) for c in rises))
        new = []
        for i in sorted(idx):
            lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
            if hi > lo:
                new.extend(np.geomspace(lo, hi, REFINE_POINTS + 2)[1:-1])
        new = np.setdiff1d(np.unique(np.round(new, 12)), f)
        if new.size == 0:
            break
        add = np.array([pseudo_sensitivity(lp, new, A, threads=threads).s_meas_db for lp in loops])
        f = np.concatenate([f, new])
        s = np.concatenate([s, add], axis=1)
        order = np.argsort(f, kind="stable")
        f, s = f[order], s[:, order]
    return f, s


def _local_maxima(c, window_db, limit=None):
    """Indices of the local maxima of ``c`` (ends included) at most ``window_db`` below its
    maximum; the ``limit`` highest of them if given."""
    c = np.where(np.isfinite(c), c, -np.inf)
    if not np.isfinite(c).any():
        return set()
    lo = np.concatenate([[-np.inf], c[:-1]])
    hi = np.concatenate([c[1:], [-np.inf]])
    idx = np.flatnonzero((c >= lo) & (c >= hi) & (c >= np.max(c) - window_db))
    return set(idx[np.argsort(-c[idx], kind="stable")][:limit].tolist())


def _message(ks, peaks, peak0, impr, rise, rise_hz, has_band, k_rec, tol, min_impr, fc):
    """The recommendation, or why there is none: one sentence."""
    if k_rec is not None:
        i = list(ks).index(k_rec)
        return (f"k = {k_rec:g} (rho = {1e3 * rho_for(fc, k_rec):.3g} ms): S_sigma peak {peaks[i]:.2f} dB "
                f"({peaks[i] - peak0:+.2f} dB against no TR, largest rise {rise[i]:+.2f} dB at {rise_hz[i]:.4g} Hz), "
                f"band improved by {impr[i]:.2f} dB")
    if not has_band:
        return ("time regularization does not help here: quantization degrades no band below the crossover "
                "(no band to improve); no k is recommended")
    held = [i for i, p in enumerate(peaks) if p <= peak0 + tol]
    if not held:
        j = int(np.argmin(peaks))
        return (f"time regularization does not help here: every k raises the S_sigma peak by more than {tol:g} dB "
                f"(least: k = {ks[j]:g}, {peaks[j] - peak0:+.2f} dB, largest rise {rise[j]:+.2f} dB at "
                f"{rise_hz[j]:.4g} Hz); no k is recommended")
    best = max(held, key=lambda i: impr[i] if np.isfinite(impr[i]) else -np.inf)
    return (f"time regularization does not help here: the k that keep the peak improve the band by at most "
            f"{impr[best]:.2f} dB (k = {ks[best]:g}), below {min_impr:g} dB; no k is recommended")


def _robust_choice(nominal, unc, ks, f, A, fc, band, tol, k_nominal, *, n, seed, percentile, executor, progress, out):
    """Monte Carlo runs for no TR and each k over the same samples, and the choice they give."""
    from pathlib import Path

    from ..scale.robustness import monte_carlo
    runs = []
    for k in [0.0, *ks]:
        sub = None if out is None else Path(out) / f"mc_k_{k:g}"
        runs.append(monte_carlo(apply_setting(nominal, "k", k, fc), unc, f, A, n=n, seed=seed,
                                percentiles=(percentile,), executor=executor, progress=progress, out=sub,
                                label="no TR" if k == 0 else f"TR - {k:g} fc"))
    curves = [r.percentile_db(percentile) for r in runs]
    peaks = np.array([float(np.max(c)) for c in curves])
    with np.errstate(invalid="ignore"):
        gain = np.array([float(np.mean((curves[0] - c)[band])) if band.any() else np.nan for c in curves[1:]])
    ok = peaks[1:] <= peaks[0] + tol
    scored = ok & np.isfinite(gain)
    if not ok.any():
        k_rob = None
    elif scored.any():
        best = np.max(gain[scored])
        k_rob = float(min(k for k, g, a in zip(ks, gain, scored) if a and g == best))
    else:  # no band (or no finite improvement in it): the nominal rule on the percentile curves
        k_rob = float(ks[ok].min())
    p = f"{percentile:g}th-percentile"
    if k_rob == k_nominal:
        note = (f"the nominal and the robust ({p}) choices agree"
                + ("" if k_rob is not None else ": no k holds the peak"))
    elif k_rob is None:
        note = f"no k keeps the {p} peak within {tol:g} dB of the no-TR {p} peak (nominal choice: k = {k_nominal:g})"
    else:
        i = list(ks).index(k_rob)
        why = "" if k_nominal is None else (
            f"; k = {k_nominal:g} raises the {p} peak by {peaks[1 + list(ks).index(k_nominal)] - peaks[0]:.2f} dB"
            if not ok[list(ks).index(k_nominal)] else
            f"; k = {k_nominal:g} holds the peak but improves the band's {p} less "
            f"({gain[list(ks).index(k_nominal)]:.2f} dB against {gain[i]:.2f} dB)")
        note = (f"robust choice k = {k_rob:g} ({p} peak {peaks[1 + i]:.2f} dB, band improvement {gain[i]:.2f} dB), "
                f"nominal choice k = {'none' if k_nominal is None else f'{k_nominal:g}'}{why}")
    div = {("no_tr" if k == 0 else f"{k:g}"): r.diverged_fraction for k, r in zip([0.0, *ks], runs)}
    return RobustTRChoice(float(percentile), n, seed, ks, peaks[1:], float(peaks[0]), gain, ok, k_rob, k_nominal, note,
                          div, tuple(runs))
