"""Turn loops into the arrays of the kernel, call it once, unpack the results."""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..discretize import tustin_controller, zoh
from ..lti import abcd
from ..sensor import NOISE_KINDS
from .kernel import get_kernel


@dataclass(frozen=True)
class LoopArrays:
    """One loop, discretized: everything the kernel needs (no Python objects)."""

    Pa: np.ndarray
    Pb: np.ndarray
    Pc: np.ndarray
    Ka: np.ndarray
    Kb: np.ndarray
    Kc: np.ndarray
    Kd: float
    Rm: np.ndarray
    Rn: np.ndarray
    Tc: np.ndarray
    Td: float
    q: float
    noise_kind: int
    noise_level: float
    seed: int
    hold: float  # integer number of samples (Loop.hold_samples), held as a float
    delay: int
    coordinates: str


def loop_arrays(loop):
    """Discretize ``loop`` (ZOH plant, Tustin controller) into ``LoopArrays``."""
    T = loop.T
    Ap, Bp, Cp, _ = abcd(loop.plant)
    Pa, Pb = zoh(Ap, Bp, T)
    dc = tustin_controller(loop.controller.realization(), T, loop.reset_coordinates)
    nz = loop.sensor.noise
    return LoopArrays(Pa, Pb, Cp[0].copy(), dc.Ad, dc.Bd, dc.Cd, dc.Dd, dc.Rm, dc.Rn, dc.Ctd, dc.Dtd,
                      loop.sensor.q, 0 if loop.sensor.noise_level == 0 else NOISE_KINDS[nz.kind],
                      loop.sensor.noise_level, 0 if nz is None else nz.seed,
                      float(loop.hold_samples), loop.delay, loop.reset_coordinates)


@dataclass
class BatchOutput:
    pmax_e: np.ndarray
    pmax_em: np.ndarray
    pres: np.ndarray
    y: np.ndarray
    ym: np.ndarray
    u: np.ndarray
    reset: np.ndarray
    div_k: np.ndarray
    div_v: np.ndarray
    n_resets: np.ndarray


def run(arrays, n_steps, *, amp=None, fT=None, r_tab=None, d_tab=None, rec_from=None, n_rec=0,
        record=False, thresh=None, jobs=None):
    """Run a batch of loops.

    Parameters
    ----------
    arrays : list of LoopArrays
        All with the same plant and controller orders.
    n_steps : array of int
        Samples to simulate per loop.
    amp, fT : arrays, optional
        Sinusoidal reference ``amp * sin(2 pi fT k)`` (``fT`` = f/fs, cycles per sample).
    r_tab, d_tab : 2-D arrays, optional
        Reference and input-disturbance tables (one row per loop) instead.
    rec_from, n_rec : per-period statistics from period ``rec_from`` on, ``n_rec`` periods.
    record : bool
        Keep the full traces (y, y_meas, u, reset flags).
    """
    nb = len(arrays)
    if nb == 0:
        raise ValueError("run: empty batch")
    shapes = {(a.Pa.shape[0], a.Ka.shape[0]) for a in arrays}
    if len(shapes) != 1:
        raise ValueError(f"run: all loops of a batch need the same plant and controller orders, got {shapes}")
    n_steps = np.asarray(n_steps, dtype=np.int64).reshape(nb)
    N = int(n_steps.max())

    def stack(name, dtype=float):
        return np.ascontiguousarray(np.array([getattr(a, name) for a in arrays], dtype=dtype))

    amp = np.zeros(nb) if amp is None else np.asarray(amp, float).reshape(nb)
    fT = np.zeros(nb) if fT is None else np.asarray(fT, float).reshape(nb)
    r_tab = np.zeros((0, 0)) if r_tab is None else np.ascontiguousarray(r_tab, dtype=float)
    d_tab = np.zeros((0, 0)) if d_tab is None else np.ascontiguousarray(d_tab, dtype=float)
    rec_from = np.zeros(nb, np.int64) if rec_from is None else np.asarray(rec_from, np.int64).reshape(nb)
    if thresh is None:
        thresh = np.full(nb, 1e300)
    thresh = np.asarray(thresh, float).reshape(nb)
    shape_tr = (nb, N) if record else (0, 0)
    out = BatchOutput(np.zeros((nb, n_rec)), np.zeros((nb, n_rec)), np.zeros((nb, n_rec), np.int64),
                      np.empty(shape_tr), np.empty(shape_tr), np.empty(shape_tr),
                      np.zeros(shape_tr, np.bool_), np.full(nb, -1, np.int64), np.zeros(nb),
                      np.zeros(nb, np.int64))
    order = np.argsort(-n_steps, kind="stable").astype(np.int64)
    n_chunks = int(min(nb, jobs or numba.get_num_threads()))
    run_batch = get_kernel(*next(iter(shapes)))
    run_batch(stack("Pa"), stack("Pb"), stack("Pc"), stack("Ka"), stack("Kb"), stack("Kc"), stack("Kd"),
              stack("Rm"), stack("Rn"), stack("Tc"), stack("Td"), stack("q"), stack("noise_kind", np.int64),
              stack("noise_level"), stack("seed", np.uint64), stack("hold"), stack("delay", np.int64),
              amp, fT, r_tab, d_tab, n_steps, thresh, rec_from,
              out.pmax_e, out.pmax_em, out.pres, out.y, out.ym, out.u, out.reset, out.div_k, out.div_v,
              out.n_resets, order, n_chunks)
    if record:  # samples never simulated (shorter loops, divergence) are NaN, not garbage
        for b in range(nb):
            stop = n_steps[b] if out.div_k[b] < 0 else out.div_k[b]
            for tr in (out.y, out.ym, out.u):
                tr[b, stop:] = np.nan
    return out
