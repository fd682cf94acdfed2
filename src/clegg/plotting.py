"""matplotlib figures. Every function takes result objects and returns a Figure."""
from __future__ import annotations

import numpy as np


def _figure(nrows=2, sharex=True, figsize=(7.0, 5.5)):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(nrows, 1, sharex=sharex, figsize=figsize, constrained_layout=True)
    return fig, np.atleast_1d(axes)


def plot_describing(resp, title=None):
    """Bode plot of a SIDF beside its base-linear system, with HOSIDF magnitudes.

    Parameters
    ----------
    resp : DescribingResponse
    """
    fig, (am, ap) = _figure()
    w = resp.omega
    am.semilogx(w, 20 * np.log10(np.abs(resp.sidf)), label="SIDF $H_1$", lw=2)
    am.semilogx(w, 20 * np.log10(np.abs(resp.base_linear)), "--", label="base linear")
    for n, h in sorted(resp.hosidf.items()):
        with np.errstate(divide="ignore"):
            am.semilogx(w, 20 * np.log10(np.abs(h)), ":", label=f"HOSIDF $H_{n}$")
    ap.semilogx(w, np.degrees(np.angle(resp.sidf)), lw=2, label="SIDF")
    ap.semilogx(w, np.degrees(np.angle(resp.base_linear)), "--", label="base linear")
    am.set_ylabel("magnitude [dB]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel(r"$\omega$ [rad/s]")
    am.legend(fontsize=8)
    am.grid(True, which="both", alpha=0.3)
    ap.grid(True, which="both", alpha=0.3)
    am.set_title(title or f"Describing functions: {resp.name}")
    return fig


def plot_loop(margins, title=None):
    """Open loop ``|L|``, its phase and ``|S_DF|`` with crossover, PM and SIDF validity marked.

    Parameters
    ----------
    margins : LoopMargins
    """
    fig, (am, ap, asens) = _figure(3, figsize=(7.0, 7.5))
    w = margins.omega
    am.semilogx(w, 20 * np.log10(np.abs(margins.L)))
    am.axhline(0, color="k", lw=0.7)
    ph = np.degrees(np.unwrap(np.angle(margins.L)))
    ap.semilogx(w, ph)
    ap.axhline(-180, color="k", lw=0.7)
    asens.semilogx(w, 20 * np.log10(np.abs(margins.S)))
    for ax in (am, ap, asens):
        ax.axvline(margins.wc, color="C3", ls="--", lw=0.8)
        if np.isfinite(margins.w_df_max):
            ax.axvline(margins.w_df_max, color="C2", ls=":", lw=1.0)
        ax.grid(True, which="both", alpha=0.3)
    am.set_ylabel("|L| [dB]")
    ap.set_ylabel("angle L [deg]")
    asens.set_ylabel("|S_DF| [dB]")
    asens.set_xlabel(r"$\omega$ [rad/s]")
    txt = (f"wc = {margins.wc:.4g} rad/s ({margins.fc_hz:.4g} Hz), PM = {margins.pm_deg:.2f} deg, "
           f"GM = {margins.gm_db:.1f} dB, Ms = {20 * np.log10(margins.ms):.2f} dB")
    if np.isfinite(margins.w_df_max):
        txt += f"\nSIDF valid below pi/rho = {margins.w_df_max:.4g} rad/s (dotted)"
    am.set_title(title or "SIDF open loop", fontsize=10)
    asens.text(0.01, 0.02, txt, transform=asens.transAxes, fontsize=8, va="bottom")
    return fig


def save(fig, path_stem):
    """Save a figure as PNG and SVG; returns the two paths."""
    from pathlib import Path
    import matplotlib.pyplot as plt
    p = Path(path_stem)
    p.parent.mkdir(parents=True, exist_ok=True)
    out = [p.with_suffix(".png"), p.with_suffix(".svg")]
    fig.savefig(out[0], dpi=130)
    fig.savefig(out[1])
    plt.close(fig)
    return out
