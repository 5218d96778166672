"""Linear inverted pendulum and capture-point dynamics (eqs. 3, 6-8, 10, 11, 22).

With omega = sqrt(g / z) the LIPM  x'' = omega^2 (x - p)  (eq. 3) becomes, in the coordinates
(x, xi) with the capture point xi = x + x'/omega (eq. 6), the cascade

    x'  = -omega x + omega xi          (eq. 7)
    xi' =  omega xi - omega p          (eq. 8)

Under a ZMP p held constant over T the exact solution is (eq. 22 for xi)

    xi(T) = p + e^{omega T} (xi0 - p)
    x(T)  = p + e^{-omega T} (x0 - p) + sinh(omega T) (xi0 - p)

All functions work per axis and broadcast over trailing (x, y) coordinates.
"""

from __future__ import annotations

import numpy as np


def omega_of(g: float, z_com: float) -> float:
    """Natural frequency omega = sqrt(g / z) [1/s] of the LIPM (eq. 3)."""
    if g <= 0 or z_com <= 0:
        raise ValueError(f"g and z_com must be positive, got g={g}, z_com={z_com}")
    return float(np.sqrt(g / z_com))


def cp_discrete(omega: float, T: float) -> tuple[float, float]:
    """Exact discretisation (A, B) of the CP dynamics (eqs. 10-11) for sampling time T [s].

    xi_{k+1} = A xi_k + B p_k with A = e^{omega T}, B = 1 - e^{omega T} (per axis).
    """
    a = float(np.exp(omega * T))
    return a, 1.0 - a


def lipm_discrete(omega: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of the (x, xi) cascade (eqs. 7-8) for one axis.

    Returns (Ad, Bd) with (x, xi)_{k+1} = Ad (x, xi)_k + Bd p_k.
    """
    ep, em = np.exp(omega * T), np.exp(-omega * T)
    sh = 0.5 * (ep - em)
    Ad = np.array([[em, sh], [0.0, ep]])
    Bd = np.array([1.0 - em - sh, 1.0 - ep])
    return Ad, Bd


def lipm_discrete_xv(omega: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of the LIPM x'' = omega^2 (x - p) (eq. 3) in the coordinates
    (x, x') for one axis: (Ad, Bd) with (x, x')_{k+1} = Ad (x, x')_k + Bd p_k, i.e.

        x_{k+1} - p  = cosh(omega T) (x_k - p) + sinh(omega T) x'_k / omega
        x'_{k+1}     = omega sinh(omega T) (x_k - p) + cosh(omega T) x'_k
    """
    ep, em = np.exp(omega * T), np.exp(-omega * T)
    ch, sh = 0.5 * (ep + em), 0.5 * (ep - em)
    Ad = np.array([[ch, sh / omega], [omega * sh, ch]])
    Bd = np.array([1.0 - ch, -omega * sh])
    return Ad, Bd


def propagate(omega: float, x0, xi0, p, T: float):
    """COM and CP after holding the ZMP p for T [s] (exact, eqs. 7, 8, 22).

    Args:
        x0, xi0, p: COM, CP and ZMP [m], any broadcastable shapes (e.g. (2,)).
        T: duration [s]; may be an array (broadcast against the leading axis) for a whole
            trajectory at once, e.g. T = np.arange(1, n + 1)[:, None] * dt.
    Returns:
        (x, xi) at time T.
    """
    x0, xi0, p = np.asarray(x0, float), np.asarray(xi0, float), np.asarray(p, float)
    ep, em = np.exp(omega * np.asarray(T)), np.exp(-omega * np.asarray(T))
    xi = p + ep * (xi0 - p)
    x = p + em * (x0 - p) + 0.5 * (ep - em) * (xi0 - p)
    return x, xi


def cp_of(x, xd, omega: float):
    """Capture point xi = x + x'/omega (eq. 6) [m]."""
    return np.asarray(x, float) + np.asarray(xd, float) / omega


def zmp_equivalent_of_force(p, accel, omega: float):
    """ZMP shift equivalent to an external horizontal COM acceleration `accel` [m/s^2].

    x'' = omega^2 (x - p) + a  is  x'' = omega^2 (x - (p - a / omega^2)).
    """
    return np.asarray(p, float) - np.asarray(accel, float) / omega**2
