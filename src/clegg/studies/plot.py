"""Figures of a study run: S_sigma curves per time-regularization setting."""
from __future__ import annotations

import numpy as np

from ..metrics import PseudoSensitivity


def k_label(k):
    return "standard reset" if k == 0 else f"TR - {k:g} fc"


def curves_from_sweep(res, tr_k, freqs_hz, amplitude):
    """One ``PseudoSensitivity`` per ``k`` of the sweep table ``res``."""
    curves = []
    for k in tr_k:
        sel = res.select(k=k)
        rho = sel.rows[0]["rho"]
        curves.append(PseudoSensitivity(freqs_hz, amplitude, 10 ** (sel.column("s_meas_db") / 20),
                                        10 ** (sel.column("s_true_db") / 20), sel.column("resets_per_period"),
                                        sel.column("converged"), sel.column("diverged"), sel.rows[0]["floor_db"],
                                        sel.column("t_ss"), np.pi / rho if rho else np.inf, label=k_label(k)))
    return curves


def plot_study(curves, title, path_stem):
    """Draw the S_sigma curves and save them as PNG and SVG at ``path_stem``."""
    from ..plotting import plot_pseudo_sensitivity, save
    return save(plot_pseudo_sensitivity(curves, title=title), path_stem)
