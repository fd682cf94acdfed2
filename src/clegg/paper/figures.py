"""Figures of the paper studies that no library result type draws: the (f, Q/A) map, the
band law, the separated TR effects, the stage bands and the two k studies. Every figure has
the report's cell size (``FIGSIZE``) so that the report's grid has equal cells."""
from __future__ import annotations

import numpy as np

from ..plotting import plot_pseudo_sensitivity

#: Size of every report figure (inches): one 4:3 cell of the report's grid.
FIGSIZE = (8.0, 6.0)


def _figure(nrows=1, ncols=1, sharex=True, height_ratios=None):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(nrows, ncols, sharex=sharex, figsize=FIGSIZE, constrained_layout=True,
                             gridspec_kw=None if height_ratios is None else {"height_ratios": height_ratios})
    return fig, np.atleast_1d(axes)


def _edges_log(x):
    lx = np.log(np.asarray(x, float))
    mid = 0.5 * (lx[1:] + lx[:-1])
    return np.exp(np.concatenate([[2 * lx[0] - mid[0]], mid, [2 * lx[-1] - mid[-1]]]))


def _edges_lin(y):
    y = np.asarray(y, float)
    mid = 0.5 * (y[1:] + y[:-1])
    return np.concatenate([[2 * y[0] - mid[0]], mid, [2 * y[-1] - mid[-1]]])


def plot_sigma_map(m, predicted=None):
    """Two heat maps over (f, Q/A): quantized minus ideal S_sigma, and the TR - 5/2 gain.

    ``predicted``: optional rows with ``q_over_a``, ``pred_low_hz``, ``pred_high_hz`` (band law)."""
    fig, (a1, a2) = _figure(2, 1)
    y = m.floor
    order = np.argsort(y)
    fx, fy = _edges_log(m.freqs_hz), _edges_lin(y[order])
    diff = (m.s_q - m.ideal[None, :])[order]
    gain = (m.s_q - m.s_tr)[order]
    p1 = a1.pcolormesh(fx, fy, diff, cmap="magma", vmin=0, vmax=30, shading="flat")
    fig.colorbar(p1, ax=a1, label="quantized - ideal [dB]")
    p2 = a2.pcolormesh(fx, fy, gain, cmap="RdBu_r", vmin=-10, vmax=10, shading="flat")
    fig.colorbar(p2, ax=a2, label="TR - 5/2 gain [dB]")
    excess = (m.s_q - np.maximum(m.ideal[None, :], m.floor[:, None]))[order]
    yc = y[order]
    for ax in (a1, a2):
        ax.set_xscale("log")
        if len(yc) > 1:
            ax.contour(m.freqs_hz, yc, excess, levels=[3.0], colors="k", linewidths=1.0)
        for w in (10.0, 63.0, 80.0):
            ax.axvline(w / (2 * np.pi), color="w" if ax is a1 else "k", ls=":", lw=1.0)
        if np.isfinite(m.chosen):
            ax.axhline(20 * np.log10(m.q / m.chosen), color="C2", lw=1.5)
        if predicted:
            qa = np.array([20 * np.log10(r["q_over_a"]) for r in predicted])
            for key in ("pred_low_hz", "pred_high_hz"):
                ax.plot([r[key] for r in predicted], qa, "--", color="C0", lw=1.2)
        ax.set_ylabel("Q/A [dB]")
        ax.set_xlim(fx[0], fx[-1])
    a1.set_title("S_sigma quantized - ideal (contour: degraded band, dashed: band law, green: report's A)",
                 fontsize=9)
    a2.set_title("TR - 5/2 f_c gain: S_sigma(standard) - S_sigma(TR) under quantization", fontsize=9)
    a2.set_xlabel("f [Hz]")
    return fig


def _plain_log(**kw):
    """matplotlib's LogFormatter (it picks which ticks get a label) writing each label as a plain
    number (``0.2``, ``20``) instead of ``2 x 10^-1``."""
    from matplotlib.ticker import LogFormatter

    class PlainLog(LogFormatter):
        def _num_to_string(self, x, vmin, vmax):
            return f"{x:g}"

    return PlainLog(**kw)


def plot_band_law(rows, law):
    """Measured band edges against Q/A with the band law, and the measured constants."""
    fig, (a1, a2) = _figure(2, 1)
    x = np.array([r["q_over_a"] for r in rows])
    for key, pk, mk, lab in (("f_low_hz", "pred_low_hz", "o", "lower"), ("f_high_hz", "pred_high_hz", "s", "upper")):
        a1.loglog(x, [r[key] for r in rows], mk, label=f"{lab} edge, measured")
        a1.loglog(x, [r[pk] for r in rows], "-", lw=1, label=f"{lab} edge, band law")
    a1.set_ylabel("edge frequency [Hz]")
    a1.legend(fontsize=8)
    a1.set_title(f"degraded band edges vs Q/A (fitted exponents {law['exponent_low']:.2f} lower, "
                 f"{law['exponent_high']:.2f} upper)", fontsize=9)
    a2.loglog(x, [r["c_low"] for r in rows], "o", label="lower edge: |S_DF| A / Q")
    a2.loglog(x, [r["c_high"] for r in rows], "s", label="upper edge: |S_DF| A / Q")
    lib = law["library"]
    for i, c in enumerate((lib["c_low"], lib["c_high"])):
        a2.axhline(c, color="gray", ls="-", lw=0.8,
                   label=f"library constants {lib['c_low']:g}, {lib['c_high']:g}" if i == 0 else None)
    for a in (a1, a2):     # plain numbers on the log axes (0.2, 3, 20), not 2 x 10^-1
        a.yaxis.set_major_formatter(_plain_log())
        a.yaxis.set_minor_formatter(_plain_log(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    a2.set_ylabel("|S_DF| A / Q at the edge")
    a2.set_xlabel("Q/A")
    a2.legend(fontsize=8)
    a2.set_title(f"band law constants: fitted c_low = {law['c_low']:.3g}, c_high = {law['c_high']:.3g} "
                 f"(library {lib['c_low']:g}, {lib['c_high']:g})", fontsize=9)
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    return fig


def plot_tr_effects(curves, title):
    """S_sigma of the named curves, their resets per period, and the TR effects in dB.

    ``curves``: dict with PseudoSensitivity values under the keys "ideal", "ideal_tr",
    "quantized", "quantized_tr" and optionally "base_linear"."""
    fig, (a1, a2, a3) = _figure(3, 1, height_ratios=[2.2, 1, 1])
    order = [k for k in ("ideal", "ideal_tr", "quantized", "quantized_tr", "base_linear") if k in curves]
    plot_pseudo_sensitivity([curves[k] for k in order], ax=a1, title=title)
    a1.set_xlabel("")
    for n, k in enumerate(order):
        if k == "base_linear":  # its "resets" are zero crossings with no effect (A_rho = I)
            continue
        r = curves[k]
        a2.semilogx(r.freqs_hz, r.resets_per_period, marker=".", ms=3, color=f"C{n}", label=r.label)
    a2.set_yscale("log")
    a2.axhline(2, color="gray", ls="--", lw=0.8, label="2 per period (nominal)")
    a2.set_ylabel("resets / period")
    f = curves["quantized"].freqs_hz
    g_q = curves["quantized"].s_meas_db - curves["quantized_tr"].s_meas_db
    g_i = curves["ideal"].s_meas_db - curves["ideal_tr"].s_meas_db
    a3.semilogx(f, g_q, label="TR gain, quantized loop")
    a3.semilogx(f, g_i, label="TR gain, ideal loop")
    a3.semilogx(f, g_q - g_i, "k--", label="attributable to quantization")
    a3.axhline(0, color="gray", lw=0.7)
    a3.set_ylabel("gain [dB]")
    a3.set_xlabel("f [Hz]")
    for a in (a2, a3):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    return fig


def plot_stage_bands(ideal, cases, measured_band_hz, bands, title):
    """Stage S_sigma for several amplitude/noise cases (top) and their excess over
    max(ideal, floor) with the measured and simulated degraded bands (bottom)."""
    fig, (a1, a2) = _figure(2, 1, height_ratios=[2, 1])
    plot_pseudo_sensitivity([ideal] + list(cases), ax=a1, title=title)
    a1.set_xlabel("")
    for i, (r, b) in enumerate(zip(cases, bands)):
        a2.semilogx(r.freqs_hz, b.level, marker=".", ms=3, color=f"C{i + 1}", label=r.label)
        for lo, hi in b.intervals:
            a2.plot([lo, hi], [-2 - 1.2 * i] * 2, color=f"C{i + 1}", lw=4, solid_capstyle="butt")
    for ax in (a1, a2):
        ax.axvspan(*measured_band_hz, color="gold", alpha=0.25, lw=0)
    a2.axhline(3.0, color="gray", ls="--", lw=0.8)
    a2.set_ylabel("excess [dB]")
    a2.set_xlabel("f [Hz]")
    a2.set_title("excess over max(ideal, floor; with noise: its plateau); bars: simulated bands (> 3 dB); "
                 "gold: measured (paper)",
                 fontsize=8)
    a2.grid(True, which="both", alpha=0.3)
    a2.set_ylim(-2 - 1.2 * len(cases), None)
    return fig


def plot_k_studies(tunings, labels, jumps):
    """Two k studies side by side (design vs SIDF crossover): peak vs k, improvement vs k, and
    S_sigma of TR - 1 f_c against no TR near the crossover where its jump starts."""
    fig, (a1, a2, a3) = _figure(3, 1, sharex=False)
    for i, (tu, lab) in enumerate(zip(tunings, labels)):
        c = f"C{i}"
        a1.plot(tu.k, tu.peak_db, "o-", color=c, label=f"{lab} (recommended k = {tu.recommended_k})")
        a1.axhline(tu.peak_no_tr_db, color=c, ls=":", lw=0.8)
        a2.plot(tu.k, tu.lf_improvement_db, "o-", color=c, label=lab)
        f, s0, s1 = jumps[i]["freqs_hz"], jumps[i]["no_tr_db"], jumps[i]["k1_db"]
        if i == 0:
            a3.semilogx(f, s0, color="gray", label="no TR")
        a3.semilogx(f, s1, color=c, label=f"TR - 1 f_c, {lab}")
        if jumps[i]["start_hz"] is not None:
            a3.axvline(jumps[i]["start_hz"], color=c, ls="--", lw=0.8)
    a1.set_ylabel("peak of S_sigma [dB]")
    a1.set_title("k study: dotted = peak without TR", fontsize=9)
    a2.set_ylabel("mean improvement [dB]")
    a2.set_xlabel("k")
    a3.set_ylabel("S_sigma [dB]")
    a3.set_xlabel("f [Hz] (dashed: where TR - 1 f_c first exceeds no TR by 1 dB)")
    for a in (a1, a2, a3):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    return fig


def plot_reset_laws(panels, peak_hz):
    """One panel per loop, ``panels`` a sequence of ``(title, curves, band_hz)``: S_sigma of the
    loop under several reset laws (``curves``, PseudoSensitivity) with the floor Q/A, and beneath
    it their resets per period; shaded: the loop's degraded band ``band_hz`` and the peak region
    ``peak_hz`` (Hz). The laws' legend is drawn once, in the first panel."""
    import matplotlib.pyplot as plt
    n = len(panels)
    fig, axes = plt.subplots(2 * n, 1, figsize=(FIGSIZE[0], 4.4 * n), constrained_layout=True,
                             gridspec_kw={"height_ratios": [2.2, 1] * n})
    for i, (title, curves, band_hz) in enumerate(panels):
        a1, a2 = axes[2 * i], axes[2 * i + 1]
        a2.sharex(a1)
        plot_pseudo_sensitivity(curves, ax=a1, title=title)
        a1.set_xlabel("")
        if i:
            a1.get_legend().remove()
        else:
            a1.legend(fontsize=6, ncol=2)
        for k, r in enumerate(curves):
            a2.semilogx(r.freqs_hz, r.resets_per_period, marker=".", ms=3, color=f"C{k}", label=r.label)
            bad = ~r.converged
            if np.any(bad):
                a2.semilogx(r.freqs_hz[bad], r.resets_per_period[bad], "x", color=f"C{k}", ms=5)
        a2.set_yscale("symlog", linthresh=1.0)  # a law that stops resetting shows 0
        a2.set_ylim(0, None)
        a2.axhline(2, color="gray", ls="--", lw=0.8, label="2 per period (nominal)")
        a2.set_ylabel("resets / period")
        a2.set_xlabel("f [Hz]")
        for a in (a1, a2):  # the shading labelled once, in the first lower legend
            a.axvspan(*band_hz, color="gold", alpha=0.2, lw=0,
                      label="degraded band (zero crossing)" if a is a2 else None)
            a.axvspan(*peak_hz, color="C7", alpha=0.12, lw=0, label="peak region" if a is a2 else None)
        a2.grid(True, which="both", alpha=0.3)
        if i == 0:
            handles, labels = a2.get_legend_handles_labels()
            keep = [j for j, lab in enumerate(labels) if lab not in {r.label for r in curves}]
            a2.legend([handles[j] for j in keep], [labels[j] for j in keep], fontsize=6, ncol=3, loc="upper right")
    return fig


def plot_word_lengths(rows, gains, words, resolutions_nm, double, change_db, title):
    """The word-length study: the largest change of S_sigma in the band against double precision
    (top; dotted: the ``change_db`` threshold; a ringed point has overflows) and TR's gain (bottom;
    dashed: double's), against the word length, from the rows and ``tr_gains`` of
    ``fixed_point.compare_words``."""
    fig, (a1, a2) = _figure(2, 1, height_ratios=[1.6, 1])
    n = 0
    for k, nm in enumerate(resolutions_nm):
        for tr in dict.fromkeys(r["tr"] for r in rows if r["nm"] == nm):
            rs = {r["word"]: r for r in rows if r["nm"] == nm and r["tr"] == tr}
            w = [x for x in words if x in rs]
            a1.plot(w, [rs[x]["change_db"] for x in w], marker="o" if tr == "no TR" else "s", color=f"C{n}",
                    label=f"{nm} nm, {tr}")
            ov = [x for x in w if rs[x]["overflows"] > 0]
            if ov:
                a1.plot(ov, [rs[x]["change_db"] for x in ov], "o", mfc="none", mec="k", ms=11, label="overflows")
            n += 1
        c = ("k", "C7")[k % 2]               # one colour per resolution, none of the panel above's
        a2.plot(words, [gains[(nm, x)] for x in words], marker="o", color=c, label=f"{nm} nm")
        a2.axhline(gains[(nm, double)], color=c, ls="--", lw=0.9)
    for a, y in ((a1, change_db), (a1, -change_db)):
        a.axhline(y, color="gray", ls=":", lw=0.9)
    a1.set_title(title, fontsize=10)
    a1.set_ylabel("largest change vs double [dB]")
    a1.set_yscale("symlog", linthresh=1.0)
    a2.set_ylabel("TR gain [dB]")
    a2.set_xlabel("word length [bits]")
    for a in (a1, a2):
        a.set_xticks(list(words))
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    return fig
