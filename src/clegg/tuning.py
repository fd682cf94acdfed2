"""Time-regularization tuning (paper section IV-B/C): the hold ``rho = 1/(2 k f_c)``
and the trade-off between low-frequency improvement and the S_sigma peak."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _validate as V
from .loop import Loop, rho_for
from .metrics import pseudo_sensitivity
from .sensor import Sensor
from .results import TableResult
from .sweeps import sweep

__all__ = ["rho_for", "tune_time_regularization", "TRTuning"]


@dataclass(frozen=True)
class TRTuning(TableResult):
    """Outcome of ``tune_time_regularization``.

    Attributes
    ----------
    k, rho : safety factors and the holds they give (s), from the design crossover ``fc_hz`` (Hz;
        the nominal SIDF crossover unless one was given).
    peak_db : S_sigma peak (dB) per k; ``peak_no_tr_db`` without time regularization.
    lf_improvement_db : mean S_sigma reduction (dB) over ``band_hz``, the band where
        quantization raises S_sigma by more than ``band_excess_db`` above max(ideal, floor).
    recommended_k : smallest k (longest hold) whose peak stays within ``peak_tol_db`` of
        the loop without TR; ``None`` if no k does.
    robustness : one row per plant gain: the peaks with and without TR at the
        recommended k (rho kept at its nominal value), and whether the peak still holds.
    table : the whole sweep (SweepResult), one row per (gain, k, frequency).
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

    def rows(self):
        return [{"k": float(k), "rho_s": float(r), "peak_db": float(p), "lf_improvement_db": float(i)}
                for k, r, p, i in zip(self.k, self.rho, self.peak_db, self.lf_improvement_db)]

    def to_dict(self):
        return {"rows": self.rows(), "peak_no_tr_db": self.peak_no_tr_db, "band_hz": self.band_hz,
                "recommended_k": self.recommended_k, "peak_tol_db": self.peak_tol_db, "fc_hz": self.fc_hz,
                "robustness": self.robustness}

    def plot(self, **kwargs):
        from .plotting import plot_tr_tuning
        return plot_tr_tuning(self, **kwargs)


def tune_time_regularization(loop, k_grid, freqs_hz, amplitude, *, peak_tol_db=0.5, band_excess_db=3.0,
                             gains=None, fc_hz=None, jobs=None, progress=False, out=None):
    """Run the paper's k study on ``loop`` and recommend a safety factor.

    Parameters
    ----------
    loop : Loop
        The loop with its sensor (quantizer, noise), without time regularization.
    k_grid : sequence of float
        Safety factors to try, > 0 (``rho = 1/(2 k f_c)``, ``f_c = fc_hz``).
    freqs_hz : array_like
        S_sigma frequencies in Hz.
    amplitude : float
        Reference amplitude.
    peak_tol_db : float
        How far above the no-TR peak a k may raise the S_sigma peak.
    band_excess_db : float
        Excess over max(ideal S_sigma, quantization floor) that marks the band where
        quantization degrades the loop.
    gains : sequence of float, optional
        Plant gains for the robustness check (e.g. 0.7 .. 1.3); rho stays at its nominal value.
    fc_hz : float, optional
        Design crossover in Hz of the tuning rule; default: the SIDF crossover of ``loop``. The
        band of low-frequency improvement is taken below it.
    out : path, optional
        Folder for the sweep's incremental results (resumable).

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
    (2.5, [5.5, 3.9])
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    ks = np.array([V.real_scalar("k_grid", k, positive=True) for k in k_grid], float)
    if ks.size == 0:
        raise ValueError("k_grid must not be empty")
    tol = V.real_scalar("peak_tol_db", peak_tol_db, nonnegative=True)
    gl = [1.0] + [V.real_scalar("gains", g, positive=True) for g in (gains or []) if g != 1.0]
    nominal = loop.with_(time_regularization=None)
    if fc_hz is not None:
        fc_hz = V.real_scalar("fc_hz", fc_hz, positive=True)
    fc = nominal.margins().fc_hz if fc_hz is None else fc_hz
    A = V.real_scalar("amplitude", amplitude, positive=True)
    res = sweep(nominal, {"plant_gain": gl, "k": [0.0] + ks.tolist()}, freqs_hz, A, jobs=jobs,
                progress=progress, out=out, fc_hz=fc_hz)
    f = res.freqs_hz
    ideal = pseudo_sensitivity(nominal.with_(sensor=Sensor()), f, A, jobs=jobs)

    def curve(g, k):
        return res.select(plant_gain=g, k=k).column("s_meas_db")

    base = curve(1.0, 0.0)
    floor = res.rows[0]["floor_db"]
    band = (base - np.maximum(ideal.s_meas_db, floor) > band_excess_db) & (f < fc)
    peak0 = float(np.nanmax(base))
    peaks = np.array([np.nanmax(curve(1.0, k)) for k in ks])
    impr = np.array([np.mean((base - curve(1.0, k))[band]) if band.any() else np.nan for k in ks])
    ok = [k for k, p in zip(ks, peaks) if p <= peak0 + tol]
    k_rec = float(min(ok)) if ok else None
    rob = []
    for g in gl:
        p0 = float(np.nanmax(curve(g, 0.0)))
        pr = float(np.nanmax(curve(g, k_rec))) if k_rec is not None else np.nan
        rob.append({"plant_gain": g, "peak_no_tr_db": p0, "peak_recommended_db": pr,
                    "holds": bool(k_rec is not None and pr <= p0 + tol)})
    band_hz = (float(f[band].min()), float(f[band].max())) if band.any() else None
    return TRTuning(ks, np.array([rho_for(fc, k) for k in ks]), peaks, impr, peak0, band_hz, k_rec, tol, fc, rob, res)
