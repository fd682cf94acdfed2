"""Discretization of the loop and the coordinates in which the reset acts (method notes:
``docs/notes/sampled-data.md``).

Controller: Tustin (bilinear). With ``W = I - A T/2`` the discrete state is
``xi_k = W x_k - (T/2) B e_k`` and::

    xi_{k+1} = Ad xi_k + Bd e_k,    u_k = Cd xi_k + Dd e_k
    Ad = W^-1 (I + A T/2),  Bd = W^-1 B T,  Cd = C W^-1,  Dd = D + C W^-1 B T/2

A reset is the affine map ``xi <- Rm xi + Rn e_k``:

* ``"tustin"`` (default): reset the Tustin state, ``Rm = A_rho``, ``Rn = 0`` — what a
  Simulink or FPGA implementation of discretized blocks does;
* ``"physical"``: reset the continuous-time state ``x_k`` (trapezoidal update),
  ``Rm = W A_rho W^-1``, ``Rn = (Rm - I) (T/2) B``.

Plant: exact zero-order-hold discretization.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

COORDINATES = ("tustin", "physical")


@dataclass(frozen=True)
class DiscreteController:
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: float
    Rm: np.ndarray
    Rn: np.ndarray
    Ctd: np.ndarray
    Dtd: float
    coordinates: str
    Cwd: np.ndarray = None
    Dwd: float = 0.0


def tustin_controller(real, T, coordinates="tustin"):
    """Discretize a ``ControllerRealization`` with Tustin at sample time ``T`` (s)."""
    A, B, C, D = real.A, real.B, real.C, real.D
    n = A.shape[0]
    h = T / 2.0
    eye = np.eye(n)
    W = eye - A * h
    Winv = np.linalg.inv(W)
    Ad = Winv @ (eye + A * h)
    Bd = Winv @ B * T
    Cd = C @ Winv
    Dd = float(D[0, 0] + (C @ Winv @ B)[0, 0] * h)
    # trigger v = Ct x + Dt e with x = W^-1 (xi + h B e)
    Ctd = real.Ct @ Winv
    Dtd = float(real.Dt[0, 0] + (real.Ct @ Winv @ B)[0, 0] * h)
    # the reset element's output w = Cw x + Dw e, the same way (the sector reset law reads it)
    Cw = np.zeros((1, n)) if real.Cw is None else real.Cw
    Dw = np.zeros((1, 1)) if real.Dw is None else real.Dw
    Cwd = Cw @ Winv
    Dwd = float(Dw[0, 0] + (Cw @ Winv @ B)[0, 0] * h)
    if coordinates == "tustin":
        Rm = real.A_rho.copy()
        Rn = np.zeros(n)
    elif coordinates == "physical":
        Rm = W @ real.A_rho @ Winv
        Rn = ((Rm - eye) @ B * h)[:, 0]
    else:
        raise ValueError(f"reset_coordinates must be one of {COORDINATES}, got {coordinates!r}")
    return DiscreteController(Ad, Bd[:, 0], Cd[0], Dd, Rm, Rn, Ctd[0], Dtd, coordinates, Cwd[0], Dwd)


def zoh(A, B, T):
    """Exact ZOH discretization ``(e^{A T}, int_0^T e^{A s} ds B)``."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = B[:, 0]
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n]


def sampled_loop_matrices(Pa, Pb, Pc, Ad, Bd, Cd, Dd, delay):
    """The sampled base-linear closed loop ``(A, B)`` from the discretized plant ``(Pa, Pb, Pc)``
    (ZOH; ``Pb``, ``Pc`` 1-D) and controller ``(Ad, Bd, Cd, Dd)`` (Tustin; ``Bd``, ``Cd`` 1-D),
    with ``delay`` samples (0 or 1) of computational delay; ``A_rho = I``, inputs ``[r_k, d_k]``.
    The one builder of these matrices (``clegg.loop.sampled_closed_loop`` states the equations)."""
    Pb, Pc, Bd, Cd = Pb[:, None], Pc[None, :], Bd[:, None], Cd[None, :]
    npl, nc = Pa.shape[0], Ad.shape[0]
    Z = np.zeros
    if not delay:
        A = np.block([[Pa - Dd * Pb @ Pc, Pb @ Cd], [-Bd @ Pc, Ad]])
        B = np.block([[Dd * Pb, Pb], [Bd, Z((nc, 1))]])
    else:
        A = np.block([[Pa, Z((npl, nc)), Pb], [-Bd @ Pc, Ad, Z((nc, 1))], [-Dd * Pc, Cd, Z((1, 1))]])
        B = np.block([[Z((npl, 1)), Pb], [Bd, Z((nc, 1))], [np.full((1, 1), Dd), Z((1, 1))]])
    return A, B


def sampled_settling_time(max_abs_z, n_states, T, n_tau):
    """``n_tau`` time constants ``tau = T / -ln max|z|`` of the slowest pole of a stable sampled
    loop, in s (``T`` the sample time in s); a deadbeat loop (``max|z| = 0``) has settled after
    ``n_states`` samples. The one settling-time estimate of the sampled loop."""
    if max_abs_z == 0.0:
        return float(n_states * T)
    return float(n_tau * (T / -math.log(max_abs_z)))
