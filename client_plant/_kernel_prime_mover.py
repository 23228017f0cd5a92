"""Compiled kernel of ``client_plant.prime_mover``: one shaftline side of one ship per call.

A scalar mirror of the numpy reference (which stays the readable model and is not changed), for
the offline driver that loops over ships itself. Same operations in the same order as the
reference, so results agree to the last bit but for libm ulps in exp and pow.

Parameters: ``pack_prime_mover(params)`` gives one record per ship, dtype ``PRIME_MOVER_DTYPE``
(the ``PrimeMoverParams`` fields, with nested ``governor``, ``diesel`` and ``gas_turbine``
records; the batch-level flags ``has_diesel`` / ``has_gas_turbine`` are not per ship and are not
packed: the kernel selects the kind per ship on ``is_gas_turbine``, so a mixed batch works).

State of one side: 6 float64 slots from an offset k, in the order of ``PrimeMoverState``::

    st[k + PM_INTEGRATOR]           I, governor integral term (-)
    st[k + PM_FUEL]                 fuel-actuator position (-)
    st[k + PM_BOOST]                diesel boost (-), held for a GT
    st[k + PM_GAS_GENERATOR_SPEED]  GT N_gg (-), held for a diesel
    st[k + PM_CUTOFF]               overspeed cut-off latch, 0.0 / 1.0
    st[k + PM_TRIPPED]              overspeed trip latch, 0.0 / 1.0

``pack_prime_mover_state`` lays a (B, 2) reference state out side-major as (B, 12): port's 6
slots, then starboard's.

Kernels (``@njit``, p a record of ``PRIME_MOVER_DTYPE``)::

    prime_mover_step(dt, st, k, signal, n_engine, p)
        -> (torque, power, burnt, fuel_flow, at_torque_limit, overspeed_cutoff, tripped)
    brake_torque(st, k, n_engine, p) -> torque
"""

from __future__ import annotations

import math
from dataclasses import fields

import numba
import numpy as np

from client_plant import prime_mover as pm

__all__ = [
    "PM_BOOST",
    "PM_CUTOFF",
    "PM_FUEL",
    "PM_GAS_GENERATOR_SPEED",
    "PM_INTEGRATOR",
    "PM_STATE_SIZE",
    "PM_TRIPPED",
    "PRIME_MOVER_DTYPE",
    "brake_torque",
    "pack_prime_mover",
    "pack_prime_mover_state",
    "prime_mover_dtype",
    "prime_mover_step",
    "unpack_prime_mover_state",
]

PM_INTEGRATOR = 0  # I (-, fuel fraction)
PM_FUEL = 1  # fuel actuator (-)
PM_BOOST = 2  # diesel boost (-)
PM_GAS_GENERATOR_SPEED = 3  # GT N_gg (-)
PM_CUTOFF = 4  # latch 0.0 / 1.0
PM_TRIPPED = 5  # latch 0.0 / 1.0
PM_STATE_SIZE = 6

# The state fields in slot order; the pack/unpack helpers rely on it matching the offsets above.
_STATE_FIELDS = ("integrator", "fuel", "boost", "gas_generator_speed", "cutoff", "tripped")

# The per-ship (B, 1) fields of PrimeMoverParams; the nested groups follow as records.
_TOP_FIELDS = ("is_gas_turbine", "rated_power", "rated_speed", "rated_torque", "inertia", "coupling_inertia")
_GROUPS = (("governor", pm.GovernorParams), ("diesel", pm.DieselParams), ("gas_turbine", pm.GasTurbineParams))

_REV = 2.0 * np.pi  # rad per revolution, the reference's constant
_FRICTION_SMOOTHING = pm._FRICTION_SMOOTHING  # one value for both, so a change there reaches here


_DECAYS = ("boost_decay", "valve_decay", "gg_decay", "gg_rundown_decay")  # exp(-step / tau) of the fixed lags


def prime_mover_dtype() -> np.dtype:
    """Record dtype of one ship's ``client_plant.prime_mover.PrimeMoverParams`` (float64 fields).

    Besides the reference's fields, ``decay_step`` and the ``_DECAYS``: the factors
    exp(-dt / tau) of the lags whose time constant is fixed, taken once for the plant's step
    dt = ``decay_step`` (0 where none was given); a step of another dt computes them afresh.
    """
    groups = [(name, np.dtype([(f.name, np.float64) for f in fields(cls)])) for name, cls in _GROUPS]
    decays = [(name, np.float64) for name in ("decay_step", *_DECAYS)]
    return np.dtype([(name, np.float64) for name in _TOP_FIELDS] + groups + decays)


PRIME_MOVER_DTYPE = prime_mover_dtype()


def _per_ship(value: np.ndarray, batch: int) -> np.ndarray:
    """A (B, 1) parameter as (B,): one scalar per ship, both sides share it."""
    return np.broadcast_to(np.asarray(value, dtype=np.float64), (batch, 1))[:, 0]


def pack_prime_mover(p: pm.PrimeMoverParams, step: float = 0.0) -> np.ndarray:
    """Records (B,) of ``client_plant.prime_mover.PrimeMoverParams`` for the kernels, decays for ``step`` (s) if > 0."""
    batch = int(np.asarray(p.is_gas_turbine).shape[0])
    rec = np.zeros(batch, dtype=PRIME_MOVER_DTYPE)
    for name in _TOP_FIELDS:
        rec[name] = _per_ship(getattr(p, name), batch)
    for group, cls in _GROUPS:
        values = getattr(p, group)
        for f in fields(cls):
            rec[group][f.name] = _per_ship(getattr(values, f.name), batch)
    if step > 0.0:
        d, g = p.diesel, p.gas_turbine
        taus = (d.boost_time_constant, g.fuel_valve_time_constant, g.gg_time_constant, g.gg_rundown_time_constant)
        rec["decay_step"] = step
        for name, tau in zip(_DECAYS, taus, strict=True):
            rec[name] = _per_ship(np.exp(-step / np.asarray(tau, dtype=np.float64)), batch)  # numpy's exp, as _lag
    return rec


def pack_prime_mover_state(state: pm.PrimeMoverState) -> np.ndarray:
    """State rows (B, 12) of a (B, 2) ``client_plant.prime_mover.PrimeMoverState``, side-major."""
    batch = int(np.asarray(state.fuel).shape[0])
    x = np.empty((batch, 2, PM_STATE_SIZE))
    for slot, name in enumerate(_STATE_FIELDS):
        x[:, :, slot] = np.broadcast_to(np.asarray(getattr(state, name), dtype=np.float64), (batch, 2))
    return x.reshape(batch, 2 * PM_STATE_SIZE)


def unpack_prime_mover_state(x: np.ndarray) -> pm.PrimeMoverState:
    """The (B, 2) ``client_plant.prime_mover.PrimeMoverState`` of state rows (B, 12), exact."""
    sides = np.asarray(x, dtype=np.float64).reshape(-1, 2, PM_STATE_SIZE)
    return pm.PrimeMoverState(**{name: sides[:, :, slot].copy() for slot, name in enumerate(_STATE_FIELDS)})


# ----------------------------------------------------------------------------------------------
# Shared
# ----------------------------------------------------------------------------------------------
# np.maximum / np.minimum propagate NaN where Python's max / min would not; these keep numpy's
# behaviour so a NaN from a bad input shows up in the kernel as in the reference.


@numba.njit(cache=True, error_model="numpy")
def _maximum(a, b):
    """``np.maximum`` of two floats (NaN propagates)."""
    if math.isnan(a) or a >= b:
        return a
    return b


@numba.njit(cache=True, error_model="numpy")
def _minimum(a, b):
    """``np.minimum`` of two floats (NaN propagates)."""
    if math.isnan(a) or a <= b:
        return a
    return b


@numba.njit(cache=True, error_model="numpy")
def _power_line(nu):
    """Kernel of ``prime_mover._power_line``: 1/nu, inf at standstill (nu <= 1e-9)."""
    if nu > 1e-9:
        return 1.0 / nu
    return np.inf


@numba.njit(cache=True, error_model="numpy")
def _lag(x, target, tau, dt):
    """Kernel of ``prime_mover._lag``: exact step of x' = (target - x) / tau."""
    return target + (x - target) * math.exp(-dt / tau)


@numba.njit(cache=True, error_model="numpy")
def _fixed_lag(x, target, tau, dt, decay, p):
    """``_lag`` of a fixed tau whose factor exp(-dt / tau) the record holds as ``decay`` for dt = p.decay_step."""
    if dt == p.decay_step:
        return target + (x - target) * decay
    return _lag(x, target, tau, dt)


# ----------------------------------------------------------------------------------------------
# Diesel (nu: fraction of the diesel's rated speed, torques as fractions of Q_MCR)
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _diesel_max_torque(nu, d):
    """Kernel of ``prime_mover._diesel_max_torque`` (-)."""
    rise = (nu - d.idle_fraction) / (d.torque_limit_knee_speed - d.idle_fraction)
    q = d.torque_limit_at_idle + (1.0 - d.torque_limit_at_idle) * rise
    return _minimum(_maximum(q, d.torque_limit_at_idle), 1.0)


@numba.njit(cache=True, error_model="numpy")
def _diesel_friction(nu, d):
    """Kernel of ``prime_mover._diesel_friction``: Q_f = f0 sgn(nu) + (f1 - f0) nu |nu| (-)."""
    sign = _minimum(_maximum(nu / _FRICTION_SMOOTHING, -1.0), 1.0)
    return d.friction_at_zero_speed * sign + (d.friction_at_rated_speed - d.friction_at_zero_speed) * nu * abs(nu)


@numba.njit(cache=True, error_model="numpy")
def _diesel_torque_gain(nu, d):
    """Kernel of ``prime_mover._diesel_torque_gain``: (1 + f1) eta(nu) (-)."""
    off = nu - d.efficiency_peak_speed
    eta = (1.0 - d.efficiency_curvature * (off * off)) * d.efficiency_norm
    return (1.0 + d.friction_at_rated_speed) * _maximum(eta, 1e-3)


@numba.njit(cache=True, error_model="numpy")
def _diesel_map(nu, d):
    """Kernel of ``prime_mover._DieselMap.at``: (gain, friction, fuel_limit u_Q, firing) at nu."""
    gain = _diesel_torque_gain(nu, d)
    friction = _diesel_friction(nu, d)
    envelope = _minimum(_diesel_max_torque(nu, d), _power_line(nu))
    fuel_limit = _maximum((envelope + friction) / gain, 0.0)
    firing = nu * d.rated_speed >= d.min_firing_speed
    return gain, friction, fuel_limit, firing


@numba.njit(cache=True, error_model="numpy")
def _diesel_burnt(fuel, fuel_limit, firing):
    """Kernel of ``prime_mover._DieselMap.burnt``: rack under the quantity limit, 0 not firing (-)."""
    if firing:
        return _minimum(_maximum(fuel, 0.0), fuel_limit)
    return 0.0


@numba.njit(cache=True, error_model="numpy")
def _diesel_lag(nu, d):
    """Kernel of ``prime_mover._diesel_lag``: rack lag plus mean combustion delay (s)."""
    n = _maximum(nu * d.rated_speed, d.min_firing_speed)
    return d.rack_time_constant + 1.0 / (2.0 * n) + 1.0 / (d.cylinders * n)


@numba.njit(cache=True, error_model="numpy")
def _diesel_kind(fuel, boost, n, d, fuel_max):
    """Kernel of ``prime_mover._diesel_kind``: the _Kind fields as a tuple, in its order."""
    nu = n / d.rated_speed
    gain, friction, fuel_limit, firing = _diesel_map(nu, d)
    burnt = _diesel_burnt(fuel, fuel_limit, firing)
    torque = d.rated_torque * (burnt * gain - friction)
    flow = d.fuel_flow_rated * burnt * _maximum(nu, 0.0)
    smoke = d.smoke_fuel_at_zero_boost + (d.smoke_fuel_at_full_boost - d.smoke_fuel_at_zero_boost) * boost
    u_hi = _minimum(_minimum(fuel_limit, smoke), fuel_max)
    # u_lo, lead K_f, steady phi_ss, c_lo are 0 for a diesel; c_hi the actuator saturation.
    return torque, burnt, flow, 0.0, u_hi, 0.0, 0.0, 0.0, fuel_max, _diesel_lag(nu, d)


@numba.njit(cache=True, error_model="numpy")
def _diesel_brake_torque(fuel, nu, d):
    """Kernel of ``prime_mover._diesel_brake_torque``: QE (N m)."""
    gain, friction, fuel_limit, firing = _diesel_map(nu, d)
    return d.rated_torque * (_diesel_burnt(fuel, fuel_limit, firing) * gain - friction)


# ----------------------------------------------------------------------------------------------
# Gas turbine (x = N_gg, nu: fraction of rated PT speed, torques as fractions of Q_rated)
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _gt_gas_power(x, g):
    """Kernel of ``prime_mover._gt_gas_power``: g(x) (-)."""
    g_i = g.gas_power_at_idle
    if x >= g.ngg_idle:
        above = (_maximum(x - g.ngg_idle, 0.0) / (1.0 - g.ngg_idle)) ** g.gas_power_exponent
        return g_i + (1.0 - g_i) * above
    below = _maximum(x - g.ngg_self_sustaining, 0.0) / (g.ngg_idle - g.ngg_self_sustaining)
    return g_i * below


@numba.njit(cache=True, error_model="numpy")
def _gt_ngg_for_power(power, g):
    """Kernel of ``prime_mover._gt_ngg_for_power``: inverse of g(x) (-)."""
    g_i = g.gas_power_at_idle
    if power >= g_i:
        root = (_maximum(power - g_i, 0.0) / (1.0 - g_i)) ** (1.0 / g.gas_power_exponent)
        return g.ngg_idle + (1.0 - g.ngg_idle) * root
    return g.ngg_self_sustaining + (g.ngg_idle - g.ngg_self_sustaining) * _maximum(power, 0.0) / g_i


@numba.njit(cache=True, error_model="numpy")
def _gt_line(nu, g):
    """Kernel of ``prime_mover._gt_line``: k - (k - 1) nu (-)."""
    return g.stall_torque_ratio - (g.stall_torque_ratio - 1.0) * nu


@numba.njit(cache=True, error_model="numpy")
def _gt_steady_fuel(x, g):
    """Kernel of ``prime_mover._gt_steady_fuel``: phi_ss(x) = phi_0 + (1 - phi_0) g(x) (-)."""
    return g.fuel_at_zero_power + (1.0 - g.fuel_at_zero_power) * _gt_gas_power(x, g)


@numba.njit(cache=True, error_model="numpy")
def _gt_fuel_steady_ngg(fuel, g):
    """Kernel of ``prime_mover._gt_fuel_steady_ngg``: N_ss(phi) (-)."""
    return _gt_ngg_for_power((fuel - g.fuel_at_zero_power) / (1.0 - g.fuel_at_zero_power), g)


@numba.njit(cache=True, error_model="numpy")
def _gt_limit_ngg(nu, g):
    """Kernel of ``prime_mover._gt_limit_ngg``: N_gg giving the envelope torque at nu (-)."""
    line = _gt_line(nu, g)
    envelope = _maximum(_minimum(_minimum(g.max_torque, _power_line(nu)), g.gas_power_at_max * line), 0.0)
    power = envelope / line if line > 0.0 else 0.0  # 0 beyond the runaway speed
    return _minimum(_gt_ngg_for_power(power, g), g.ngg_max)


@numba.njit(cache=True, error_model="numpy")
def _gt_torque(power, fuel, nu, g):
    """Kernel of ``prime_mover._gt_torque`` given g(N_gg): QE = Q_rated g (k - (k - 1) nu), 0 flamed out (N m).

    Takes the gas power rather than N_gg so that the step, which needs g(N_gg) for phi_ss too,
    evaluates the pow once (the same value: g is a pure function of N_gg).
    """
    if fuel >= g.flameout_fuel * g.idle_fuel:
        return g.rated_torque * power * _gt_line(nu, g)
    return 0.0


@numba.njit(cache=True, error_model="numpy")
def _gt_kind(fuel, x, n, g, fuel_max):
    """Kernel of ``prime_mover._gt_kind``: the _Kind fields as a tuple, in its order."""
    nu = n / g.rated_speed
    power = _gt_gas_power(x, g)
    steady = g.fuel_at_zero_power + (1.0 - g.fuel_at_zero_power) * power  # phi_ss(N_gg)
    torque = _gt_torque(power, fuel, nu, g)
    flow = g.fuel_flow_rated * fuel
    u_hi = _minimum(_gt_steady_fuel(_gt_limit_ngg(nu, g), g), fuel_max)
    c_lo = _maximum(steady - g.decel_fuel_margin, g.idle_fuel)
    c_hi = _minimum(steady + g.accel_fuel_margin, fuel_max)
    return (torque, fuel, flow, g.idle_fuel, u_hi, g.fuel_control_gain, steady, c_lo, c_hi,
            g.fuel_valve_time_constant)


# ----------------------------------------------------------------------------------------------
# The step
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def brake_torque(st, k, n_engine, p):
    """Kernel of ``client_plant.prime_mover.brake_torque``: QE (N m) of the side at st[k:k+6], n_engine (rev/s)."""
    fuel = st[k + PM_FUEL]
    if p.is_gas_turbine > 0.5:
        g = p.gas_turbine
        return _gt_torque(_gt_gas_power(st[k + PM_GAS_GENERATOR_SPEED], g), fuel, n_engine / g.rated_speed, g)
    d = p.diesel
    return _diesel_brake_torque(fuel, n_engine / d.rated_speed, d)


@numba.njit(cache=True, error_model="numpy")
def _speed_setpoint(signal, gov):
    """Kernel of ``client_plant.prime_mover.speed_setpoint``: n_set (rev/s), S clipped to [0, 1]."""
    s = _minimum(_maximum(signal, 0.0), 1.0)
    return gov.idle_speed + s * (gov.rated_speed - gov.idle_speed)


@numba.njit(cache=True, error_model="numpy")
def prime_mover_step(dt, st, k, signal, n_engine, p):
    """Kernel of ``client_plant.prime_mover.step`` for one side: advances st[k:k+6] in place.

    Returns the outputs at the start of the step as floats (flags 0.0 / 1.0): torque QE (N m),
    power (W), fuel burnt (-), fuel_flow (kg/s), at_torque_limit, overspeed_cutoff, tripped.
    """
    integrator = st[k + PM_INTEGRATOR]
    fuel = st[k + PM_FUEL]
    boost = st[k + PM_BOOST]
    x = st[k + PM_GAS_GENERATOR_SPEED]
    gov = p.governor
    n = n_engine
    is_gt = p.is_gas_turbine > 0.5
    if is_gt:
        torque, burnt, flow, u_lo, u_hi, lead, steady, c_lo, c_hi, tau = _gt_kind(
            fuel, x, n, p.gas_turbine, gov.fuel_max
        )
    else:
        torque, burnt, flow, u_lo, u_hi, lead, steady, c_lo, c_hi, tau = _diesel_kind(
            fuel, boost, n, p.diesel, gov.fuel_max
        )
    n_set = _speed_setpoint(signal, gov)
    error = (n_set - n) / gov.rated_speed
    demand = gov.kp * error + integrator
    nu = n / gov.rated_speed
    cut = nu > gov.cutoff_speed or (st[k + PM_CUTOFF] > 0.5 and nu > gov.release_speed)
    trip = st[k + PM_TRIPPED] > 0.5 or nu > gov.trip_speed
    governed = _maximum(_minimum(demand, u_hi), u_lo)
    # GT fuel control phi = u + K_f (u - phi_ss(N_gg)); K_f = phi_ss = 0 make it the identity for a diesel.
    led = governed + lead * (governed - steady)
    controlled = _maximum(_minimum(led, c_hi), c_lo)
    # Back-calculation from the fuel actually commanded, referred back through the fuel control.
    tracked = (controlled + lead * steady) / (1.0 + lead)
    if trip:
        command = 0.0
        applied = 0.0
    elif cut:
        command = c_lo
        applied = u_lo
    else:
        command = controlled
        applied = tracked
    st[k + PM_INTEGRATOR] = integrator + dt * gov.ki * (error + (applied - demand) / gov.kp)
    if is_gt:
        g = p.gas_turbine
        st[k + PM_FUEL] = _fixed_lag(fuel, command, tau, dt, p.valve_decay, p)
        if trip:  # flame out: the GG coasts down
            st[k + PM_GAS_GENERATOR_SPEED] = _fixed_lag(x, 0.0, g.gg_rundown_time_constant, dt, p.gg_rundown_decay, p)
        else:
            target = _gt_fuel_steady_ngg(fuel, g)
            st[k + PM_GAS_GENERATOR_SPEED] = _fixed_lag(x, target, g.gg_time_constant, dt, p.gg_decay, p)
    else:
        st[k + PM_FUEL] = _lag(fuel, command, tau, dt)  # tau moves with the speed (combustion delay)
        st[k + PM_BOOST] = _fixed_lag(boost, burnt, p.diesel.boost_time_constant, dt, p.boost_decay, p)
    st[k + PM_CUTOFF] = 1.0 if cut else 0.0
    st[k + PM_TRIPPED] = 1.0 if trip else 0.0
    limited = (demand > u_hi or led > c_hi) and not cut and not trip
    return (
        torque,
        torque * _REV * n,
        burnt,
        flow,
        1.0 if limited else 0.0,
        1.0 if cut else 0.0,
        1.0 if trip else 0.0,
    )
