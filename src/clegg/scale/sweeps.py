"""Parameter sweeps: a grid over loop settings times frequency, in independent
picklable chunks, written incrementally to a folder so that an interrupted sweep
resumes where it stopped.

This module expands grids, says what a chunk (one setting, all frequencies) computes and builds the
table; ``clegg.scale.orchestrate`` runs the chunks on an executor (``clegg.scale.executors``: in
this process, in worker processes or on any ``concurrent.futures`` executor) and keeps the finished
ones on disk (``clegg.scale.store``).

Settings a grid may vary (``apply_setting``, the registry ``SETTINGS``):

================= ==========================================================
``k``             TR safety factor: ``rho = 1/(2 k f_c)``, ``f_c`` the design
                  crossover ``fc_hz`` of ``sweep`` (default: the loop's SIDF
                  crossover); ``0`` means no time regularization
``rho``           TR hold in s (``0``: none)
``q``             quantization step (``0``: none); the quantizer's other
                  fields (``mode``) are kept
``bits``          quantizer bits over the loop's quantizer ``full_scale``; the
                  other fields (``mode``) are kept
``noise_level``   noise std (gaussian) or max amplitude (uniform)
``noise_seed``    noise seed
``plant_gain``    multiplies the plant
``gamma``         reset coefficient of the controller
``amplitude``     reference amplitude
``reset_law``     the reset law as text (``clegg.reset_law.make_law``):
                  ``"zero_crossing"``, ``"band:DELTA"``, ``"hysteresis:DELTA"``,
                  ``"sector:EPS"``
``reset_delta_q`` ``delta`` of the loop's ``ResetBand`` or ``Hysteresis`` in
                  units of its quantization step: ``delta = reset_delta_q * Q``
                  (>= 0; Q > 0, after ``q`` or ``bits`` of the same grid)
================= ==========================================================

Each setting rebuilds the one component it sets with ``with_``/``dataclasses.replace``, so every
field it does not set is kept; ``k`` and ``rho`` both set the hold, ``q`` and ``bits`` both the
quantization step, ``reset_law`` and ``reset_delta_q`` both the reset law: a grid may give only one
of each pair.
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from .. import _validate as V
from .._describe import with_fields
from ..analysis.margins import loop_margins
from ..arithmetic import FixedPointOverflowWarning
from ..fileio import write_csv
from ..loop import Loop
from ..reset_law import make_law
from ..results import TableResult, frequency_span
from ..sensor import Noise, Quantizer
from ..simulation import DivergenceWarning
from ..simulation.metrics import SigmaPoint, quantization_floor_db, s_sigma_points, steady_options
from ..simulation.sinusoid import DEFAULT_MAX_STEPS, estimate_steps, refuse_budget
from ..timereg import TimeRegularization, rho_for
from .executors import executor_for
from .orchestrate import run_chunked
from .store import ChunkStore


def _with_hold(loop, rho):
    if rho == 0:
        return loop.with_(time_regularization=None)
    tr = loop.time_regularization
    return loop.with_(time_regularization=TimeRegularization(rho) if tr is None else with_fields(tr, rho=rho))


def default_fc_hz(loop):
    """The design crossover of the TR rule when none is given: the loop's SIDF crossover (Hz), which
    exists for the zero-crossing law only (a loop with another law must be given ``fc_hz``)."""
    if loop.reset_law.kind != "zero_crossing":
        raise ValueError(f"fc_hz: the default design crossover of k is the loop's SIDF crossover, which assumes the "
                         f"zero-crossing reset law; give fc_hz (Hz) for a loop with reset_law = {loop.reset_law!r}")
    return loop_margins(loop.with_(arithmetic=None)).fc_hz    # the design crossover: the ideal controller's


def _set_k(loop, value, fc_hz):
    k = V.real_scalar("k", value, nonnegative=True)
    if k == 0:
        return _with_hold(loop, 0.0)
    fc = fc_hz if fc_hz is not None else default_fc_hz(loop)
    return _with_hold(loop, rho_for(fc, k))


def _set_rho(loop, value, fc_hz):
    return _with_hold(loop, V.real_scalar("rho", value, nonnegative=True))


def _with_quantizer(loop, **changes):
    return loop.with_(sensor=with_fields(loop.sensor, quantizer=loop.sensor.quantizer.with_(**changes)))


def _set_q(loop, value, fc_hz):
    q = V.real_scalar("q", value, nonnegative=True)
    if loop.sensor.quantizer is None:
        return loop if q == 0 else loop.with_(sensor=with_fields(loop.sensor, quantizer=Quantizer(q=q)))
    return _with_quantizer(loop, q=q)


def _set_bits(loop, value, fc_hz):
    qz = loop.sensor.quantizer
    if qz is None or qz.full_scale is None:
        raise ValueError("bits: the loop's quantizer needs a full scale (Quantizer(full_scale=..., bits=...))")
    return _with_quantizer(loop, bits=value)


def _with_noise(loop, **changes):
    nz = loop.sensor.noise or Noise("gaussian", 0.0, 0)
    return loop.with_(sensor=with_fields(loop.sensor, noise=with_fields(nz, **changes)))


def _set_reset_delta_q(loop, value, fc_hz):
    m = V.real_scalar("reset_delta_q", value, nonnegative=True)
    law = loop.reset_law
    if law.kind not in ("band", "hysteresis"):
        raise ValueError(f"reset_delta_q sets delta = reset_delta_q * Q of the loop's ResetBand or Hysteresis; the "
                         f"loop's reset_law is {law!r}: give the loop one (e.g. reset_law=clegg.ResetBand(0.0))")
    q = loop.sensor.q
    if not q > 0:
        raise ValueError(f"reset_delta_q: delta is in units of the loop's quantization step Q, which must be > 0; "
                         f"the loop has {'no quantizer' if loop.sensor.quantizer is None else f'Q = {q!r}'}")
    return loop.with_(reset_law=type(law)(m * q))


def _set_plant_gain(loop, value, fc_hz):
    return loop.with_(plant=V.real_scalar("plant_gain", value, positive=True) * loop.plant)


@dataclass(frozen=True)
class Setting:
    """One setting a sweep grid may vary.

    ``sets`` are the paths in ``Loop.fingerprint_parts()`` that the setting may change (a path
    covers everything below it); two settings whose paths overlap set the same thing and may not
    be given together. ``what`` names that thing in messages; ``apply(loop, value, fc_hz)``
    returns the changed loop.
    """

    name: str
    sets: tuple
    what: str
    apply: object

    def overlaps(self, other):
        """True when this setting and ``other`` set the same part of the loop."""
        return any(a == b or a.startswith(b + ".") or b.startswith(a + ".") for a in self.sets for b in other.sets)


#: The settings of a grid, by name (module docs).
SETTINGS = {s.name: s for s in (
    Setting("k", ("time_regularization",), "the time-regularization hold rho", _set_k),
    Setting("rho", ("time_regularization",), "the time-regularization hold rho", _set_rho),
    Setting("q", ("sensor.quantizer",), "the quantization step", _set_q),
    Setting("bits", ("sensor.quantizer.q", "sensor.quantizer.bits"), "the quantization step", _set_bits),
    Setting("noise_level", ("sensor.noise.level",), "the noise level",
            lambda loop, v, fc: _with_noise(loop, level=V.real_scalar("noise_level", v, nonnegative=True))),
    Setting("noise_seed", ("sensor.noise.seed",), "the noise seed",
            lambda loop, v, fc: _with_noise(loop, seed=V.integer("noise_seed", v, low=0))),
    Setting("plant_gain", ("plant",), "the plant", _set_plant_gain),
    Setting("gamma", ("controller.reset.A_rho", "controller.reset.params.gamma", "controller.params.gamma"),
            "the reset coefficient", lambda loop, v, fc: loop.with_(controller=loop.controller.with_gamma(v))),
    Setting("amplitude", (), "the reference amplitude", lambda loop, v, fc: loop),  # not a loop setting
    Setting("reset_law", ("reset_law",), "the reset law",
            lambda loop, v, fc: loop.with_(reset_law=make_law(v, name="reset_law"))),
    Setting("reset_delta_q", ("reset_law",), "the reset law", _set_reset_delta_q),
)}


def apply_setting(loop, name, value, fc_hz=None):
    """Return a copy of ``loop`` with one named setting changed (see module docs); every field the
    setting does not set is kept."""
    V.choice("setting", name, set(SETTINGS))
    return SETTINGS[name].apply(loop, value, fc_hz)


def check_settings(names, where="grid"):
    """Refuse settings that set the same thing twice (``k`` and ``rho``; ``q`` and ``bits``).

    Raises
    ------
    ValueError
        Naming both keys and what they both set.
    """
    names = list(names)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if SETTINGS[a].overlaps(SETTINGS[b]):
                raise ValueError(f"{where}: {a!r} and {b!r} both set {SETTINGS[a].what}; give one of them")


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


def check_budget(grid, chunk, steady, max_steps, done=()):
    """Refuse a sweep, before anything runs, whose worst case (every point running to
    ``steady.max_periods``) needs more than ``max_steps`` loop-steps in all.

    O(number of work groups + finished chunks): the combinations of ``grid`` (a ``Grid``) are not
    built; ``chunk(i)`` builds the chunk of combination ``i``, one per group (the loop with that
    group's ``plant_gain``), and the chunks in ``done`` are not counted.
    """
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    work = [k for k in _WORK_SETTINGS if k in grid.lists]
    todo = {}  # group (the work settings' value indices) -> chunks still to run
    per_group = grid.n // math.prod(len(grid.lists[k]) for k in work)
    for g in itertools.product(*(range(len(grid.lists[k])) for k in work)):
        todo[g] = per_group
    for i in done:
        g = tuple(grid.digits(i)[k] for k in work)
        todo[g] -= 1
    worst, freqs = 0, None
    for g, count in todo.items():
        if count <= 0:
            continue
        ch = chunk(grid.index({k: j for k, j in zip(work, g)}))
        loop, A = _chunk_loop(ch)
        freqs = ch.freqs_hz
        _, w = estimate_steps([SigmaPoint(loop, float(x), A) for x in ch.freqs_hz], steady)
        worst += w * count
    if worst > max_steps:
        refuse_budget(freqs, worst, max_steps, steady)


def _chunk_loop(ch):
    loop = ch.loop
    # plant gain first so that k refers to the nominal crossover (the paper's robustness question);
    # reset_delta_q last, in units of the Q the grid's q or bits set
    for name in sorted(ch.settings, key=lambda n: (n != "plant_gain", n == "reset_delta_q")):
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
    """Tidy table: one row per (setting, frequency) point.

    Attributes
    ----------
    rows : list of dict
        One dict per point: the setting's grid values, ``freq_hz`` (Hz) and the results
        (``s_meas_db``, ... in dB).
    grid : dict
        The swept grid, ``{name: list of values}``.
    freqs_hz : ndarray
        Reference frequencies in Hz.
    """

    rows: list
    grid: dict
    freqs_hz: np.ndarray

    def _summary_size(self):
        n_set = len({tuple((k, str(r.get(k))) for k in self.grid) for r in self.rows})
        return f"{len(self.rows)} rows: {n_set} settings x {frequency_span(self.freqs_hz)}"

    def _summary_lines(self):
        grid = ", ".join(f"{k}: {list(v) if len(v) <= 6 else f'{len(v)} values'}" for k, v in self.grid.items())
        out = [f"grid {{{grid}}}"]
        finite = [r for r in self.rows if np.isfinite(r.get("s_meas_db", np.nan))]
        if finite:
            top = max(finite, key=lambda r: r["s_meas_db"])
            where = ", ".join(f"{k}={top.get(k)!r}" for k in self.grid)
            out.append(f"peak s_meas_db = {top['s_meas_db']:.4g} dB at {top['freq_hz']:.4g} Hz ({where})")
        diverged = sum(1 for r in self.rows if r.get("diverged"))
        nonconv = sum(1 for r in self.rows if not r.get("converged", True) and not r.get("diverged"))
        out.append(f"diverged points: {diverged}, steady state not established: {nonconv}")
        return out

    def column(self, name):
        """One column of the table as an array.

        Parameters
        ----------
        name : str
            Key of the rows (a grid name, ``"freq_hz"`` or a result such as ``"s_meas_db"``).

        Returns
        -------
        ndarray
        """
        return np.array([r[name] for r in self.rows])

    def select(self, **settings):
        """Rows whose settings equal the given values."""
        return SweepResult([r for r in self.rows if all(r.get(k) == v for k, v in settings.items())],
                           self.grid, self.freqs_hz)

    def plot(self, ax=None, title=None, true_error=False):
        """S_sigma (dB) over frequency (Hz), one curve per setting; returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        title : str, optional
            Plot title.
        true_error : bool
            Plot S_sigma of the true error ``r - y`` instead of the measured error.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_sweep
        return plot_sweep(self, ax=ax, title=title, true_error=true_error)

    def to_csv(self, path):
        """Write the table as CSV (atomically); returns the path.

        Parameters
        ----------
        path : str or path-like
            File to write.
        """
        return write_csv(path, self.rows)

    def __len__(self):
        return len(self.rows)


@dataclass(frozen=True)
class Grid:
    """The Cartesian product of a grid's value lists, without building it: ``n`` combinations in
    the order of ``itertools.product`` (the last key varies fastest); ``combo(i)`` is the i-th."""

    lists: dict

    @property
    def n(self):
        return math.prod(len(v) for v in self.lists.values())

    def digits(self, i):
        """``{key: index into its list}`` of combination ``i``."""
        out = {}
        for k in reversed(list(self.lists)):
            i, out[k] = divmod(i, len(self.lists[k]))
        return out

    def index(self, digits):
        """The combination whose list indices are ``digits`` (missing keys: 0)."""
        i = 0
        for k, vals in self.lists.items():
            i = i * len(vals) + digits.get(k, 0)
        return i

    def combo(self, i):
        d = self.digits(i)
        return {k: self.lists[k][d[k]] for k in self.lists}


def _once(key, vals):
    """Refuse a value given twice in one list of a grid (two rows with the same settings)."""
    try:
        seen = set()
        for v in vals:
            if v in seen:
                raise ValueError(f"grid[{key!r}]: {v!r} is given twice (each value once), got {vals!r}")
            seen.add(v)
    except TypeError:  # an unhashable value: its own check names it
        pass


def expand_grid(grid):
    """Validate a grid ``{setting: values}`` and return it as a ``Grid`` (lists of plain values).

    Each value sequence is read once (a generator is fine); the combinations are the Cartesian
    product, in the order of the grid's keys (``Grid.combo``), not built here. Settings that set
    the same thing (``k`` and ``rho``, ``q`` and ``bits``) and values given twice are refused.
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
        _once(k, vals)
        lists[k] = vals
    check_settings(lists)
    return Grid(lists)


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
        Setting name -> list of values (names in ``clegg.scale.sweeps.SETTINGS``); the
        sweep runs their Cartesian product.
    freqs_hz : array_like
        Reference frequencies in Hz.
    amplitude : float
        Reference amplitude (unless ``amplitude`` is in the grid).
    out : path, optional
        Folder for incremental results: one JSON file per finished setting and a
        manifest; with ``resume=True`` finished settings of the same sweep are not rerun.
    resume : bool
        With ``out``: keep the finished settings found there (``True``; an error if the folder
        holds another sweep) or start over and replace them (``False``). Ignored without ``out``.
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
    g = expand_grid(grid)
    lists = g.lists
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
    A = V.real_scalar("amplitude", amplitude, positive=True)
    ex = executor_for("sweep", threads, workers, executor)
    block = V.integer("block", block, low=1)
    V.boolean("resume", resume)
    V.boolean("progress", progress)
    steady = steady_options(steady)
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    options = {"steady": steady, "max_steps": max_steps}
    if fc_hz is not None:
        fc_hz = V.real_scalar("fc_hz", fc_hz, positive=True)
    fc = (fc_hz if fc_hz is not None else default_fc_hz(loop)) if "k" in lists else None
    steps = [n for n in ("q", "bits") if n in lists]
    for name, vals in lists.items():  # every value is checked before anything runs
        if name == "reset_delta_q" and steps:
            continue   # in units of Q: checked under every step of the grid, below
        for v in vals:
            apply_setting(loop, name, v, fc)
    for name in steps if "reset_delta_q" in lists else ():
        for v in lists[name]:
            for m in lists["reset_delta_q"]:
                apply_setting(apply_setting(loop, name, v, fc), "reset_delta_q", m, fc)
    ff = tuple(map(float, f))

    def chunk(i):
        return SweepChunk(i, g.combo(i), loop, ff, A, fc, options)

    # keyed on what determines the results: the work budget does not
    store = None if out is None else ChunkStore(out, _manifest(loop, lists, f, A, fc, {"steady": steady}),
                                                n_chunks=g.n, rows_per_chunk=len(f), resume=resume)

    def check(done):
        check_budget(g, chunk, steady, max_steps, done)

    chunks = run_chunked(g.n, chunk, lambda i: len(f), local=run_chunks, remote=_run_in_worker, executor=ex,
                         given=executor, store=store, check=check, block=block,
                         progress=("sweep", "pt") if progress else None)
    rows = [r for part in chunks for r in part]
    n_div = sum(bool(r["diverged"]) for r in rows)
    if n_div:
        bad = [{k: r[k] for k in lists} for r in rows if r["diverged"]]
        warnings.warn(f"sweep: {n_div} of {len(rows)} points diverged (first at {bad[0]}); their S_sigma is NaN "
                      "and their rows are marked diverged=True", DivergenceWarning, stacklevel=2)
    ov = [r for r in rows if r.get("overflows", 0) > 0]
    if ov:
        warnings.warn(f"sweep: the fixed-point controller overflowed at {len(ov)} of {len(rows)} points (first at "
                      f"{ {k: ov[0][k] for k in lists} }, {ov[0]['overflows']} overflows); their rows say how many "
                      "(column overflows)", FixedPointOverflowWarning, stacklevel=2)
    return SweepResult(rows, lists, f)


