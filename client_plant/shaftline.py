"""Shaftline dynamics, per side (paper eq. 10): 2 pi Ip dn/dt = QE + QP + Qf.

All torques are referred to the propeller shaft. The engine torque reaches the shaft through
a reduction gearbox of ratio ``i_gear`` (engine speed = i_gear * n; the ratio belongs to the
prime-mover installation, so it is given with the prime mover's section) with efficiency
``eta_gear``; the propeller's absorbed torque Q enters as QP = -Q; shaft-line friction Qf
(stern tube, plummer and thrust bearings) opposes rotation. The shaft is taken as rigid: its
first torsional mode (several Hz) lies far above the manoeuvring dynamics.

The thrust-bearing and shaft torque limits are the shafting's design limits, given with the
ship (the paper's QS_lim and the thrust-bearing limit that its thrust figures are scaled to) for
the automation's own limits to be set against; the model does not read them, nor break the
shaft when they are exceeded.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pydantic import Field

from runtime.section import Section
from runtime.jit import inline_kernel

__all__ = [
    "ShaftTorques",
    "ShaftlineConfig",
    "ShaftlineParams",
    "friction_torque",
    "gear_torque",
    "shaft_torques",
    "shaftline_params",
]

# Speed (rev/s) over which Coulomb friction goes smoothly through zero, so that the
# right-hand side stays continuous at standstill (about 0.6 rpm: far below any running speed).
_FRICTION_SMOOTHING_REV_S = 0.01


class ShaftlineConfig(Section):
    """Shaftline of one side: inertias, gearbox, friction and design limits."""

    gear_efficiency: float = Field(gt=0.5, le=1.0, description="gearbox mechanical efficiency (-)")
    propeller_inertia: float = Field(
        gt=0, description="polar inertia of propeller, hub and entrained water (kg m2)"
    )
    shaft_inertia: float = Field(ge=0, description="polar inertia of the shafting and the gear's low-speed wheel (kg m2)")
    engine_side_inertia: float = Field(
        ge=0,
        description="polar inertia at engine speed of the gear's pinions and couplings, without the prime mover (kg m2)",
    )
    friction_static: float = Field(ge=0, description="Coulomb part of shaft friction at the shaft (N m)")
    friction_viscous: float = Field(ge=0, description="viscous part of shaft friction at the shaft (N m per rev/s)")
    thrust_bearing_limit: float = Field(gt=0, description="thrust-bearing design load (N)")
    shaft_torque_limit: float = Field(gt=0, description="maximum shaftline torque QS_lim (N m)")


class ShaftlineParams(NamedTuple):
    """Shaftline parameters of one ship (both sides alike)."""

    gear_ratio: float  # i (-)
    gear_efficiency: float  # eta (-)
    propeller_inertia: float  # (kg m2), propeller side of the torsionmeter
    shaft_inertia: float  # (kg m2)
    engine_side_inertia: float  # (kg m2) at engine speed
    friction_static: float  # (N m)
    friction_viscous: float  # (N m s/rev)


class ShaftTorques(NamedTuple):
    """The measured torque on one shaftline, at the propeller shaft (N m), and its acceleration."""

    shaft: float  # QS, what a torsionmeter between gearbox and propeller reads
    n_dot: float  # shaft acceleration (rev/s2)


def shaftline_params(config: ShaftlineConfig, gear_ratio: float) -> ShaftlineParams:
    """The parameters of one shaftline; the gear ratio comes with the prime mover, the design limits stay in the config."""
    return ShaftlineParams(gear_ratio=float(gear_ratio), **config.floats_for(ShaftlineParams))


@inline_kernel
def gear_torque(qe: float, n: float, p: ShaftlineParams) -> float:
    """Engine torque QE (N m at the engine) delivered to the shaft through the gearbox (N m).

    Losses always oppose the power flow: engine driving, i*eta*QE; shaft driving the engine
    (windmilling against a braking engine), i*QE/eta.
    """
    if qe * n >= 0.0:
        return p.gear_ratio * p.gear_efficiency * qe
    return p.gear_ratio * qe / p.gear_efficiency


@inline_kernel
def friction_torque(n: float, p: ShaftlineParams) -> float:
    """Shaftline friction Qf (N m) at shaft speed n (rev/s), opposing rotation, smooth through n = 0."""
    return -(p.friction_static * math.tanh(n / _FRICTION_SMOOTHING_REV_S) + p.friction_viscous * n)


@inline_kernel
def shaft_torques(qe: float, q_prop: float, n: float, inertia_total: float, p: ShaftlineParams) -> ShaftTorques:
    """Shaft acceleration from 2 pi Ip dn/dt = QE + QP + Qf (QP = -Q), and the torques measured.

    Args:
        qe: engine brake torque QE (N m at the engine).
        q_prop: propeller absorbed torque Q (N m), positive in normal ahead running.
        n: shaft speed (rev/s).
        inertia_total: Ip, all rotating masses referred to the shaft (kg m2).
        p: shaftline parameters.

    The torsionmeter sits between gearbox and propeller, so it reads the propeller torque plus
    the torque that accelerates what lies aft of it: QS = Q + 2 pi I_prop dn/dt.
    """
    n_dot = (gear_torque(qe, n, p) - q_prop + friction_torque(n, p)) / (2.0 * math.pi * inertia_total)
    return ShaftTorques(q_prop + 2.0 * math.pi * p.propeller_inertia * n_dot, n_dot)
