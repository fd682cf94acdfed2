"""The mass system's reference amplitude, which the paper does not state.

S_sigma of a quantized loop depends on the amplitude A only through Q/A (the loop is
homogeneous between resets, the reset test is a sign test, and ``q_{cQ}(c v) = c q_Q(v)``), so
one map over (f, Q/A) settles, for each of the paper's mass-system claims, the range of A
where it holds. The report's A is then chosen by a stated criterion (``choose_amplitude``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..simulation.metrics import pseudo_sensitivity
from ..simulation.sinusoid import SigmaPoint, s_sigma_points, warn_about
from ..timereg import TimeRegularization
from .common import claim, db, mm, range_text, runs, save_study
from .figures import plot_sigma_map

#: The frequencies (rad/s) of the paper's statements about Fig. 3 and Fig. 4.
CLAIM_OMEGAS = (10.0, 63.0, 80.0)
#: Claim 1a ("at 10 rad/s the error is quantization-limited"): S_sigma within this of the
#: floor Q/A (dB), the ideal loop's at least ``FLOOR_MARGIN_DB`` below the floor.
FLOOR_TOL_DB = 3.0
FLOOR_MARGIN_DB = 10.0
#: Claim 1b ("a significant bump at 63 rad/s"): excess over max(ideal, floor) of at least this (dB).
BUMP_DB = 6.0
#: Claim 1c ("at 80 rad/s the difference is minimal"): |quantized - ideal| at most this (dB).
MINIMAL_DB = 2.0
#: Claim 3 ("TR - 5/2 f_c improves by up to about 10 dB"): largest reduction below f_c/3 of at
#: least this (dB): "about 10 dB" read as 10 +- 3 dB.
TR_GAIN_DB = 7.0
#: Claim 2 ("excessive resetting at 63 rad/s"): at least this many times the ideal loop's resets.
RESETS_FACTOR = 2.0
#: The four claims the report's amplitude is chosen by (see ``choose_amplitude``).
CHOICE_CLAIMS = ("1a", "1b", "1c", "3")


@dataclass
class AmplitudeMap:
    """S_sigma of the quantized mass loop over (A, f), with and without TR - 5/2 f_c.

    Arrays are (n_A, n_f) in dB unless named otherwise; ``ideal*`` are (n_f,) (an ideal loop's
    S_sigma does not depend on A)."""

    freqs_hz: np.ndarray
    amplitudes: np.ndarray
    q: float
    fc_hz: float
    s_q: np.ndarray
    s_tr: np.ndarray
    rpp_q: np.ndarray
    rpp_tr: np.ndarray
    converged: np.ndarray
    ideal: np.ndarray
    ideal_tr: np.ndarray
    rpp_ideal: np.ndarray
    holds: dict           # claim id -> (n_A,) bool
    numbers: dict         # claim id -> (n_A,) the number the claim is judged on
    chosen: float = np.nan

    @property
    def floor(self):
        return db(self.q / self.amplitudes)

    def rows(self):
        out = []
        for i, a in enumerate(self.amplitudes):
            for j, f in enumerate(self.freqs_hz):
                out.append({"amplitude": a, "q_over_a_db": float(self.floor[i]), "freq_hz": f,
                            "s_quantized_db": self.s_q[i, j], "s_tr_db": self.s_tr[i, j], "s_ideal_db": self.ideal[j],
                            "s_ideal_tr_db": self.ideal_tr[j], "resets_quantized": self.rpp_q[i, j],
                            "resets_tr": self.rpp_tr[i, j], "resets_ideal": self.rpp_ideal[j],
                            "converged": bool(self.converged[i, j])})
        return out


def grid(quick, q):
    """Frequencies (Hz; log grid plus the claims' frequencies) and amplitudes (Q/A = 2^-k)."""
    if quick:
        f = np.logspace(np.log10(0.5), np.log10(100.0), 9)
        ks = np.array([5, 7, 9, 11])
    else:
        f = np.logspace(np.log10(0.3), np.log10(200.0), 36)
        ks = np.arange(4, 16)
    f = np.unique(np.concatenate([f, np.array(CLAIM_OMEGAS) / (2 * np.pi)]))
    return f, q * 2.0 ** ks


def judge(freqs_hz, s_q, s_tr, ideal, rpp_q, rpp_ideal, floor, fc_hz):
    """Per amplitude (rows of ``s_q``, ``s_tr``, ``rpp_q``, dB / counts; ``floor`` per row): the
    number each claim is judged on and whether it holds; ``ideal``/``rpp_ideal`` per frequency."""
    f = np.asarray(freqs_hz, float)
    j10, j63, j80 = (int(np.argmin(np.abs(2 * np.pi * f - w))) for w in CLAIM_OMEGAS)
    s_q, s_tr, rpp_q = (np.atleast_2d(x) for x in (s_q, s_tr, rpp_q))
    fl = np.atleast_1d(floor)
    gain = np.where((f < fc_hz / 3)[None, :], s_q - s_tr, -np.inf)
    nums = {"1a": s_q[:, j10] - fl, "1b": s_q[:, j63] - np.maximum(ideal[j63], fl),
            "1c": np.abs(s_q[:, j80] - ideal[j80]), "2": rpp_q[:, j63] / rpp_ideal[j63],
            "3": np.max(gain, axis=1)}
    holds = {"1a": (np.abs(nums["1a"]) <= FLOOR_TOL_DB) & (ideal[j10] <= fl - FLOOR_MARGIN_DB),
             "1b": nums["1b"] >= BUMP_DB, "1c": nums["1c"] <= MINIMAL_DB, "2": nums["2"] >= RESETS_FACTOR,
             "3": nums["3"] >= TR_GAIN_DB}
    return nums, holds


def choose_amplitude(amplitudes, holds, ids=CHOICE_CLAIMS):
    """The report's amplitude: among the grid's A where the largest number of the claims ``ids``
    hold, the one nearest (in log A) the middle of the longest contiguous run of them.

    Returns ``(A, count, ids that hold there)``."""
    count = np.sum([holds[i] for i in ids], axis=0)
    lo, hi = max(runs(count == count.max()), key=lambda r: (r[1] - r[0], -r[0]))
    mid = np.exp(0.5 * (np.log(amplitudes[lo]) + np.log(amplitudes[hi])))
    k = lo + int(np.argmin(np.abs(np.log(amplitudes[lo:hi + 1] / mid))))
    return float(amplitudes[k]), int(count.max()), [i for i in ids if holds[i][k]]


def run_map(quant, ideal, fc_hz, quick, threads):
    """Simulate the map (all (loop, A, f) points in one batch, ``threads`` threads) and the ideal
    loop with and without TR - 5/2 f_c (``fc_hz`` the design crossover)."""
    q = quant.sensor.q
    f, amps = grid(quick, q)
    tr = TimeRegularization.from_crossover(fc_hz, 2.5)
    loops = (quant, quant.with_(time_regularization=tr))
    pts = [SigmaPoint(lp, float(x), float(a)) for lp in loops for a in amps for x in f]
    res = s_sigma_points(pts, threads=threads)
    warn_about(res, [p.freq_hz for p in pts], "amplitude map", stacklevel=2)
    shape = (2, amps.size, f.size)
    s = db(res["s_meas"]).reshape(shape)
    rpp = res["resets_per_period"].reshape(shape)
    conv = res["converged"].reshape(shape)
    r_i = pseudo_sensitivity(ideal, f, 1e-3, threads=threads)
    r_it = pseudo_sensitivity(ideal.with_(time_regularization=tr), f, 1e-3, threads=threads)
    m = AmplitudeMap(f, amps, q, fc_hz, s[0], s[1], rpp[0], rpp[1], conv[0] & conv[1],
                     r_i.s_meas_db, r_it.s_meas_db, r_i.resets_per_period, {}, {})
    m.numbers, m.holds = judge(f, m.s_q, m.s_tr, m.ideal, m.rpp_q, m.rpp_ideal, m.floor, fc_hz)
    m.chosen, _, _ = choose_amplitude(amps, m.holds)
    return m


CLAIM_TEXT = {
    "1a": ("at 10 rad/s the error is quantization-limited (S_sigma at the floor Q/A)",
           f"|S_q - Q/A| <= {FLOOR_TOL_DB:g} dB at 10 rad/s, ideal >= {FLOOR_MARGIN_DB:g} dB below the floor"),
    "1b": ("at 63 rad/s quantization causes a significant bump",
           f"S_q - max(ideal, Q/A) >= {BUMP_DB:g} dB at 63 rad/s"),
    "1c": ("at 80 rad/s the difference is minimal", f"|S_q - ideal| <= {MINIMAL_DB:g} dB at 80 rad/s"),
    "2": ("one period at 63 rad/s shows excessive resetting under quantization",
          f"resets per period at 63 rad/s >= {RESETS_FACTOR:g} x the ideal loop's"),
    "3": ("TR - 5/2 f_c improves S_sigma by up to about 10 dB",
          f"largest reduction below f_c/3 >= {TR_GAIN_DB:g} dB"),
}


def range_rows(m):
    """The report's table: per claim, its condition, the A range where it holds, and whether it
    holds at the chosen A."""
    k = int(np.argmin(np.abs(m.amplitudes - m.chosen)))
    rows = []
    for cid, (text, cond) in CLAIM_TEXT.items():
        rows.append({"claim": cid, "the paper says": text, "condition": cond,
                     "holds for": range_text(m.amplitudes, m.holds[cid]),
                     f"at A = {mm(m.chosen)}": "holds" if m.holds[cid][k] else "does not hold",
                     "number at the chosen A": f"{m.numbers[cid][k]:.2f}"})
    return rows


def study_amplitude_map(out, m, quant, band_rows):
    """The (f, Q/A) map study's figure and data (``m`` from ``run_map``, ``band_rows`` from
    ``band_law.measure``) and the claim that 1a-1c hold at one A; returns (studies, claims)."""
    fig = plot_sigma_map(m, band_rows)
    st = save_study(out, "mass_amplitude_map", fig, m.rows(),
                    {"loop": quant.describe(), "fc_hz": m.fc_hz, "freqs_hz": m.freqs_hz.tolist(),
                     "amplitudes": m.amplitudes.tolist(), "chosen_amplitude": m.chosen,
                     "thresholds": {"floor_tol_db": FLOOR_TOL_DB, "floor_margin_db": FLOOR_MARGIN_DB,
                                    "bump_db": BUMP_DB, "minimal_db": MINIMAL_DB, "tr_gain_db": TR_GAIN_DB,
                                    "resets_factor": RESETS_FACTOR}},
                    "S_sigma of the quantized mass loop over frequency and Q/A (Q = 9.77 um fixed, A varied). "
                    "Left: quantized minus ideal; the black contour is the degraded band (3 dB above "
                    "max(ideal, Q/A)), the dashed lines the band law's prediction. Right: the TR - 5/2 f_c gain. "
                    "Vertical lines: the paper's 10, 63, 80 rad/s; horizontal: the report's A. Read off, per "
                    "claim, the amplitudes where it holds: no horizontal line satisfies all of them.")
    both = m.holds["1b"] & m.holds["1c"]
    claims = [claim("1-all", "claims 1a, 1b, 1c hold at one reference amplitude (one figure, Fig. 3)",
                    f"1b holds for {range_text(m.amplitudes, m.holds['1b'])}, 1c for "
                    f"{range_text(m.amplitudes, m.holds['1c'])}", bool(both.any()),
                    assumption=None if not both.any() else f"A in {range_text(m.amplitudes, both)}",
                    reason="a bump at 63 rad/s and a minimal difference at 80 rad/s need disjoint ranges of A",
                    values={"1b_range": range_text(m.amplitudes, m.holds["1b"]),
                            "1c_range": range_text(m.amplitudes, m.holds["1c"])})]
    return [st], claims
