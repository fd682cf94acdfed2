"""matplotlib figures. Every function takes result objects and returns a Figure."""
from __future__ import annotations

import numpy as np


def figure_axes(ax, figsize):
    """``(figure, axes)``: those of ``ax``, or a new figure of ``figsize`` (inches) with one axes."""
    if ax is not None:
        if not callable(getattr(ax, "semilogx", None)) or getattr(ax, "figure", None) is None:
            raise TypeError(f"ax must be a matplotlib Axes, got {ax!r} ({type(ax).__name__})")
        return ax.figure, ax
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return fig, ax


def _frequency_axis(ax, ylabel, title, legend=True, title_size=10):
    """Label a plot over frequency in Hz: axis names, grid, legend, title."""
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    if legend:
        ax.legend(fontsize=8)
    ax.set_title(title, fontsize=title_size)


def _figure(nrows=2, sharex=True, figsize=(7.0, 5.5)):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(nrows, 1, sharex=sharex, figsize=figsize, constrained_layout=True)
    return fig, np.atleast_1d(axes)


def _omega_axis(hz):
    """``(scale, label)`` of a frequency axis: rad/s, or Hz with ``hz=True`` (``f = omega / 2 pi``)."""
    if not isinstance(hz, (bool, np.bool_)):
        raise TypeError(f"hz must be True (frequency axis in Hz) or False (rad/s), got {hz!r}")
    return (1.0 / (2 * np.pi), "f [Hz]") if hz else (1.0, r"$\omega$ [rad/s]")


def plot_describing(resp, title=None, hz=False):
    """Bode plot of a SIDF beside its base-linear system, with HOSIDF magnitudes.

    Parameters
    ----------
    resp : DescribingResponse
    title : str, optional
    hz : bool
        Frequency axis in Hz (default rad/s).
    """
    fig, (am, ap) = _figure()
    sx, xlabel = _omega_axis(hz)
    w = resp.omega * sx
    am.semilogx(w, 20 * np.log10(np.abs(resp.sidf)), label="SIDF $H_1$", lw=2)
    am.semilogx(w, 20 * np.log10(np.abs(resp.base_linear)), "--", label="base linear")
    for n, h in sorted(resp.hosidf.items()):
        with np.errstate(divide="ignore"):
            am.semilogx(w, 20 * np.log10(np.abs(h)), ":", label=f"HOSIDF $H_{n}$")
    ap.semilogx(w, np.degrees(np.angle(resp.sidf)), lw=2, label="SIDF")
    ap.semilogx(w, np.degrees(np.angle(resp.base_linear)), "--", label="base linear")
    am.set_ylabel("magnitude [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel(xlabel)
    am.legend(fontsize=8)
    am.grid(True, which="both", alpha=0.3)
    ap.grid(True, which="both", alpha=0.3)
    am.set_title(title or f"Describing functions: {resp.name}")
    return fig


def unwrapped_phase_deg(omega, L, wc):
    """Phase of ``L`` in degrees, unwrapped along ``omega`` and shifted by a multiple of 360 so
    that at the crossover ``wc`` it lies in (-360, 0] -- around -180 deg, where a Bode plot's
    phase margin is read (``180 + angle L(j wc)``)."""
    ph = np.degrees(np.unwrap(np.angle(L)))
    at = np.interp(np.log(wc), np.log(omega), ph) if np.isfinite(wc) else ph[0]
    return ph - 360.0 * np.ceil(at / 360.0)


def plot_loop(margins, title=None, hz=False):
    """Open loop ``|L|``, its phase and ``|S_DF|`` with crossovers, margins and SIDF validity marked.

    Every gain crossover is marked on the phase plot (its phase margin, a bar from -180 deg),
    every phase crossover on the magnitude plot (its gain margin, a bar from 0 dB: up for a
    gain-increase, down for a gain-reduction margin); the binding gain margin is drawn in red.

    Parameters
    ----------
    margins : LoopMargins
    title : str, optional
    hz : bool
        Frequency axis in Hz (default rad/s); the margins text gives rad/s either way.
    """
    fig, (am, ap, asens) = _figure(3, figsize=(7.0, 7.5))
    sx, xlabel = _omega_axis(hz)
    w = margins.omega * sx
    mag_db = 20 * np.log10(np.abs(margins.L))
    am.semilogx(w, mag_db)
    am.axhline(0, color="k", lw=0.7)
    ph = unwrapped_phase_deg(w, margins.L, margins.wc * sx)
    ap.semilogx(w, ph)
    ap.axhline(-180, color="k", lw=0.7)
    asens.semilogx(w, 20 * np.log10(np.abs(margins.S)))
    for ax in (am, ap, asens):
        ax.axvline(margins.wc * sx, color="C3", ls="--", lw=0.8)
        if np.isfinite(margins.w_df_max):
            ax.axvline(margins.w_df_max * sx, color="C2", ls=":", lw=1.0)
        ax.grid(True, which="both", alpha=0.3)
    for wg, pm in zip(margins.crossovers * sx, margins.pms_deg):
        at = np.interp(np.log(wg), np.log(w), ph)
        line = at - pm                               # the -180 + 360 k line this margin is read from
        ap.plot([wg, wg], [line, at], color="C1", lw=1.5, gid="phase margin")
        ap.plot([wg], [at], "o", color="C1", ms=4)
    binding = margins.w_gm * sx
    for wp, g in zip(margins.phase_crossovers * sx, margins.gms):
        color = "C3" if wp == binding else "0.4"
        am.plot([wp, wp], [0.0, -20 * np.log10(g)], color=color, lw=1.5, gid="gain margin")
        am.plot([wp], [-20 * np.log10(g)], "v" if g > 1 else "^", color=color, ms=5)
    am.set_ylabel("|L| [dB]")
    ap.set_ylabel("angle L [deg]")
    asens.set_ylabel("|S_DF| [dB]")
    asens.set_xlabel(xlabel)
    txt = f"wc = {margins.wc:.4g} rad/s ({margins.fc_hz:.4g} Hz), PM = {margins.pm_deg:.2f} deg"
    if margins.crossovers.size > 1:
        txt += " (" + ", ".join(f"{p:.1f} deg at {x:.4g}" for x, p in
                                zip(margins.crossovers[1:], margins.pms_deg[1:])) + " rad/s)"
    if np.isfinite(margins.gm):
        txt += f"\nGM = {margins.gm_db:.1f} dB at {margins.w_gm:.4g} rad/s (binding)"
        others = [(x, g) for x, g in zip(margins.phase_crossovers, margins.gms) if x != margins.w_gm]
        if others:
            txt += "; " + ", ".join(f"{20 * np.log10(g):+.1f} dB at {x:.4g}" for x, g in others) + " rad/s"
    else:
        txt += "\nGM = inf (no phase crossover)"
    txt += f", Ms = {20 * np.log10(margins.ms):.2f} dB"
    if margins.nyquist_stable is False:
        txt += (f"\nNyquist on the SIDF loop: UNSTABLE ({margins.encirclements:+d} encirclements of -1, "
                f"{margins.rhp_poles} open-loop RHP poles)")
    if np.isfinite(margins.w_df_max):
        txt += f"\nSIDF valid below pi/rho = {margins.w_df_max:.4g} rad/s (dotted)"
    am.set_title(title or "SIDF open loop", fontsize=10)
    asens.text(0.01, 0.02, txt, transform=asens.transAxes, fontsize=7, va="bottom")
    return fig


def plot_theta_n(res, title=None, hz=False):
    """theta_N(omega) of the frequency-domain H_beta test, with its spread; ``hz=True`` draws it
    over frequency in Hz (default rad/s)."""
    fig, (ax,) = _figure(1, figsize=(7.0, 3.5))
    sx, xlabel = _omega_axis(hz)
    ax.semilogx(res.omega * sx, res.theta_n_deg)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"$\theta_N$ [deg]")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(title or f"theta_N test: {res.verdict} (spread {res.spread_deg:.1f} deg)", fontsize=10)
    return fig


#: The spread of per-period maxima is drawn where its 5-95 % band is wider than this (dB).
BAND_MIN_DB = 0.5


def default_label(result, i):
    """The legend label of an unlabelled result, from the loop it was computed on: controller
    name, time regularization (rho in ms, or "no TR"), quantization step and amplitude, e.g.
    ``"CgLp-PID, TR rho = 1.17 ms, q = 9.77e-06, A = 0.001"``; ``"<type> <i + 1>"`` when its
    settings say none of these."""
    s = getattr(result, "settings", None)
    s = s.get("loop", s) if isinstance(s, dict) else {}
    s = s if isinstance(s, dict) else {}
    parts = []
    ctrl = s.get("controller")
    if isinstance(ctrl, dict) and ctrl.get("name"):
        parts.append(str(ctrl["name"]))
    if "time_regularization" in s:
        tr = s["time_regularization"]
        rho = tr.get("rho") if isinstance(tr, dict) else None
        parts.append(f"TR rho = {1e3 * rho:.3g} ms" if rho else "no TR")
    sensor = s.get("sensor")
    quant = sensor.get("quantizer") if isinstance(sensor, dict) else None
    if isinstance(quant, dict) and quant.get("q"):
        parts.append(f"q = {quant['q']:.3g}")
    amp = np.unique(np.asarray(getattr(result, "amplitude", []), float))
    if amp.size == 1:
        parts.append(f"A = {amp[0]:.3g}")
    return ", ".join(parts) or f"{type(result).__name__} {i + 1}"


def plot_pseudo_sensitivity(results, ax=None, title=None, true_error=False):
    """S_sigma in dB over frequency (Hz) for one or more PseudoSensitivity results.

    Each quantization floor and the SIDF validity limit pi/rho are drawn; where the 5-95 %
    band of the per-period maxima is wider than ``BAND_MIN_DB`` it is shaded (a quantized
    loop's steady state is a distribution; the line is its maximum); points whose steady state
    was not established are marked x, diverged points as a triangle at the top of the axes.
    """
    fig, ax = figure_axes(ax, (7.0, 4.5))
    floors = {}
    seen = set()  # which kinds of marking appear: each gets one grey entry in the legend
    for i, r in enumerate(results):
        y = r.s_true_db if true_error else r.s_meas_db
        line, = ax.semilogx(r.freqs_hz, y, marker=".", ms=3, label=r.label or default_label(r, i))
        band = r.s_true_band_db if true_error else r.s_meas_band_db
        wide = (band[:, 2] - band[:, 0]) > BAND_MIN_DB
        if np.any(wide):
            ax.fill_between(r.freqs_hz, band[:, 0], band[:, 2], where=wide, color=line.get_color(), alpha=0.15,
                            lw=0, interpolate=False)
            seen.add("band")
        bad = ~r.converged & ~r.diverged
        if np.any(bad):
            ax.semilogx(r.freqs_hz[bad], y[bad], "x", color=line.get_color(), ms=5)
            seen.add("x")
        if np.any(r.diverged):
            ax.semilogx(r.freqs_hz[r.diverged], np.full(int(r.diverged.sum()), 1.0), "^", color=line.get_color(),
                        ms=6, transform=ax.get_xaxis_transform(), clip_on=False)
            seen.add("^")
        fl = np.asarray(r.floor_db, float)
        key = tuple(np.round(fl, 2))
        if np.all(np.isfinite(fl)) and key not in floors:
            floors[key] = (r.freqs_hz, fl)
        if np.isfinite(r.w_df_max):
            ax.axvline(r.w_df_max / (2 * np.pi), color=line.get_color(), ls=":", lw=0.8)
            seen.add("dotted")
    for f, fl in floors.values():  # after the curves (their legend entries first); the value in the legend
        if np.ptp(fl) < 1e-9:
            ax.axhline(fl[0], color="gray", ls="--", lw=0.8, label=f"floor Q/A = {fl[0]:.1f} dB")
        else:
            ax.semilogx(f, fl, color="gray", ls="--", lw=0.8, label=f"floor Q/A, {fl[0]:.1f} to {fl[-1]:.1f} dB")
    for kind, style, text in (("band", {"color": "gray", "alpha": 0.3, "lw": 6}, "5-95 % of the per-period maxima"),
                              ("x", {"marker": "x", "color": "gray", "ls": ""}, "steady state not established"),
                              ("^", {"marker": "^", "color": "gray", "ls": ""}, "diverged"),
                              ("dotted", {"color": "gray", "ls": ":", "lw": 0.8}, "SIDF validity limit pi/rho")):
        if kind in seen:
            ax.plot([], [], label=text, **style)
    _frequency_axis(ax, r"$S_\sigma$ [dB]" + (" (true error)" if true_error else ""),
                    title or "pseudo-sensitivity", title_size=9)
    return fig


def plot_monte_carlo(results, ax=None, title=None, nominal=None):
    """S_sigma percentiles of Monte Carlo results over frequency (Hz): the median as a line, the
    band between the lowest and highest percentile reported (5-95 % by default) shaded, the spec
    mask (black, dashed) and the nominal loop's quantization floor (grey). An infinite upper
    percentile (more samples diverged than it leaves out) is drawn as a triangle at the top.

    Parameters
    ----------
    results : sequence of MonteCarloResult
    nominal : sequence of PseudoSensitivity, optional
        Curves to draw beside the bands (e.g. the nominal loop's), thin and dotted.
    """
    fig, ax = figure_axes(ax, (7.0, 4.5))
    specs = set()
    for i, r in enumerate(results):
        pc = r.s_meas_pct_db if r.which == "meas" else r.s_true_pct_db
        lo, hi = pc[0], pc[-1]
        mid = 50.0 if 50.0 in r.percentiles else r.percentiles[len(pc) // 2]
        med = r.percentile_db(mid)
        name = r.label or default_label(r, i)
        what = "median" if mid == 50.0 else f"{mid:g} %"
        line, = ax.semilogx(r.freqs_hz, np.where(np.isfinite(med), med, np.nan), marker=".", ms=3,
                            label=f"{name}: {what} (n = {r.n})")
        finite = np.isfinite(lo) & np.isfinite(hi)
        if len(r.percentiles) > 1:
            ax.fill_between(r.freqs_hz, np.where(finite, lo, np.nan), np.where(finite, hi, np.nan),
                            color=line.get_color(), alpha=0.2, lw=0,
                            label=f"{r.percentiles[0]:g}-{r.percentiles[-1]:g} %")
        inf = np.isinf(hi)
        if np.any(inf):
            ax.semilogx(r.freqs_hz[inf], np.ones(int(inf.sum())), "^", color=line.get_color(), ms=6,
                        transform=ax.get_xaxis_transform(), clip_on=False)
        if r.spec is not None and tuple(r.spec.max_db) not in specs:
            specs.add(tuple(r.spec.max_db))
            ok = np.isfinite(r.spec_db)
            lbl = "spec" + ("" if r.violation_fraction is None else f" ({100 * r.violation_fraction:.3g} % violate)")
            ax.semilogx(r.freqs_hz[ok], r.spec_db[ok], "k--", lw=1.2, label=lbl)
        if i == 0 and np.all(np.isfinite(r.floor_db)):
            ax.semilogx(r.freqs_hz, r.floor_db, color="gray", ls=":", lw=0.8, label="Q/A (nominal)")
    for c in nominal or ():
        ax.semilogx(c.freqs_hz, c.s_meas_db, ":", lw=1.0, label=c.label or "nominal")
    _frequency_axis(ax, r"$S_\sigma$ [dB]", title or "Monte Carlo S_sigma: median and percentile band\n(triangles: "
                    "upper percentile infinite, diverged samples)", title_size=9)
    return fig


def plot_closed_loop_hosidf(cl, pseudo_sensitivity=None, ax=None, title=None):
    """Frequency-domain S_inf (and |S_z1|) in dB over frequency (Hz), beside time-domain S_sigma.

    Points where the closed-loop prediction is not valid are drawn as x on a thin line.

    Parameters
    ----------
    cl : ClosedLoopHOSIDF
    pseudo_sensitivity : PseudoSensitivity or list of them, optional
        Time-domain results to draw beside it (measured-error S_sigma).
    """
    fig, ax = figure_axes(ax, (7.0, 4.5))
    f, y = cl.freqs_hz, cl.s_inf_db
    ok = np.where(cl.valid, y, np.nan)
    line, = ax.semilogx(f, ok, lw=2, label=f"S_inf ({cl.method})")
    ax.semilogx(f, y, lw=0.6, color=line.get_color(), alpha=0.6)
    if np.any(~cl.valid):
        ax.semilogx(f[~cl.valid], y[~cl.valid], "x", ms=4, color=line.get_color(), label="not valid")
    ax.semilogx(f, 20 * np.log10(np.abs(cl.s_z1)), "--", lw=1, label="|S_z1| (first harmonic)")
    if pseudo_sensitivity is not None:
        ps_list = pseudo_sensitivity if isinstance(pseudo_sensitivity, (list, tuple)) else [pseudo_sensitivity]
        for i, r in enumerate(ps_list):
            ax.semilogx(r.freqs_hz, r.s_meas_db, "o", ms=3, label=r.label or f"time-domain S_sigma {i}")
    _frequency_axis(ax, r"$S_\infty$, $|S_{z1}|$, $S_\sigma$ [dB]",
                    title or f"predicted S_inf{' of ' + cl.name if cl.name else ''} (x: not valid)",
                    title_size=9)
    return fig


def _plot_traces(ax, t, traces, reset_times, ylabel, title):
    """Traces ``{label: values}`` over ``t`` (s) with the reset instants as thin red lines."""
    fig, ax = figure_axes(ax, (7.0, 3.5))
    for label, v in traces.items():
        ax.plot(t, v, lw=0.8, label=label)
    for tr in reset_times:
        ax.axvline(tr, color="C3", lw=0.3, alpha=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    return fig


def plot_time(res, ax=None, title=None, periods=None):
    """Error traces (measured and true) of a SimulationResult, resets marked."""
    return _plot_traces(ax, res.t, {"e measured": res.e_meas, "e true": res.e_true}, res.reset_times, "error",
                        title or f"{res.mode} simulation, {res.n_resets} resets (red)")


def plot_open_loop(res, ax=None, title=None):
    """Input ``e`` and output ``u`` of an OpenLoopResult, resets marked."""
    return _plot_traces(ax, res.t, {"e (input)": res.e, "u (output)": res.u}, res.reset_times, "signal",
                        title or f"open-loop response, {res.reset_times.size} resets (red)")


def plot_sweep(res, ax=None, title=None, true_error=False):
    """S_sigma in dB over frequency (Hz) of a SweepResult: one curve per setting of its grid."""
    fig, ax = figure_axes(ax, (7.0, 4.5))
    column = "s_true_db" if true_error else "s_meas_db"
    curves = {}
    for r in res.rows:
        curves.setdefault(tuple((k, r[k]) for k in res.grid), []).append((r["freq_hz"], r[column]))
    for key, pts in curves.items():
        f, y = np.array(sorted(pts)).T
        ax.semilogx(f, y, marker=".", ms=3, label=", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                                                            for k, v in key))
    _frequency_axis(ax, r"$S_\sigma$ [dB]" + (" (true error)" if true_error else ""),
                    title or "sweep: pseudo-sensitivity per setting")
    return fig


def plot_degraded_band(band, ax=None, title=None):
    """A DegradedBand's level over frequency (Hz), its intervals shaded."""
    fig, ax = figure_axes(ax, (7.0, 3.5))
    ax.semilogx(band.freqs_hz, band.level, marker=".", ms=3)
    for lo, hi in band.intervals:
        ax.axvspan(lo, hi, color="C3", alpha=0.15, lw=0)
    _frequency_axis(ax, "|S| A / Q" if band.kind == "predicted" else "excess over max(ideal, floor) [dB]",
                    title or f"{band.kind} degraded band (shaded): {band}", legend=False)
    return fig


def with_prefix(x, unit="m"):
    """A quantity with the SI prefix that keeps 1-3 digits before the point: ``9.77e-6`` m is
    ``"9.77 um"``, ``1.31e-07`` m ``"131 nm"`` (prefixes p, n, u, m; ``u`` for micro).

    Parameters
    ----------
    x : float
        Value in ``unit`` (e.g. m).
    unit : str
        Unit symbol without prefix.

    Returns
    -------
    str
    """
    x = float(x)
    if x == 0 or not np.isfinite(x):
        return f"{x:g} {unit}"
    factor, prefix = _prefix(x)
    return f"{x / factor:.3g} {prefix}{unit}"


def _prefix(x):
    """``(factor, prefix)`` of the SI prefix (none, m, u, n, p) that keeps 1-3 digits before the
    point of ``x`` (none for values of 1 and above or below 1 p)."""
    for factor, prefix in ((1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"), (1e-12, "p")):
        if abs(x) >= factor * 0.9995:
            return factor, prefix
    return 1.0, ""


def plot_cpsd(results, ax=None, title=None, unit="m"):
    """Cumulative PSD of the error for CumulativePSD results (the error in ``unit``, m by
    default; the legend gives each rms with an SI prefix)."""
    fig, ax = figure_axes(ax, (7.0, 4.0))
    rms = [abs(float(r.rms)) for r in results if np.isfinite(r.rms) and r.rms != 0]
    # the axis in the squared unit whose prefix suits the largest rms (nm^2 for errors of ~100 nm)
    factor, prefix = _prefix(max(rms)) if rms else (1.0, "")
    for r in results:
        ax.semilogx(r.freqs_hz[1:], r.cpsd[1:] / factor**2, label=f"{r.label} (rms {with_prefix(r.rms, unit)})")
    _frequency_axis(ax, f"cumulative PSD [{prefix}{unit}$^2$]",
                    title or "cumulative power spectral density of the error")
    return fig


def plot_tr_tuning(tuning, title=None):
    """The k study: S_sigma peak vs k and low-frequency improvement vs k (TRTuning)."""
    fig, (a1, a2) = _figure(2, figsize=(7.0, 6.0))
    a1.plot(tuning.k, tuning.peak_db, "o-", label="with TR")
    if tuning.max_rise_db is not None:
        a1.plot(tuning.k, tuning.peak_no_tr_db + tuning.max_rise_db, "v:", color="C1", ms=4,
                label="no-TR peak + largest pointwise rise")
    a1.axhline(tuning.peak_no_tr_db, color="gray", ls="--", label="no TR")
    a1.axhspan(tuning.peak_no_tr_db, tuning.peak_no_tr_db + tuning.peak_tol_db, color="gray", alpha=0.15,
               label=f"tolerance {tuning.peak_tol_db:g} dB")
    if tuning.recommended_k is not None:
        for a in (a1, a2):
            a.axvline(tuning.recommended_k, color="C3", ls=":", lw=1)
    a1.set_ylabel("peak of S_sigma [dB]")
    a1.legend(fontsize=8)
    a2.plot(tuning.k, tuning.lf_improvement_db, "o-")
    a2.axhline(tuning.min_improvement_db, color="gray", ls="--", lw=0.8)
    band = "" if tuning.band_hz is None else f" ({tuning.band_hz[0]:.3g}-{tuning.band_hz[1]:.3g} Hz)"
    a2.set_ylabel("mean improvement [dB]")
    a2.set_xlabel(f"k   (rho = 1/(2 k f_c), f_c = {tuning.fc_hz:.4g} Hz)")
    a2.set_title("improvement over the band where quantization raises S_sigma" + band, fontsize=9)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    verdict = (f"recommended k = {tuning.recommended_k:g}" if tuning.recommended_k is not None
               else "time regularization does not help here")
    a1.set_title(title or f"time-regularization k study: {verdict}", fontsize=10)
    return fig


def plot_frf(est, model=None, title=None):
    """Measured FRF (FRFEstimate) against a fitted model, with the coherence."""
    fig, (am, ap, ac) = _figure(3, figsize=(7.0, 7.0))
    m = est.freqs_hz > 0
    f, H = est.freqs_hz[m], est.frf[m]
    am.semilogx(f, 20 * np.log10(np.abs(H)), ".", ms=2, label="estimate")
    ap.semilogx(f, np.degrees(np.angle(H)), ".", ms=2)
    if model is not None:
        Hm = model(2j * np.pi * f)
        am.semilogx(f, 20 * np.log10(np.abs(Hm)), label="fitted model")
        ap.semilogx(f, np.degrees(np.angle(Hm)))
    ac.semilogx(f, est.coherence[m])
    am.set_ylabel("magnitude [dB]")
    ap.set_ylabel("phase [deg]")
    ac.set_ylabel("coherence")
    ac.set_xlabel("f [Hz]")
    am.legend(fontsize=8)
    for a in (am, ap, ac):
        a.grid(True, which="both", alpha=0.3)
    am.set_title(title or "frequency response estimate", fontsize=10)
    return fig


def plot_tf_fit(fit, title=None):
    """A fitted model (``TFFit``) over its data: magnitude, phase and the relative error with the
    report's bands (their largest error marked)."""
    fig, (am, ap, ae) = _figure(3, figsize=(7.0, 7.0))
    f, H = fit.freqs_hz, fit.frf
    Hm = fit.tf(2j * np.pi * f)
    am.semilogx(f, 20 * np.log10(np.abs(H)), ".", ms=2, label="data")
    am.semilogx(f, 20 * np.log10(np.abs(Hm)), label="fitted model")
    ap.semilogx(f, np.degrees(np.unwrap(np.angle(H))), ".", ms=2)
    ap.semilogx(f, np.degrees(np.unwrap(np.angle(Hm))))
    ae.loglog(f, np.maximum(fit.rel_errors, 1e-16), color="0.3", lw=1, label="|P_fit - P_data| / |P_data|")
    for i, (name, b) in enumerate(fit.band_errors.items()):
        if not b["points"]:
            continue
        lo, hi = max(b["lo_hz"], f[0]), min(b["hi_hz"], f[-1])
        ae.axvspan(lo, hi, color=f"C{i}", alpha=0.12)
        ae.hlines(b["max_rel_error"], lo, hi, color=f"C{i}", label=f"{name}: max {b['max_rel_error']:.2g}")
    am.set_ylabel("magnitude [dB]")
    ap.set_ylabel("phase [deg]")
    am.legend(fontsize=8)
    for a in (am, ap):
        a.grid(True, which="both", alpha=0.3)
    fc = f", fc = {fit.fc_hz:g} Hz" if np.isfinite(fit.fc_hz) else ""
    _frequency_axis(ae, "relative error", None)
    am.set_title(title or f"fitted model: relative error {fit.rel_error:.3g}{fc}", fontsize=10)
    return fig


def save(fig, path_stem):
    """Save a figure as PNG and SVG; returns the two paths."""
    from pathlib import Path

    import matplotlib.pyplot as plt
    p = Path(path_stem)
    p.parent.mkdir(parents=True, exist_ok=True)
    from .fileio import atomic_path
    out = [p.with_suffix(".png"), p.with_suffix(".svg")]
    if fig.get_layout_engine() is not None:
        # the layout once for both files (each savefig would redo it: a third of a figure's cost,
        # in the text extents of its tick labels); the two files differ by < 1 pt in axis positions
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
    for path, kw in zip(out, ({"dpi": 130}, {})):
        with atomic_path(path) as tmp:  # whole or absent, whatever interrupts the run
            fig.savefig(tmp, format=path.suffix[1:], **kw)
    plt.close(fig)
    return out
