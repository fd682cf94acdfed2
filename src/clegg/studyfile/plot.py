"""Figures of a study run: S_sigma curves per time-regularization setting, or a heat map when
there are more settings than a reader can tell apart."""
from __future__ import annotations

import numpy as np

from ..simulation.metrics import PseudoSensitivity

#: Beyond this many curves one axes is unreadable (and slow to draw): a heat map is drawn instead.
MAX_CURVES = 8


def k_label(k):
    return "standard reset" if k == 0 else f"TR - {k:g} fc"


def curves_from_sweep(res, tr_k, freqs_hz, amplitude):
    """One ``PseudoSensitivity`` per ``k`` of the sweep table ``res``."""
    curves = []
    for k in tr_k:
        sel = res.select(k=k)
        rho = sel.rows[0]["rho"]
        extra = {}
        for e in ("meas", "true"):  # the spread of per-period maxima, where the table has it
            cols = [f"s_{e}_{q}_db" for q in ("p05", "median", "p95")]
            if all(c in sel.rows[0] for c in cols):
                extra[f"s_{e}_band"] = 10 ** (np.column_stack([sel.column(c) for c in cols]) / 20)
        if "reason" in sel.rows[0]:
            extra["reasons"] = tuple(str(r) for r in sel.column("reason"))
        curves.append(PseudoSensitivity(freqs_hz, amplitude, 10 ** (sel.column("s_meas_db") / 20),
                                        10 ** (sel.column("s_true_db") / 20), sel.column("resets_per_period"),
                                        sel.column("converged"), sel.column("diverged"), sel.column("floor_db"),
                                        sel.column("t_ss"), np.pi / rho if rho else np.inf, label=k_label(k),
                                        **extra))
    return curves


def plot_heat_map(curves, tr_k, title):
    """S_sigma (dB) over frequency (Hz) and k as a colour map; diverged points are left blank."""
    import matplotlib.pyplot as plt
    order = np.argsort(tr_k, kind="stable")
    ks = np.asarray(tr_k, float)[order]
    z = np.array([curves[i].s_meas_db for i in order])
    fig, ax = plt.subplots(figsize=(7.0, 4.5), constrained_layout=True)
    f = curves[0].freqs_hz
    mesh = ax.pcolormesh(f, np.arange(ks.size), np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=r"$S_\sigma$ [dB]")
    ax.set_xscale("log")
    ticks = np.unique(np.linspace(0, ks.size - 1, min(ks.size, 10)).round().astype(int))
    ax.set_yticks(ticks, [f"{ks[i]:g}" for i in ticks])
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("k (0: standard reset)")
    ax.set_title(f"{title}: {ks.size} settings as a heat map (more than {MAX_CURVES} curves)", fontsize=9)
    return fig


def plot_study(curves, tr_k, title, path_stem):
    """Draw the S_sigma curves (or, beyond ``MAX_CURVES``, a heat map) and save them as PNG and SVG
    at ``path_stem``. Returns a short description of what was drawn."""
    from ..plotting import plot_pseudo_sensitivity, save
    if not any(np.isfinite(c.s_meas_db).any() for c in curves):
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7.0, 4.5))
        ax.text(0.5, 0.5, "every point diverged: no S_sigma to draw", ha="center", va="center")
        ax.set_axis_off()
        ax.set_title(title, fontsize=10)
        save(fig, path_stem)
        return "no curve: every point diverged"
    if len(curves) > MAX_CURVES:
        save(plot_heat_map(curves, tr_k, title), path_stem)
        return f"heat map of {len(curves)} settings (more than {MAX_CURVES} curves are not drawn one by one)"
    save(plot_pseudo_sensitivity(curves, title=title), path_stem)
    return f"{len(curves)} curves"
