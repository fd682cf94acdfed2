"""Parameter sweeps: a grid over loop settings times frequency, in independent
picklable chunks, written incrementally to a folder so that an interrupted sweep
resumes where it stopped.

Settings a grid may vary (``apply_setting``):

=============== ==========================================================
``k``           TR safety factor: ``rho = 1/(2 k f_c)``, ``f_c`` the design
                crossover ``fc_hz`` of ``sweep`` (default: the loop's SIDF
                crossover); ``0`` means no time regularization
``rho``         TR hold in s (``0``: none)
``q``           quantization step (``0``: none)
``bits``        quantizer bits over the loop's quantizer range (or ``range``)
``noise_level`` noise std (gaussian) or max amplitude (uniform)
``noise_seed``  noise seed
``plant_gain``  multiplies the plant
``gamma``       reset coefficient of the controller
``amplitude``   reference amplitude
=============== ==========================================================
"""
from __future__ import annotations

import csv
import hashlib
import itertools
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _validate as V
from .loop import Loop, TimeRegularization, rho_for
from .metrics import SigmaPoint, _check_freqs, quantization_floor_db, s_sigma_points, steady_options
from .simulation.sinusoid import DEFAULT_MAX_STEPS
from .sensor import Noise, Quantizer, Sensor

SETTINGS = ("k", "rho", "q", "bits", "noise_level", "noise_seed", "plant_gain", "gamma", "amplitude")


def apply_setting(loop, name, value, fc_hz=None):
    """Return a copy of ``loop`` with one named setting changed (see module docs)."""
    V.choice("setting", name, set(SETTINGS))
    if name == "k":
        k = V.real_scalar("k", value, nonnegative=True)
        if k == 0:
            return loop.with_(time_regularization=None)
        fc = fc_hz if fc_hz is not None else loop.margins().fc_hz
        return loop.with_(time_regularization=TimeRegularization(rho_for(fc, k)))
    if name == "rho":
        rho = V.real_scalar("rho", value, nonnegative=True)
        return loop.with_(time_regularization=None if rho == 0 else TimeRegularization(rho))
    if name == "q":
        q = V.real_scalar("q", value, nonnegative=True)
        return loop.with_(sensor=Sensor(Quantizer(q=q) if q > 0 else None, loop.sensor.noise))
    if name == "bits":
        qz = loop.sensor.quantizer
        if qz is None or qz.range is None:
            raise ValueError("bits: the loop's quantizer needs a range (Quantizer(range=..., bits=...))")
        return loop.with_(sensor=Sensor(Quantizer(range=qz.range, bits=value), loop.sensor.noise))
    if name in ("noise_level", "noise_seed"):
        nz = loop.sensor.noise or Noise("gaussian", 0.0, 0)
        nz = Noise(nz.kind, value, nz.seed) if name == "noise_level" else Noise(nz.kind, nz.level, value)
        return loop.with_(sensor=Sensor(loop.sensor.quantizer, nz))
    if name == "plant_gain":
        g = V.real_scalar("plant_gain", value, positive=True)
        return loop.with_(plant=g * loop.plant)
    if name == "gamma":
        return loop.with_(controller=loop.controller.with_gamma(value))
    return loop  # amplitude: not a loop setting


@dataclass(frozen=True)
class SweepChunk:
    """One setting of the grid, all frequencies: independent and picklable."""

    index: int
    settings: dict
    loop: Loop
    freqs_hz: tuple
    amplitude: float
    fc_hz: float
    options: dict


def _chunk_loop(ch):
    loop = ch.loop
    # plant gain first so that k refers to the nominal crossover (the paper's robustness question)
    for name in sorted(ch.settings, key=lambda n: n != "plant_gain"):
        loop = apply_setting(loop, name, ch.settings[name], ch.fc_hz)
    return loop, float(ch.settings.get("amplitude", ch.amplitude))


def _rows(ch, loop, A, res, off):
    rows = []
    for j, f in enumerate(ch.freqs_hz):
        i = off + j
        rows.append({**ch.settings, "freq_hz": f, "amplitude": A, "rho": loop.rho, "q": loop.sensor.q,
                     "s_meas_db": float(20 * np.log10(res["s_meas"][i])),
                     "s_true_db": float(20 * np.log10(res["s_true"][i])),
                     "s_meas_p05_db": float(20 * np.log10(res["s_meas_band"][i, 0])),
                     "s_meas_median_db": float(20 * np.log10(res["s_meas_band"][i, 1])),
                     "s_meas_p95_db": float(20 * np.log10(res["s_meas_band"][i, 2])),
                     "resets_per_period": float(res["resets_per_period"][i]),
                     "converged": bool(res["converged"][i]), "diverged": bool(res["diverged"][i]),
                     "n_periods": int(res["n_periods"][i]), "reason": res["reason"][i],
                     "t_ss": float(res["t_ss"][i]),
                     "floor_db": quantization_floor_db(loop.sensor.q, A)})
    return rows


def run_chunks(chunks, jobs=None):
    """Run chunks in one kernel call; returns a list of row lists."""
    points, built = [], []
    for ch in chunks:
        loop, A = _chunk_loop(ch)
        built.append((loop, A, len(points)))
        points += [SigmaPoint(loop, float(f), A) for f in ch.freqs_hz]
    opts = chunks[0].options
    res = s_sigma_points(points, jobs=jobs, steady=opts["steady"], max_steps=opts["max_steps"])
    return [_rows(ch, loop, A, res, off) for ch, (loop, A, off) in zip(chunks, built)]


def _run_in_worker(chunk):
    import numba
    numba.set_num_threads(1)
    return chunk.index, run_chunks([chunk], jobs=1)[0]


@dataclass(frozen=True)
class SweepResult:
    """Tidy table: one row per (setting, frequency) point."""

    rows: list
    grid: dict
    freqs_hz: np.ndarray

    def column(self, name):
        return np.array([r[name] for r in self.rows])

    def select(self, **settings):
        """Rows whose settings equal the given values."""
        return SweepResult([r for r in self.rows if all(r.get(k) == v for k, v in settings.items())],
                           self.grid, self.freqs_hz)

    def to_csv(self, path):
        keys = list(self.rows[0].keys())
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(self.rows)
        return Path(path)

    def __len__(self):
        return len(self.rows)


def _manifest(loop, grid, freqs, amplitude, options, fc_hz=None):
    d = {"loop": loop.describe(), "grid": grid, "freqs_hz": list(map(float, freqs)), "amplitude": amplitude,
         "options": {"steady": options["steady"].to_dict()}}
    if fc_hz is not None:  # an explicit crossover for the k setting (the default follows from the loop)
        d["fc_hz"] = float(fc_hz)
    d["hash"] = hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return d


def sweep(loop, grid, freqs_hz, amplitude, *, out=None, resume=True, jobs=None, progress=True, block=8,
          fc_hz=None, steady=None, max_steps=DEFAULT_MAX_STEPS, n_periods=None, n_tau=None, min_transient_periods=None,
          rtol=None):
    """S_sigma over a grid of loop settings times frequency.

    Parameters
    ----------
    loop : Loop
        The nominal loop.
    grid : dict
        Setting name -> list of values (names in ``clegg.sweeps.SETTINGS``); the
        sweep runs their Cartesian product.
    freqs_hz : array_like
        Reference frequencies in Hz.
    amplitude : float
        Reference amplitude (unless ``amplitude`` is in the grid).
    out : path, optional
        Folder for incremental results: one JSON file per finished setting and a
        manifest; with ``resume=True`` finished settings of the same sweep are not rerun.
    jobs : int, optional
        ``None``: in this process, all cores through the kernel's threads;
        ``N > 1``: N worker processes, one chunk each.
    progress : bool
        Show a progress bar (points done, time left).
    block : int
        Settings per kernel call in-process.
    fc_hz : float, optional
        Design crossover in Hz that a ``k`` setting refers to (``rho = 1/(2 k fc_hz)``); default:
        the SIDF crossover of ``loop`` (a paper's table may state another, e.g. the mass
        system's wc = 942 rad/s where its SIDF loop crosses at 1075.5 rad/s).

    Returns
    -------
    SweepResult
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    if not isinstance(grid, dict) or not grid:
        raise TypeError(f"grid must be a non-empty dict of setting -> values, got {grid!r}")
    for k, vals in grid.items():
        V.choice("grid key", k, set(SETTINGS))
        if isinstance(vals, (str, bytes)) or not hasattr(vals, "__iter__") or len(list(vals)) == 0:
            raise ValueError(f"grid[{k!r}] must be a non-empty list of values, got {vals!r}")
    f = _check_freqs(loop, freqs_hz)
    A = V.real_scalar("amplitude", amplitude, positive=True)
    if jobs is not None:
        V.integer("jobs", jobs, low=1)
    steady = steady_options(steady, n_periods=n_periods, n_tau=n_tau, min_transient_periods=min_transient_periods,
                            rtol=rtol)
    options = {"steady": steady, "max_steps": max_steps}
    keys = list(grid)
    combos = [dict(zip(keys, (v.item() if hasattr(v, "item") else v for v in c)))
              for c in itertools.product(*(list(grid[k]) for k in keys))]
    if fc_hz is not None:
        fc_hz = V.real_scalar("fc_hz", fc_hz, positive=True)
    fc = (fc_hz if fc_hz is not None else loop.margins().fc_hz) if "k" in grid else None
    chunks = [SweepChunk(i, c, loop, tuple(map(float, f)), A, fc, options) for i, c in enumerate(combos)]
    done = {}
    outdir = None
    if out is not None:
        outdir = Path(out)
        outdir.mkdir(parents=True, exist_ok=True)
        man = _manifest(loop, {k: list(v) for k, v in grid.items()}, f, A, options, fc_hz)
        mpath = outdir / "sweep.json"
        if resume and mpath.exists():
            old = json.loads(mpath.read_text())
            if old.get("hash") != man["hash"]:
                raise ValueError(f"out={str(outdir)!r} holds a different sweep (manifest hash {old.get('hash')}); "
                                 "use another folder or resume=False")
            for p in outdir.glob("chunk_*.json"):
                d = json.loads(p.read_text())
                done[d["index"]] = d["rows"]
        elif not resume:
            for p in outdir.glob("chunk_*.json"):
                p.unlink()
        mpath.write_text(json.dumps(man, indent=1, default=str))
    todo = [c for c in chunks if c.index not in done]
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(chunks) * len(f), initial=len(done) * len(f), unit="pt", desc="sweep",
                   disable=None, leave=False)

    def finish(index, rows):
        done[index] = rows
        if outdir is not None:
            tmp = outdir / f".chunk_{index:05d}.tmp"
            tmp.write_text(json.dumps({"index": index, "rows": rows}, default=float))
            os.replace(tmp, outdir / f"chunk_{index:05d}.json")
        if bar is not None:
            bar.update(len(rows))

    try:
        if jobs is not None and jobs > 1 and len(todo) > 1:
            # spawn, not fork: the kernel's OpenMP runtime may already run in this process
            with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
                futs = [ex.submit(_run_in_worker, c) for c in todo]
                for fu in as_completed(futs):
                    finish(*fu.result())
        else:
            for s in range(0, len(todo), block):
                part = todo[s:s + block]
                for c, rows in zip(part, run_chunks(part, jobs=jobs)):
                    finish(c.index, rows)
    finally:
        if bar is not None:
            bar.close()
    rows = [r for i in sorted(done) for r in done[i]]
    return SweepResult(rows, {k: list(v) for k, v in grid.items()}, f)
