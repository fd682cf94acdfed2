"""The paper's two systems (its Tables I and II), ready to use.

Lengths are in metres, times in seconds, frequencies in rad/s unless named ``_hz``.
"""
from __future__ import annotations

import control

from .controller import cglp_pid

#: Mass system of the paper (Table I): plant ``1/(m s^2)`` with m = 1 kg. ``wc`` is the design
#: crossover the table states (942 rad/s = 149.9 Hz), which the tuning rule rho = 1/(2 k f_c) uses
#: in the paper; with the table's K the SIDF loop crosses at 1075.5 rad/s (171.2 Hz).
MASS = {
    "wc": 942.0,
    "plant": {"num": [1.0], "den": [1.0, 0.0, 0.0]},
    "controller": {"K": 6.0954e5, "wi": 94.0, "wd": 530.0, "wt": 1.68e3, "wr_alpha": 160.0,
                   "wr": 172.0, "wf": 9.42e3, "gamma": 0.5},
    "full_scale_m": 5000e-6, "bits": 9, "fs": 10e3,
}

#: Precision positioning stage of the paper (Table II); ``wc`` its design crossover in rad/s
#: (the SIDF loop crosses at 150.0 Hz).
STAGE = {
    "wc": 942.5,
    "plant": {"num": [3.038e4], "den": [1.0, 0.7413, 243.3]},
    "controller": {"K": 16.41, "wi": 94.25, "wd": 529.2, "wt": 1679.0, "wr_alpha": 697.6,
                   "wr": 812.1, "wf": 9420.0, "gamma": 0.0},
    "q_m": (10e-9, 80e-9), "amplitude_m": 30e-6, "noise_max_m": 700e-9, "fs": 10e3,
}


def mass_plant():
    """``P(s) = 1/s^2`` (m = 1 kg), position in m for force in N."""
    return control.tf(MASS["plant"]["num"], MASS["plant"]["den"])


def mass_controller(gamma=None):
    p = dict(MASS["controller"])
    if gamma is not None:
        p["gamma"] = gamma
    return cglp_pid(**p)


def stage_plant():
    """``P(s) = 3.038e4 / (s^2 + 0.7413 s + 243.3)`` identified on the stage."""
    return control.tf(STAGE["plant"]["num"], STAGE["plant"]["den"])


def stage_controller(gamma=None):
    p = dict(STAGE["controller"])
    if gamma is not None:
        p["gamma"] = gamma
    return cglp_pid(**p)
