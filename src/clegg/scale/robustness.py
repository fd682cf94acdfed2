"""Monte Carlo robustness: S_sigma over a spread of plants and sensors (``clegg.Uncertainty``).

``monte_carlo`` draws ``n`` samples (each reproducible from ``(seed, sample index)``, see
``clegg.scale.uncertainty``), simulates each sample's loop at every frequency with the S_sigma driver
and returns a ``MonteCarloResult``: per-frequency percentiles of S_sigma and of the resets per
period, the fraction of samples that violate a spec mask, the diverged and non-converged
fractions, and every sample as a tidy table.

Samples run in chunks of ``chunk`` consecutive samples (``clegg.scale.orchestrate``), in this
process (the kernel's threads), in worker processes (``workers``) or on any
``concurrent.futures.Executor`` (``executor``, e.g. a Dask cluster); results are gathered here, and
with ``out`` every finished chunk is stored (a ``clegg.scale.store.ChunkStore``), so an interrupted
run resumes. A sample's numbers depend only on
the loop, the uncertainty, ``seed`` and its index: the table is identical whatever ``workers``,
``executor``, ``block`` or resumption.
"""
from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _validate as V
from ..arithmetic import FixedPointOverflowWarning
from ..loop import Loop
from ..results import TableResult, import_pandas
from ..simulation import ConvergenceWarning, DivergenceWarning
from ..simulation.metrics import quantization_floor_db, steady_options
from ..simulation.sinusoid import DEFAULT_MAX_STEPS, SigmaPoint, estimate_steps, refuse_budget, s_sigma_points
from .executors import ProcessExecutor, executor_for, ships_chunks
from .orchestrate import run_chunked
from .store import ChunkStore
from .sweeps import point_fields
from .uncertainty import Nominal, Uncertainty, draw, sample_loop

#: Samples per chunk (the unit of work shipped to a worker and stored on disk): with 30
#: frequencies of a 10 kHz loop, one chunk is ~1e8 loop-steps, seconds of one core, so that
#: scheduling (milliseconds per task on Dask) and a worker's first compilation are amortised.
CHUNK = 8
#: Samples per kernel call in this process (chunks are grouped to about this many).
BLOCK_SAMPLES = 64
DEFAULT_PERCENTILES = (5.0, 50.0, 95.0)


# ------------------------------------------------------------------ the spec mask
#: Relative tolerance at the end points of a ``SpecMask``: a frequency within it of the first or
#: last corner is inside the mask (a log-spaced grid's end point carries rounding, ~1e-16 relative).
MASK_END_RTOL = 1e-9

@dataclass(frozen=True)
class SpecMask:
    """An upper bound on S_sigma: ``max_db`` (dB) at ``freqs_hz`` (Hz), linear in dB over log f
    between its points; no bound outside ``[freqs_hz[0], freqs_hz[-1]]``. One point: a flat bound
    at every frequency.

    Parameters
    ----------
    freqs_hz : sequence of float
        Corner frequencies of the mask in Hz, > 0 and increasing.
    max_db : sequence of float
        Bound on S_sigma in dB at each of ``freqs_hz``.
    """

    freqs_hz: tuple
    max_db: tuple

    def __post_init__(self):
        f = V.frequencies("spec freqs_hz", self.freqs_hz)
        m = V.array("spec max_db", self.max_db, what="bounds in dB")
        if m.shape != f.shape:
            raise ValueError(f"spec: one max_db per frequency ({f.size}), got {m.size}")
        if np.any(np.diff(f) <= 0):
            raise ValueError(f"spec freqs_hz must be increasing, got {f.tolist()}")
        object.__setattr__(self, "freqs_hz", tuple(map(float, f)))
        object.__setattr__(self, "max_db", tuple(map(float, m)))

    @classmethod
    def of(cls, spec):
        """A ``SpecMask`` from itself, a number (flat bound, dB) or a pair ``(freqs_hz, max_db)``.

        Parameters
        ----------
        spec : SpecMask, float, pair of sequences or None
            A mask (returned as is), a flat bound in dB, or ``(freqs_hz, max_db)`` (Hz, dB).
            ``None`` gives ``None`` (no mask).

        Returns
        -------
        SpecMask or None
        """
        if spec is None or isinstance(spec, SpecMask):
            return spec
        if isinstance(spec, (numbers.Number, np.generic)):
            return cls((1.0,), (V.real_scalar("spec", spec),))
        try:
            if isinstance(spec, (str, bytes, dict)):
                raise TypeError
            f, m = spec
        except (TypeError, ValueError):
            raise TypeError(f"spec must be a SpecMask, a number (dB) or a pair (freqs_hz, max_db), got {spec!r}") \
                from None
        return cls(_entries(f), _entries(m))

    def at(self, freqs_hz):
        """The bound (dB) at each frequency (Hz, > 0); NaN where the mask says nothing.

        Parameters
        ----------
        freqs_hz : array_like
            Frequencies in Hz, > 0.

        Returns
        -------
        ndarray
            Bound in dB per frequency.
        """
        f = V.frequencies("freqs_hz", freqs_hz)
        fm, mm = np.array(self.freqs_hz), np.array(self.max_db)
        if fm.size == 1:
            return np.full(f.shape, mm[0])
        out = np.interp(np.log(f), np.log(fm), mm)
        # a grid's end point computed as 2000.0000000000002 Hz is the mask's 2000 Hz: its ends
        # are matched to MASK_END_RTOL (relative), far below any meaningful frequency step
        lo, hi = fm[0] * (1 - MASK_END_RTOL), fm[-1] * (1 + MASK_END_RTOL)
        out[(f < lo) | (f > hi)] = np.nan
        return out

    def to_dict(self):
        return {"freqs_hz": list(self.freqs_hz), "max_db": list(self.max_db)}


def _entries(x):
    """The entries of one part of a ``(freqs_hz, max_db)`` pair, unconverted (a number: one entry), so
    that ``SpecMask`` checks them and names what is wrong."""
    if isinstance(x, (str, bytes)) or np.ndim(x) == 0 and not isinstance(x, (list, tuple)):
        return (x,)
    return tuple(x)


# ------------------------------------------------------------------ the table of samples
#: Columns of the sample table that hold one value per sample (the rest hold one per frequency).
_SAMPLE_COLUMNS = ("sample",)


@dataclass(frozen=True, eq=False)
class SampleTable(TableResult):
    """Every sample of a Monte Carlo run: per-sample columns (``sample`` and the drawn values,
    shape ``(n,)``) and per-point columns (S_sigma in dB, bands, resets per period, ``converged``,
    ``diverged``, ``reason``, ..., shape ``(n, n_freqs)``).

    ``rows()`` gives it tidy (one dict per sample and frequency, sample-major), ``to_pandas()``
    as a pandas DataFrame (pandas is optional and imported only there).

    Parameters
    ----------
    freqs_hz : ndarray
        Reference frequencies in Hz, ``(n_freqs,)``.
    per_sample : dict of str to ndarray
        Per-sample columns, each ``(n,)``: ``sample`` (index) and the drawn values.
    per_point : dict of str to ndarray
        Per-point columns, each ``(n, n_freqs)``: ``s_meas_db``, ``s_true_db`` (dB),
        ``resets_per_period``, ``converged``, ``diverged``, ``reason``, ...
    """

    freqs_hz: np.ndarray
    per_sample: dict
    per_point: dict

    @classmethod
    def from_records(cls, freqs_hz, records):
        """From per-sample records (``{"sample": i, <values>, "points": {column: [one per frequency]}}``).

        Parameters
        ----------
        freqs_hz : array_like
            Reference frequencies in Hz.
        records : sequence of dict
            One record per sample, in that form; a value a record lacks is NaN.

        Returns
        -------
        SampleTable
        """
        names = list(dict.fromkeys(k for r in records for k in r if k != "points"))
        per_sample = {k: np.array([r.get(k, np.nan) for r in records]) for k in names}
        cols = list(records[0]["points"]) if records else []
        per_point = {k: np.array([r["points"][k] for r in records]) for k in cols}
        return cls(np.asarray(freqs_hz, float), per_sample, per_point)

    @property
    def n(self):
        return len(self.per_sample.get("sample", ()))

    def __len__(self):
        return self.n * self.freqs_hz.size

    def column(self, name):
        """One column as a tidy (flat, sample-major) array of ``len(self)`` values.

        Parameters
        ----------
        name : str
            ``"freq_hz"`` (Hz), a per-sample or a per-point column (``columns()``).

        Returns
        -------
        ndarray

        Raises
        ------
        KeyError
            For a name that is not a column.
        """
        nf = self.freqs_hz.size
        if name == "freq_hz":
            return np.tile(self.freqs_hz, self.n)
        if name in self.per_sample:
            return np.repeat(self.per_sample[name], nf)
        if name in self.per_point:
            return self.per_point[name].reshape(-1)
        raise KeyError(f"no column {name!r} (columns: {', '.join(self.columns())})")

    def columns(self):
        return [*self.per_sample, "freq_hz", *self.per_point]

    def rows(self):
        """Tidy rows: one dict per (sample, frequency), sample-major."""
        cols = {k: self.column(k).tolist() for k in self.columns()}
        return [dict(zip(cols, vals)) for vals in zip(*cols.values())]

    def to_pandas(self):
        """The tidy table as a ``pandas.DataFrame`` (needs pandas)."""
        return import_pandas().DataFrame({k: self.column(k) for k in self.columns()})

    def to_dict(self):
        return {"freqs_hz": self.freqs_hz.tolist(), "per_sample": {k: v.tolist() for k, v in self.per_sample.items()},
                "per_point": {k: v.tolist() for k, v in self.per_point.items()}}


# ------------------------------------------------------------------ the result
def _pct(x, pcts):
    """Empirical percentiles along axis 0, no interpolation (inverted CDF): a diverged sample's
    ``+inf`` stays ``inf``, never NaN; all-NaN columns give NaN."""
    out = np.full((len(pcts), x.shape[1]), np.nan)
    for j in range(x.shape[1]):
        col = x[:, j]
        col = col[~np.isnan(col)]
        if col.size:
            out[:, j] = np.percentile(col, pcts, method="inverted_cdf")
    return out


@dataclass(frozen=True, eq=False)
class MonteCarloResult(TableResult):
    """Outcome of ``monte_carlo``.

    Attributes
    ----------
    freqs_hz : frequencies in Hz.
    amplitude : the reference amplitude per frequency (plant output unit).
    n, seed : samples and the seed they were drawn with.
    percentiles : the percentiles reported (default 5, 50, 95).
    s_meas_pct_db, s_true_pct_db : (n_percentiles, n_freqs) S_sigma percentiles in dB on the
        measured and the true error. A diverged sample counts as ``+inf`` (its loop has no
        finite S_sigma), so a percentile above ``1 - diverged_fraction`` is ``inf``. Samples
        whose steady state was not established keep their value (a lower bound).
    resets_pct : (n_percentiles, n_freqs) resets per input period, over the samples that did
        not diverge there.
    diverged_fraction : samples with a diverged point (their loop is unstable or its envelope grows).
    nonconverged_fraction : samples, not diverged, with a point whose steady state was not established.
    diverged_by_freq, nonconverged_by_freq : the same per frequency.
    spec : the ``SpecMask`` checked (or None).
    spec_db : its bound per frequency in dB (NaN: none); None without a mask.
    violation_fraction : samples above the mask at any frequency (``which`` error), diverged samples
        included; None without a mask.
    violation_by_freq : the same per frequency; None without a mask.
    floor_db : quantization floor ``20 log10(Q/A)`` of the nominal loop.
    samples : SampleTable, every sample.
    settings : the nominal loop, the uncertainty, the steady-state options (plain data).
    which : {"meas", "true"}, the error the mask and ``median_db`` refer to (measured or true).
    label : name of the result in plots and legends.
    """

    freqs_hz: np.ndarray
    amplitude: np.ndarray
    n: int
    seed: int
    percentiles: tuple
    s_meas_pct_db: np.ndarray
    s_true_pct_db: np.ndarray
    resets_pct: np.ndarray
    diverged_fraction: float
    nonconverged_fraction: float
    diverged_by_freq: np.ndarray
    nonconverged_by_freq: np.ndarray
    spec: SpecMask | None
    spec_db: np.ndarray | None
    violation_fraction: float | None
    violation_by_freq: np.ndarray | None
    floor_db: np.ndarray
    samples: SampleTable = field(repr=False)
    which: str = "meas"
    settings: dict = field(default_factory=dict, repr=False)
    label: str = ""

    @classmethod
    def from_samples(cls, samples, amplitude, seed, *, percentiles=DEFAULT_PERCENTILES, spec=None, which="meas",
                     floor_db=None, settings=None, label=""):
        """Summarise a ``SampleTable`` (what ``monte_carlo`` and ``load`` do).

        Parameters
        ----------
        samples : SampleTable
            Every sample; its per-point columns need ``s_meas_db``, ``s_true_db``,
            ``resets_per_period``, ``converged`` and ``diverged``.
        amplitude : float or array_like
            Reference amplitude per frequency (plant output unit).
        seed : int
            Seed the samples were drawn with (recorded).
        percentiles : sequence of float
            Percentiles to report, in [0, 100] (default 5, 50, 95).
        spec : SpecMask, float or pair, optional
            Upper bound on S_sigma (``SpecMask.of``); None: no check.
        which : {"meas", "true"}
            Error checked against ``spec``: measured ``r - y_meas`` or true ``r - y``.
        floor_db : array_like, optional
            Quantization floor per frequency in dB (default ``-inf``: none).
        settings : dict, optional
            Plain data recorded with the result.
        label : str
            Name of the result in plots and legends.

        Returns
        -------
        MonteCarloResult
        """
        f = samples.freqs_hz
        P = samples.per_point
        div = np.asarray(P["diverged"], bool)
        conv = np.asarray(P["converged"], bool)
        db = {e: np.where(div, np.inf, P[f"s_{e}_db"]) for e in ("meas", "true")}
        pcts = tuple(float(p) for p in percentiles)
        resets = np.where(div, np.nan, P["resets_per_period"])
        spec = SpecMask.of(spec)
        spec_db = viol = viol_f = None
        if spec is not None:
            spec_db = spec.at(f)
            over = div | (db[which] > np.where(np.isnan(spec_db), np.inf, spec_db))
            viol_f = over.mean(axis=0)
            viol = float(over.any(axis=1).mean())
        sdiv = div.any(axis=1)
        return cls(f, np.asarray(amplitude, float), samples.n, int(seed), pcts, _pct(db["meas"], pcts),
                   _pct(db["true"], pcts), _pct(resets, pcts), float(sdiv.mean()),
                   float(((~conv & ~div).any(axis=1) & ~sdiv).mean()), div.mean(axis=0), (~conv & ~div).mean(axis=0),
                   spec, spec_db, viol, viol_f,
                   np.full(f.size, -np.inf) if floor_db is None else np.asarray(floor_db, float), samples, which,
                   settings or {}, label)

    def percentile_db(self, p, which=None):
        """The S_sigma curve (dB) of percentile ``p`` (one of ``percentiles``).

        Parameters
        ----------
        p : float
            Percentile, one of ``percentiles`` (e.g. 95.0).
        which : {"meas", "true"}, optional
            Measured or true error; default ``self.which``.

        Returns
        -------
        ndarray
            S_sigma in dB per frequency.
        """
        p = V.real_scalar("p", p)
        if which is not None:
            V.choice("which", which, {"meas", "true"})
        if p not in self.percentiles:
            raise ValueError(f"p must be one of the percentiles of this result {list(self.percentiles)}, got {p:g}")
        i = self.percentiles.index(p)
        return (self.s_meas_pct_db if (which or self.which) == "meas" else self.s_true_pct_db)[i]

    @property
    def median_db(self):
        """The median S_sigma curve (dB) on the ``which`` error (needs 50 in ``percentiles``)."""
        return self.percentile_db(50.0)

    def rows(self):
        """The percentile table: one row per frequency; ``to_pandas()`` is the same table as a
        DataFrame. Every sample, one row per (sample, frequency): ``samples.rows()`` and
        ``samples.to_pandas()``."""
        out = []
        for j, fr in enumerate(self.freqs_hz):
            r = {"freq_hz": float(fr), "amplitude": float(self.amplitude[j])}
            for i, p in enumerate(self.percentiles):
                r[f"s_meas_p{p:g}_db"] = float(self.s_meas_pct_db[i, j])
            for i, p in enumerate(self.percentiles):
                r[f"s_true_p{p:g}_db"] = float(self.s_true_pct_db[i, j])
            for i, p in enumerate(self.percentiles):
                r[f"resets_p{p:g}"] = float(self.resets_pct[i, j])
            r["diverged_fraction"] = float(self.diverged_by_freq[j])
            r["nonconverged_fraction"] = float(self.nonconverged_by_freq[j])
            if self.spec is not None:
                r["spec_db"] = float(self.spec_db[j])
                r["violation_fraction"] = float(self.violation_by_freq[j])
            r["floor_db"] = float(self.floor_db[j])
            out.append(r)
        return out

    def summary(self):
        """The headline numbers (plain data)."""
        return {"n": self.n, "seed": self.seed, "diverged_fraction": self.diverged_fraction,
                "nonconverged_fraction": self.nonconverged_fraction, "violation_fraction": self.violation_fraction,
                "spec": None if self.spec is None else self.spec.to_dict(), "which": self.which,
                **{f"peak_p{p:g}_db": float(np.max(self.percentile_db(p))) for p in self.percentiles}}

    def to_dict(self):
        return {**self.summary(), "label": self.label, "percentiles": list(self.percentiles), "table": self.rows(),
                "settings": self.settings, "samples": self.samples.to_dict()}

    def _summary_lines(self):
        peaks = ", ".join(f"p{p:g} {float(np.max(self.percentile_db(p))):.4g}" for p in self.percentiles)
        out = [f"peak S_sigma ({self.which} error, dB): {peaks}"]
        viol = "" if self.violation_fraction is None else f", above the spec mask: {self.violation_fraction:.3g}"
        out.append(f"diverged: {self.diverged_fraction:.3g}, not converged: {self.nonconverged_fraction:.3g}{viol}"
                   " (fractions of the samples)")
        return out

    _headline = ("n", "seed", "percentiles", "which", "label")

    def plot(self, ax=None, **kwargs):
        """Median line, the band between the lowest and highest percentile, the spec mask.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        **kwargs
            ``title`` (str) and ``nominal`` (sequence of ``PseudoSensitivity`` to draw beside it).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_monte_carlo
        return plot_monte_carlo([self], ax=ax, **kwargs)


# ------------------------------------------------------------------ chunks of samples
@dataclass(frozen=True)
class MCChunk:
    """Samples ``start .. stop - 1`` of a run, all frequencies: independent and picklable."""

    index: int
    start: int
    stop: int
    loop: Loop
    uncertainty: Uncertainty
    seed: int
    freqs_hz: tuple
    amplitude: tuple
    options: dict

    @property
    def n(self):
        return self.stop - self.start


def _records(ch, res, off, values, floors):
    """One record per sample of chunk ``ch``: its index, drawn values and per-point columns."""
    recs = []
    nf = len(ch.freqs_hz)
    for s, (vals, fl) in enumerate(zip(values, floors)):
        pts = [point_fields(res, off + s * nf + j) for j in range(nf)]
        cols = {k: [p[k] for p in pts] for k in pts[0]}
        recs.append({"sample": ch.start + s, **vals, "points": {**cols, "floor_db": fl}})
    return recs


def run_mc_chunks(chunks, threads=None):
    """Run the samples of ``chunks`` in one S_sigma driver call; returns one record list per chunk."""
    points, built = [], []
    for ch in chunks:
        nominal = Nominal.of(ch.loop, ch.uncertainty)
        off, vals, floors = len(points), [], []
        for i in range(ch.start, ch.stop):
            v, fac = draw(ch.uncertainty, nominal, ch.seed, i)
            lp = sample_loop(ch.uncertainty, nominal, v, fac)
            vals.append(v)
            floors.append(quantization_floor_db(lp.sensor.q, np.array(ch.amplitude)).tolist())
            points += [SigmaPoint(lp, f, a) for f, a in zip(ch.freqs_hz, ch.amplitude)]
        built.append((off, vals, floors))
    res = s_sigma_points(points, threads=threads, **chunks[0].options)
    return [_records(ch, res, *b) for ch, b in zip(chunks, built)]


def _run_in_worker(chunk):
    import numba
    numba.set_num_threads(1)
    return run_mc_chunks([chunk], threads=1)[0]


def _manifest(loop, unc, n, seed, chunk, freqs, amps, steady):
    return {**loop.fingerprint_parts(), "uncertainty": unc.to_dict(), "n": n, "seed": seed, "chunk": chunk,
            "freqs_hz": list(map(float, freqs)), "amplitude": list(map(float, amps)),
            "options": {"steady": steady.to_dict()}}


def _mc_store(out, loop, unc, n, seed, chunk, f, A, steady, resume):
    """The folder of a run: ``ceil(n / chunk)`` chunks, the last one shorter (sizes computed, not listed)."""
    return ChunkStore(out, _manifest(loop, unc, n, seed, chunk, f, A, steady), n_chunks=-(-n // chunk),
                      rows_per_chunk=lambda i: min(chunk, n - i * chunk), resume=resume, what="Monte Carlo run")


def remaining_samples(loop, uncertainty, freqs_hz, amplitude, *, n, seed=0, chunk=CHUNK, steady=None, out=None,
                      resume=True):
    """Samples of a ``monte_carlo`` run with these arguments that its folder ``out`` does not hold yet.

    Read only: a folder that does not exist is not made, and nothing in one is changed.

    Raises
    ------
    StoreMismatch
        With ``resume=True``, when ``out`` holds another run.
    """
    n = V.integer("n", n, low=1)
    if out is None or not resume or not (Path(out) / ChunkStore.MANIFEST).exists():
        return n
    chunk = V.integer("chunk", chunk, low=1)
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
    A = V.amplitudes(amplitude, f)
    done = _mc_store(out, loop, uncertainty, n, seed, chunk, f, A, steady_options(steady), resume).read()
    return n - sum(min(chunk, n - i * chunk) for i in done)


def mc_points(loop, uncertainty, freqs_hz, amplitude, n, seed=0):
    """The S_sigma points of the first ``n`` samples (for ``estimate_steps``): the loops are built
    as the run builds them."""
    nominal = Nominal.of(loop, uncertainty)
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
    A = V.amplitudes(amplitude, f)
    pts = []
    for i in range(n):
        lp = sample_loop(uncertainty, nominal, *draw(uncertainty, nominal, seed, i))
        pts += [SigmaPoint(lp, float(x), float(a)) for x, a in zip(f, A)]
    return pts


def estimate_mc_steps(loop, uncertainty, freqs_hz, amplitude, n, seed=0, steady=None, probe=16):
    """``(first round, worst case)`` loop-steps of a Monte Carlo run of ``n`` samples, estimated
    from its first ``probe`` samples (exact for ``n <= probe``)."""
    m = min(n, V.integer("probe", probe, low=1))
    first, worst = estimate_steps(mc_points(loop, uncertainty, freqs_hz, amplitude, m, seed), steady)
    return int(round(first * n / m)), int(round(worst * n / m))


def monte_carlo(loop, uncertainty, freqs_hz, amplitude, *, n, seed=0, spec=None, which="meas",
                percentiles=DEFAULT_PERCENTILES, out=None, resume=True, threads=None, workers=None, executor=None,
                chunk=CHUNK,
                block=None, progress=True, steady=None, max_steps=DEFAULT_MAX_STEPS, label=""):
    """S_sigma of ``n`` random samples of an uncertain loop.

    Parameters
    ----------
    loop : Loop
        The nominal loop (its controller, time regularization and sampling are kept).
    uncertainty : Uncertainty
        Distributions of plant gain, mass, resonance, damping, quantizer step, noise level (or a
        callable plant); see ``clegg.scale.uncertainty``.
    freqs_hz : array_like
        Reference frequencies in Hz, below ``fs/2``.
    amplitude : float, array_like or callable
        Reference amplitude (plant output unit), as in ``pseudo_sensitivity``.
    n : int
        Number of samples, >= 1.
    seed : int
        Sample ``i`` is drawn from ``(seed, i)`` alone.
    spec : SpecMask, number or (freqs_hz, max_db), optional
        Upper bound on S_sigma (dB); the result counts the samples above it.
    which : {"meas", "true"}
        The error the mask and ``median_db`` refer to (measured ``r - y_m`` or true ``r - y``).
    percentiles : sequence of float
        Percentiles to report, in [0, 100] (sorted; the plot's band spans the lowest and highest).
    out : path, optional
        Folder for incremental results (one file per chunk, a manifest keyed on the loop's
        realization and every argument that changes results); an interrupted run resumes there.
    resume : bool
        Keep the finished chunks found in ``out`` (``False``: start over).
    threads : int, optional
        Kernel threads of a run in this process (default: all cores).
    workers : int, optional
        Run the chunks in that many worker processes (one kernel thread each; default: in this
        process).
    executor : concurrent.futures.Executor, optional
        Run the chunks there (e.g. ``dask.distributed.Client(address).get_executor()``; one kernel
        thread per task); results are gathered and written by this process only. One of
        ``threads``, ``workers`` and ``executor``.
    chunk : int
        Samples per chunk (the unit shipped to a worker and stored), >= 1. Part of the folder's
        key, not of the results.
    block : int, optional
        Chunks per kernel call in this process (default: about 64 samples).
    progress : bool
        Show a progress bar (samples).
    steady : SteadyState, optional
        Steady-state detection of every point.
    max_steps : float
        Work budget of the whole run in loop-steps: its worst case (every point running to
        ``steady.max_periods``, estimated from the first samples, ``estimate_mc_steps``) is
        checked before anything runs and refused above it, with the estimate.
    label : str

    Returns
    -------
    MonteCarloResult
        Warns ``DivergenceWarning`` when samples diverged and ``ConvergenceWarning`` when some
        steady states were not established (their fractions are in the result).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> unc = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2))
    >>> mc = clegg.monte_carlo(loop, unc, [20.0, 150.0], 30e-6, n=4, progress=False)
    >>> mc.s_meas_pct_db.shape
    (3, 2)
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    nominal = Nominal.of(loop, uncertainty)
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
    A = V.amplitudes(amplitude, f)
    n = V.integer("n", n, low=1)
    if n * f.size > V.real_scalar("max_steps", max_steps, positive=True):  # each point needs >= 1 step
        raise ValueError(f"n = {n} samples at {f.size} frequencies are more points than max_steps = {max_steps:.3g} "
                         "loop-steps could run (each needs at least one); lower n or raise max_steps")
    seed = V.integer("seed", seed, low=0, high=2**63 - 1)
    V.choice("which", which, {"meas", "true"})
    pcts = tuple(sorted(set(V.reals("percentiles", percentiles, what="numbers in [0, 100]", low=0.0, high=100.0))))
    if not pcts:
        raise ValueError("percentiles must not be empty")
    spec = SpecMask.of(spec)
    ex = executor_for("monte_carlo", threads, workers, executor)
    if ships_chunks(ex):
        _check_picklable(uncertainty, f"workers={ex.n}" if isinstance(ex, ProcessExecutor) else "an executor")
    chunk = V.integer("chunk", chunk, low=1)
    block = max(1, BLOCK_SAMPLES // chunk) if block is None else V.integer("block", block, low=1)
    V.boolean("resume", resume)
    V.boolean("progress", progress)
    steady = steady_options(steady)
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    V.string("label", label)
    draw(uncertainty, nominal, seed, 0)  # a bad distribution or plant callable fails here, before any work
    if uncertainty.plant is not None:
        sample_loop(uncertainty, nominal, *draw(uncertainty, nominal, seed, 0))
    options = {"steady": steady, "max_steps": max_steps}
    ff, aa = tuple(map(float, f)), tuple(map(float, A))
    n_chunks = -(-n // chunk)

    def rows_of(i):
        return min(chunk, n - i * chunk)

    store = None if out is None else _mc_store(out, loop, uncertainty, n, seed, chunk, f, A, steady, resume)

    def check(done):  # the whole run's worst case, estimated from its first samples, before anything is built
        n_todo = n - sum(rows_of(i) for i in done)
        if n_todo:
            worst = estimate_mc_steps(loop, uncertainty, f, A, n_todo, seed, steady)[1]
            if worst > max_steps:
                refuse_budget(f, worst, max_steps, steady, samples=n_todo)

    def make(i):
        return MCChunk(i, i * chunk, i * chunk + rows_of(i), loop, uncertainty, seed, ff, aa, options)

    chunks = run_chunked(n_chunks, make, rows_of, local=run_mc_chunks, remote=_run_in_worker, executor=ex,
                         given=executor, store=store, check=check, block=block,
                         progress=("Monte Carlo", "sample") if progress else None)
    records = [r for part in chunks for r in part]
    table = SampleTable.from_records(f, records)
    settings = {"loop": loop.describe(), "uncertainty": uncertainty.to_dict(), "n": n, "seed": seed,
                "steady": steady.to_dict(), "chunk": chunk}
    res = MonteCarloResult.from_samples(table, A, seed, percentiles=pcts, spec=spec, which=which,
                                        floor_db=quantization_floor_db(loop.sensor.q, A), settings=settings,
                                        label=label)
    _warn(res)
    return res


def _check_picklable(uncertainty, where):
    """Chunks shipped to other processes carry the uncertainty: its plant callable must pickle."""
    import pickle
    try:
        pickle.dumps(uncertainty)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        name = getattr(uncertainty.plant, "__qualname__", type(uncertainty.plant).__name__)
        raise TypeError(f"uncertainty.plant must be picklable (a module-level function) to run with {where}, "
                        f"got {name} ({str(exc).splitlines()[0]})") from None


def _warn(res):
    ov = res.samples.per_point.get("overflows")
    if ov is not None and np.any(ov > 0):
        bad = int(np.sum(np.any(ov > 0, axis=1)))
        warnings.warn(f"monte_carlo: the fixed-point controller overflowed in {bad} of {res.n} samples; the sample "
                      "table's column overflows says how often", FixedPointOverflowWarning, stacklevel=3)
    if res.diverged_fraction > 0:
        warnings.warn(f"monte_carlo: {round(res.diverged_fraction * res.n)} of {res.n} samples diverged "
                      "(unstable or growing loops); they count as +inf in the S_sigma percentiles and as "
                      "violating a spec",
                      DivergenceWarning, stacklevel=3)
    if res.nonconverged_fraction > 0:
        warnings.warn(f"monte_carlo: {round(res.nonconverged_fraction * res.n)} of {res.n} samples have points "
                      "without an established steady state; their values may be too low",
                      ConvergenceWarning, stacklevel=3)


__all__ = ["monte_carlo", "MonteCarloResult", "SampleTable", "SpecMask", "estimate_mc_steps", "remaining_samples"]
