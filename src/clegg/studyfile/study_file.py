"""User studies from a TOML (or JSON) file: ``clegg run STUDY.toml``.

::

    name = "my stage"
    [plant]                 # num/den, or A/B/C (strictly proper)
    num = [3.038e4]
    den = [1.0, 0.7413, 243.3]
    [controller]            # type "cglp_pid" (paper eq. 6), "design" or "matrices" (A, B, C, D, A_rho)
    type = "cglp_pid"
    K = 16.41
    wi = 94.25
    wd = 529.2
    wt = 1679.0
    wr_alpha = 697.6
    wr = 812.1
    wf = 9420.0
    gamma = 0.0
    # or: type = "design", fc_hz = 150.0, pm_deg = 40.0, gamma = 0.0, and optionally
    #     cglp_share, a, wr, wf, wi_factor, wf_factor, order (see clegg.design_cglp_pid)
    [sensor]                # q, or full_scale + bits; optional noise
    q = 10e-9
    noise = "uniform"       # or "gaussian"
    noise_level = 700e-9
    seed = 1
    [simulation]
    fs = 10000.0
    reset_coordinates = "tustin"
    delay = 0
    [study]
    amplitude = 30e-6
    freqs_hz = [1.0, 1000.0, 40]   # start, stop, number of log-spaced points
    tr_k = [0, 2.5, 1.0]           # 0 = standard reset
    tr_fc_hz = 150.0               # design crossover f_c of rho = 1/(2 k f_c), Hz (default: SIDF crossover)

Every problem is reported as one ``StudyFileError`` naming the key.
"""
from __future__ import annotations

from .build import build, margins
from .run import run_study
from .schema import StudyFileError, load, reference_table, validate

__all__ = ["StudyFileError", "load", "validate", "build", "margins", "run_study", "reference_table"]
