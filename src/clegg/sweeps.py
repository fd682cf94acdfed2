"""Parameter sweeps: a grid over loop settings times frequency, in independent
picklable chunks, written incrementally to a folder so that an interrupted sweep
resumes where it stopped.

This module expands grids and builds the tables; ``clegg.executors`` runs the chunks
(in-process, in worker processes or on any ``concurrent.futures`` executor) and ``clegg.store``
keeps the finished ones on disk.

Settings a grid may vary (``apply_setting``):

=============== ==========================================================
``k``           TR safety factor: ``rho = 1/(2 k f_c)``, ``f_c`` the design
                crossover ``fc_hz`` of ``sweep`` (default: the loop's SIDF
                crossover); ``0`` means no time regularization
``rho``         TR hold in s (``0``: none)
``q``           quantization step (``0``: none)
``bits``        quantizer bits over the loop's quantizer ``full_scale``
``noise_level`` noise std (gaussian) or max amplitude (uniform)
``noise_seed``  noise seed
``plant_gain``  multiplies the plant
``gamma``       reset coefficient of the controller
``amplitude``   reference amplitude
=============== ==========================================================
"""
from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass

import numpy as np

from . import _validate as V
from .executors import parallelism, run_stored
from .fileio import write_csv
from .loop import Loop, TimeRegularization, rho_for
from .metrics import SigmaPoint, _check_freqs, quantization_floor_db, s_sigma_points, steady_options
from .simulation.sinusoid import DEFAULT_MAX_STEPS, estimate_steps, refuse_budget
from .sensor import Noise, Quantizer, Sensor
from .simulation import DivergenceWarning
from .results import TableResult
from .store import ChunkStore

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
        if qz is None or qz.full_scale is None:
            raise ValueError("bits: the loop's quantizer needs a full scale (Quantizer(full_scale=..., bits=...))")
        return loop.with_(sensor=Sensor(Quantizer(full_scale=qz.full_scale, bits=value), loop.sensor.noise))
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


#: Settings that change the sampled base-linear loop, hence the transient and so the work of a
#: point; the others (hold, quantizer, noise, gamma, amplitude) do not.
_WORK_SETTINGS = ("plant_gain",)


def check_budget(chunks, steady, max_steps):
    """Refuse a sweep, before anything runs, whose worst case (every point running to
    ``steady.max_periods``) needs more than ``max_steps`` loop-steps in all."""
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    groups = {}
    for ch in chunks:
        key = tuple((k, ch.settings[k]) for k in _WORK_SETTINGS if k in ch.settings)
        groups.setdefault(key, []).append(ch)
    worst = 0
    for members in groups.values():
        loop, A = _chunk_loop(members[0])
        _, w = estimate_steps([SigmaPoint(loop, float(x), A) for x in members[0].freqs_hz], steady)
        worst += w * len(members)
    if worst > max_steps:
        refuse_budget(chunks[0].freqs_hz, worst, max_steps, steady)


def _chunk_loop(ch):
    loop = ch.loop
    # plant gain first so that k refers to the nominal crossover (the paper's robustness question)
    for name in sorted(ch.settings, key=lambda n: n != "plant_gain"):
        loop = apply_setting(loop, name, ch.settings[name], ch.fc_hz)
    return loop, float(ch.settings.get("amplitude", ch.amplitude))


#: Row columns in front of the per-point fields of the S_sigma driver (which follow in the order
#: the driver returns them, so that new fields flow into the table without a change here).
_DB_FIELDS = ("s_meas", "s_true")
#: (n, 3) fields of quantiles of the per-period maxima, one dB column each.
_BAND_FIELDS = {"s_meas_band": "s_meas", "s_true_band": "s_true"}
_BAND_COLUMNS = ("p05", "median", "p95")


def _plain(v):
    return v.item() if hasattr(v, "item") else v


def point_fields(res, i):
    """Every per-point field of the S_sigma driver's result ``res`` at point ``i`` as plain values,
    in the driver's order: S_sigma ratios as dB (``s_meas_db``, ``s_true_db``), the bands as three
    dB columns each (``s_meas_p05_db``, ``s_meas_median_db``, ``s_meas_p95_db``, ...)."""
    out = {}
    for name, arr in res.items():
        if name in _DB_FIELDS:
            out[f"{name}_db"] = float(20 * np.log10(arr[i]))
        elif name in _BAND_FIELDS:
            for col, v in zip(_BAND_COLUMNS, arr[i]):
                out[f"{_BAND_FIELDS[name]}_{col}_db"] = float(20 * np.log10(v))
        else:
            out[name] = _plain(arr[i])
    return out


def _rows(ch, loop, A, res, off):
    """One row per frequency of chunk ``ch``: its settings, the point and every per-point field
    of ``res`` (``point_fields``)."""
    return [{**ch.settings, "freq_hz": f, "amplitude": A, "rho": loop.rho, "q": loop.sensor.q,
             **point_fields(res, off + j), "floor_db": quantization_floor_db(loop.sensor.q, A)}
            for j, f in enumerate(ch.freqs_hz)]


def run_chunks(chunks, threads=None):
    """Run chunks in one kernel call; returns a list of row lists.

    A setting whose loop is unstable is simulated like the others: the S_sigma driver detects the
    divergence and marks its rows (``diverged``, ``reason``); the other settings are not affected.
    """
    points, built = [], []
    for ch in chunks:
        loop, A = _chunk_loop(ch)
        built.append((loop, A, len(points)))
        points += [SigmaPoint(loop, float(f), A) for f in ch.freqs_hz]
    res = s_sigma_points(points, threads=threads, **chunks[0].options)
    return [_rows(ch, loop, A, res, off) for ch, (loop, A, off) in zip(chunks, built)]


def _run_in_worker(chunk):
    import numba
    numba.set_num_threads(1)
    return run_chunks([chunk], threads=1)[0]


@dataclass(frozen=True)
class SweepResult(TableResult):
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

    def plot(self, ax=None, title=None, true_error=False):
        """S_sigma (dB) over frequency (Hz), one curve per setting; returns the figure."""
        from .plotting import plot_sweep
        return plot_sweep(self, ax=ax, title=title, true_error=true_error)

    def to_csv(self, path):
        """Write the table as CSV (atomically); returns the path."""
        return write_csv(path, self.rows)

    def __len__(self):
        return len(self.rows)


def expand_grid(grid):
    """Validate a grid ``{setting: values}`` and return ``(grid as lists, combinations)``.

    Each value sequence is read once (a generator is fine); the combinations are the
    Cartesian product, in the order of the grid's keys, as plain Python scalars.
    """
    if not isinstance(grid, dict) or not grid:
        raise TypeError(f"grid must be a non-empty dict of setting -> values, got {grid!r}")
    lists = {}
    for k, vals in grid.items():
        V.choice("grid key", k, set(SETTINGS))
        if isinstance(vals, (str, bytes)) or not hasattr(vals, "__iter__"):
            raise ValueError(f"grid[{k!r}] must be a non-empty list of values, got {vals!r}")
        vals = [_plain(v) for v in vals]
        if not vals:
            raise ValueError(f"grid[{k!r}] must be a non-empty list of values, got {vals!r}")
        lists[k] = vals
    keys = list(lists)
    combos = [dict(zip(keys, c)) for c in itertools.product(*(lists[k] for k in keys))]
    return lists, combos


def _options_record(options):
    """Analysis options as plain data (an options object contributes its ``to_dict()``)."""
    return {k: (v.to_dict() if hasattr(v, "to_dict") else v) for k, v in options.items()}


def _manifest(loop, grid, freqs, amplitude, fc_hz, options):
    """What identifies a sweep's results: the loop's realization (``Loop.fingerprint_parts``) and
    every analysis argument, as named parts (a folder holding another sweep names those that differ)."""
    return {**loop.fingerprint_parts(), "grid": grid, "freqs_hz": list(map(float, freqs)), "amplitude": amplitude,
            "fc_hz": fc_hz, "options": _options_record(options)}


def sweep(loop, grid, freqs_hz, amplitude, *, out=None, resume=True, threads=None, workers=None, executor=None,
          progress=True,
          block=8, fc_hz=None, steady=None, max_steps=DEFAULT_MAX_STEPS):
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
    threads : int, optional
        Kernel threads of a run in this process (default: all cores).
    workers : int, optional
        Run the settings in that many worker processes (one kernel thread each; default: in
        this process).
    executor : concurrent.futures.Executor, optional
        Run the settings there instead (one chunk per task, one kernel thread each), e.g. a Dask
        cluster's ``dask.distributed.Client(address).get_executor()``; results come back to this
        process, which alone writes ``out``. One of ``threads``, ``workers`` and ``executor``.
    progress : bool
        Show a progress bar (points done, time left).
    block : int
        Settings per kernel call in-process, >= 1.
    steady : SteadyState, optional
        Options of the steady-state detection (recorded in the folder's manifest).
    max_steps : float
        Work budget in loop-steps of each kernel batch; a batch whose worst case exceeds it is
        refused before it runs, with the estimate (not part of the manifest: it does not change
        results).
    fc_hz : float, optional
        Design crossover in Hz that a ``k`` setting refers to (``rho = 1/(2 k fc_hz)``); default:
        the SIDF crossover of ``loop`` (a paper's table may state another, e.g. the mass
        system's wc = 942 rad/s where its SIDF loop crosses at 1075.5 rad/s). Recorded in the
        folder's manifest.

    Returns
    -------
    SweepResult
        One row per (setting, frequency): the settings, ``freq_hz``, ``amplitude``, ``rho``,
        ``q``, the S_sigma values in dB, their spread, ``converged``, ``diverged``, ``reason``.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> res = clegg.sweep(loop, {"gamma": [0.0, 0.5]}, [100.0], 30e-6, progress=False)
    >>> len(res), res.column("gamma").tolist()
    (2, [0.0, 0.5])
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    lists, combos = expand_grid(grid)
    f = _check_freqs(loop, freqs_hz)
    A = V.real_scalar("amplitude", amplitude, positive=True)
    threads, workers, executor = parallelism("sweep", threads, workers, executor)
    block = V.integer("block", block, low=1)
    V.boolean("resume", resume)
    V.boolean("progress", progress)
    steady = steady_options(steady)
    options = {"steady": steady, "max_steps": max_steps}
    if fc_hz is not None:
        fc_hz = V.real_scalar("fc_hz", fc_hz, positive=True)
    fc = (fc_hz if fc_hz is not None else loop.margins().fc_hz) if "k" in lists else None
    for name, vals in lists.items():  # every value is checked before anything runs
        for v in vals:
            apply_setting(loop, name, v, fc)
    chunks = [SweepChunk(i, c, loop, tuple(map(float, f)), A, fc, options) for i, c in enumerate(combos)]
    store = None
    done = {}
    if out is not None:
        # keyed on what determines the results: the work budget does not
        store = ChunkStore(out, _manifest(loop, lists, f, A, fc, {"steady": steady}), n_chunks=len(chunks),
                           rows_per_chunk=len(f), resume=resume)
        done = store.open()
    todo = [c for c in chunks if c.index not in done]
    check_budget(todo, steady, max_steps)
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(chunks) * len(f), initial=len(done) * len(f), unit="pt", desc="sweep",
                   disable=None, leave=False)

    run_stored(todo, done, local=run_chunks, remote=_run_in_worker, store=store, bar=bar, threads=threads,
               workers=workers, executor=executor, block=block)
    rows = [r for i in sorted(done) for r in done[i]]
    n_div = sum(bool(r["diverged"]) for r in rows)
    if n_div:
        bad = [{k: r[k] for k in lists} for r in rows if r["diverged"]]
        warnings.warn(f"sweep: {n_div} of {len(rows)} points diverged (first at {bad[0]}); their S_sigma is NaN "
                      "and their rows are marked diverged=True", DivergenceWarning, stacklevel=2)
    return SweepResult(rows, lists, f)


