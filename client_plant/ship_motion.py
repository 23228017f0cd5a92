"""3-DOF (surge, sway, yaw) rigid-body motion of the twin-screw ship, in Fossen's (2011) notation.

The paper's eq. 9, ``M nu_dot + C(nu) nu = tau_H + tau_P + tau_R``, restricted to the
horizontal plane (no heave, roll or pitch; no environment forces)::

    nu  = (u, v, r)      body-fixed velocities (m/s, m/s, rad/s), origin amidships
    eta = (x, y, psi)    earth-fixed position (m, m) and heading (rad), x north, y east

    M = M_RB + M_A = | m - X_udot        0              0        |   | m11  0    0   |
                     |     0         m - Y_vdot   m x_G - Y_rdot |  = |  0  m22  m23  |
                     |     0      m x_G - N_vdot  I_z - N_rdot   |   |  0  m23  m33  |

(Y_rdot = N_vdot, the symmetric mean: see client_plant.hull), and the rigid-body plus
added-mass Coriolis-centripetal matrix C = C_RB + C_A::

    C_RB = |     0            0      -m (x_G r + v) |    C_A = |  0    0    Y_vdot v + Y_rdot r |
           |     0            0           m u       |          |  0    0       -X_udot u        |
           | m (x_G r + v)  -m u           0        |          | -Y_vdot v - Y_rdot r  X_udot u  0 |

    C(nu) = |        0              0       -m22 v - m23 r |
            |        0              0          m11 u       |
            | m22 v + m23 r      -m11 u          0         |

C is skew-symmetric: it does no work (``nu^T C nu = 0``).

Forces: tau_H from client_plant.hull (resistance, Clarke's damping without the C_A share,
cross-flow drag); propellers at (x_P, -y_P) port and (x_P, +y_P) starboard::

    X_P = (1 - t) (T_port + T_stbd),   Y_P = 0,   N_P = -(1 - t) sum_i y_i T_i

tau_R the sum of both rudders (client_plant.rudder). Kinematics::

    x_dot = u cos(psi) - v sin(psi),   y_dot = u sin(psi) + v cos(psi),   psi_dot = r

One ship per call, over floats: nu = (u, v, r) and psi as arguments, per-side quantities
(thrust, rudder angle, advance speed) as a port and a starboard argument (side 0 port, 1
starboard); compiled or run as written (``runtime.jit``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from client_plant.hull import HullParams, hull_forces, propeller_wake_fraction
from client_plant.rudder import PORT, STARBOARD, RudderParams, rudder_forces, rudder_inflow
from runtime.jit import inline_kernel

__all__ = [
    "advance_speeds",
    "coriolis_force",
    "coriolis_matrix",
    "kinematics",
    "mass_matrix",
    "propeller_forces",
    "rhs",
    "rhs_at",
    "rudders_force",
    "ship_forces",
]

Rates = tuple[float, float, float, float, float, float]  # (u', v', r', x', y', psi')
Vector3 = tuple[float, float, float]  # (X, Y, N) (N, N, N m), or (x', y', psi')


@inline_kernel
def _mass_terms(hull: HullParams) -> tuple[float, float, float, float]:
    """m11, m22, m23, m33 of M = M_RB + M_A (kg, kg, kg m, kg m2)."""
    return (
        hull.mass - hull.x_udot,
        hull.mass - hull.y_vdot,
        hull.mass * hull.x_g - hull.y_rdot,
        hull.inertia_z - hull.n_rdot,
    )


def mass_matrix(hull: HullParams) -> npt.NDArray[np.float64]:
    """M = M_RB + M_A (kg, kg m, kg m2), shape (3, 3), symmetric and positive definite."""
    m11, m22, m23, m33 = _mass_terms(hull)
    return np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])


@inline_kernel
def _coriolis_terms(u: float, v: float, r: float, hull: HullParams) -> tuple[float, float]:
    """The entries c13 = -m22 v - m23 r (kg/s) and c23 = m11 u (kg/s) of C(nu); c31 = -c13, c32 = -c23."""
    m11, m22, m23, _ = _mass_terms(hull)
    return -m22 * v - m23 * r, m11 * u


def coriolis_matrix(u: float, v: float, r: float, hull: HullParams) -> npt.NDArray[np.float64]:
    """C(nu) = C_RB + C_A (kg/s, kg m/s, kg m2/s) at nu = (u, v, r), shape (3, 3), skew-symmetric."""
    c13, c23 = _coriolis_terms(u, v, r, hull)
    return np.array([[0.0, 0.0, c13], [0.0, 0.0, c23], [-c13, -c23, 0.0]])


@inline_kernel
def coriolis_force(u: float, v: float, r: float, hull: HullParams) -> Vector3:
    """C(nu) nu (N, N, N m) at nu = (u, v, r): ``(c13 r, c23 r, -c13 u - c23 v)``, no work done."""
    c13, c23 = _coriolis_terms(u, v, r, hull)
    return c13 * r, c23 * r, -c13 * u - c23 * v


@inline_kernel
def advance_speeds(u: float, v: float, r: float, hull: HullParams) -> tuple[float, float]:
    """Advance speeds (Va_port, Va_stbd) (m/s) at the propellers, from the local hull velocity at nu = (u, v, r).

    ``u_i = u - r y_i``, y_i = -y_P port, +y_P starboard (the inner propeller of a turn sees
    the lower speed); ``Va_i = u_i (1 - w_P)`` while the local flow comes from ahead,
    ``Va_i = u_i`` when it comes from astern (the propeller is then upstream of the hull,
    w = 0; *ours*), with the drift/yaw-corrected w_P of
    :func:`client_plant.hull.propeller_wake_fraction`.
    """
    wake = propeller_wake_fraction(u, v, r, hull)
    port = u + r * hull.propeller_y
    stbd = u - r * hull.propeller_y
    va_port = port * (1.0 - wake) if port > 0.0 else port
    va_stbd = stbd * (1.0 - wake) if stbd > 0.0 else stbd
    return va_port, va_stbd


@inline_kernel
def propeller_forces(t_port: float, t_stbd: float, hull: HullParams) -> Vector3:
    """tau_P (N, N, N m) of the thrusts T (N, positive ahead): ``X_P = (1 - t) sum T_i``, ``N_P = -(1 - t) sum y_i T_i``."""
    share = 1.0 - hull.thrust_deduction
    e_port = share * t_port
    e_stbd = share * t_stbd
    return e_port + e_stbd, 0.0, hull.propeller_y * (e_port - e_stbd)


@inline_kernel
def rudders_force(
    v: float,
    r: float,
    va_port: float,
    va_stbd: float,
    t_port: float,
    t_stbd: float,
    delta_port: float,
    delta_stbd: float,
    hull: HullParams,
    rudder: RudderParams,
) -> Vector3:
    """tau_R (N, N, N m), the sum of both rudders, each fed by the race of the propeller ahead of it.

    Args as :func:`rhs`; va_port, va_stbd are :func:`advance_speeds` of the same nu (m/s);
    ``hull`` gives the rudders the water density and propeller diameter.
    """
    rho = hull.water_density
    d = hull.propeller_diameter
    u_r, v_r = rudder_inflow(va_port, t_port, v, r, rudder, rho, d)
    port = rudder_forces(delta_port, u_r, v_r, PORT, rudder, rho)
    u_r, v_r = rudder_inflow(va_stbd, t_stbd, v, r, rudder, rho, d)
    stbd = rudder_forces(delta_stbd, u_r, v_r, STARBOARD, rudder, rho)
    return port.x + stbd.x, port.y + stbd.y, port.n + stbd.n


@inline_kernel
def ship_forces(
    u: float,
    v: float,
    r: float,
    va_port: float,
    va_stbd: float,
    t_port: float,
    t_stbd: float,
    delta_port: float,
    delta_stbd: float,
    hull: HullParams,
    rudder: RudderParams,
) -> Vector3:
    """tau = tau_H + tau_P + tau_R (N, N, N m) at nu = (u, v, r), with the advance speeds given.

    Args as :func:`rhs`; va_port, va_stbd are :func:`advance_speeds` of the same nu (m/s).
    """
    x_h, y_h, n_h = hull_forces(u, v, r, hull)
    x_p, y_p, n_p = propeller_forces(t_port, t_stbd, hull)
    x_r, y_r, n_r = rudders_force(v, r, va_port, va_stbd, t_port, t_stbd, delta_port, delta_stbd, hull, rudder)
    return x_h + x_p + x_r, y_h + y_p + y_r, n_h + n_p + n_r


@inline_kernel
def kinematics(u: float, v: float, r: float, psi: float) -> Vector3:
    """eta_dot = R(psi) nu (m/s, m/s, rad/s): ``(u cos psi - v sin psi, u sin psi + v cos psi, r)``."""
    c, s = math.cos(psi), math.sin(psi)
    return u * c - v * s, u * s + v * c, r


@inline_kernel
def rhs(
    u: float,
    v: float,
    r: float,
    psi: float,
    t_port: float,
    t_stbd: float,
    delta_port: float,
    delta_stbd: float,
    hull: HullParams,
    rudder: RudderParams,
) -> Rates:
    """Right-hand side of the 3-DOF motion: ``nu_dot = M^-1 (tau_H + tau_P + tau_R - C(nu) nu)``, ``eta_dot = R(psi) nu``.

    The advance speeds that feed the rudders are computed here from nu
    (:func:`advance_speeds`); a caller that has them already (for the propeller model) calls
    :func:`rhs_at`.

    Args:
        u: surge velocity (m/s).
        v: sway velocity (m/s).
        r: yaw rate (rad/s), positive turning to starboard.
        psi: heading (rad).
        t_port: thrust of the port propeller (N), positive ahead.
        t_stbd: thrust of the starboard propeller (N).
        delta_port: port rudder angle (rad), positive to starboard.
        delta_stbd: starboard rudder angle (rad).
        hull: the hull.
        rudder: the rudders.

    Returns:
        (u', v', r') (m/s2, m/s2, rad/s2) and (x', y', psi') (m/s, m/s, rad/s).
    """
    va_port, va_stbd = advance_speeds(u, v, r, hull)
    return rhs_at(u, v, r, psi, va_port, va_stbd, t_port, t_stbd, delta_port, delta_stbd, hull, rudder)


@inline_kernel
def rhs_at(
    u: float,
    v: float,
    r: float,
    psi: float,
    va_port: float,
    va_stbd: float,
    t_port: float,
    t_stbd: float,
    delta_port: float,
    delta_stbd: float,
    hull: HullParams,
    rudder: RudderParams,
) -> Rates:
    """:func:`rhs` with the advance speeds (m/s) given: :func:`advance_speeds` of the same nu, which the step has already.

    M is solved in closed form: surge alone, sway and yaw coupled by m23
    (``det = m22 m33 - m23^2``).
    """
    tau_x, tau_y, tau_n = ship_forces(u, v, r, va_port, va_stbd, t_port, t_stbd, delta_port, delta_stbd, hull, rudder)
    c_x, c_y, c_n = coriolis_force(u, v, r, hull)
    f_x, f_y, f_n = tau_x - c_x, tau_y - c_y, tau_n - c_n
    m11, m22, m23, m33 = _mass_terms(hull)
    det = m22 * m33 - m23 * m23
    v_dot = (m33 * f_y - m23 * f_n) / det
    r_dot = (m22 * f_n - m23 * f_y) / det
    x_dot, y_dot, psi_dot = kinematics(u, v, r, psi)
    return f_x / m11, v_dot, r_dot, x_dot, y_dot, psi_dot
