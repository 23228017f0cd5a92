"""The twin-screw CPP ship as one pure, fixed-step model: one ship per step, a batch a loop over ships.

One step of the plant (dt, default 10 ms) couples, per shaftline, prime mover with governor,
gearbox and shaft (eq. 10), the four-quadrant propeller and the pitch mechanism (reduced
eqs. 11-12), and for the ship the 3-DOF motion (eq. 9) with hull and rudders:

    Va      = advance_speeds(nu)                      wake, drift and yaw at each propeller
    T, Q    = propeller(n, Va, P/D)                   quasi-steady open water, four quadrants
    QE      = prime_mover_step(S, i n)                governor, fuel actuator, engine map
    n'      = (i eta QE - Q + Qf) / (2 pi Ip)          paper eq. 10
    P/D'    = pitch_mechanism(u_pitch, n, T)           pump-limited, load-slowed
    nu', eta' = ship_motion.rhs(nu, eta, T, delta)     paper eq. 9, 3 DOF

Integration is explicit (forward Euler for shaft and ship, exact lags inside the prime mover):
the fastest mode left is the governor and shaft loop, of time constant about 0.5-1 s, 50-100
times the step; the stiff hydraulics of eqs. 11-12 were removed analytically by the reduction
in `client_plant.pitch_mechanism`, so no sub-stepping is needed. The same inputs give the same
outputs to the bit. Outputs belong to the start of the step, as a sampled instrument reads them.

Written once (``runtime.jit.kernel``): ``plant_step`` over one ship's NamedTuples, compiled or
run as written. ``Plant`` is the thin class of a batch: one state and one parameter set per
ship in ``runtime.jit.ship_list``s, stepped in place by one compiled call (``plants_step``),
inputs and outputs as arrays per ship (B,), per side (B, 2) and per motion axis (B, 3).

Rows, for the compiled drivers and the recording: outputs ``OUT_SIZE`` floats, each
``PlantOutputs`` field in order (2 slots a per-side field, 3 for nu and eta, 1 for the time,
flags 0.0/1.0); measurements ``MEAS_SIZE`` floats, shaft speed, pitch, engine torque, shaft
torque and engine speed, 2 slots each.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from client_plant import prime_mover as pm
from client_plant import ship_motion
from client_plant.config import PlantConfig
from client_plant.hull import HullParams, hull_params, resistance
from client_plant.pitch_mechanism import PitchMechanismParams, pitch_mechanism_params, step_pitch_at
from client_plant.propeller import PropellerParams, pitch_angle, propeller_params, thrust_torque, thrust_torque_at
from client_plant.rudder import RudderParams, rudder_params
from client_plant.shaftline import ShaftlineParams, friction_torque, shaft_torques, shaftline_params
from runtime.jit import borrowing_kernel, inline_kernel, kernel, list_get, ship_list
from runtime.scalar import clip

__all__ = [
    "KERNEL_MODULES",
    "Loads",
    "MEAS_SIZE",
    "OUTPUT_SIZES",
    "OUT_SIZE",
    "Plant",
    "PlantInputs",
    "PlantOutputs",
    "PlantParams",
    "PlantState",
    "initial_state",
    "commands_of",
    "measure_loaded",
    "measure_row",
    "output_field",
    "output_name",
    "output_offset",
    "outputs_of",
    "plant_params",
    "plant_step",
    "plant_step_loaded",
    "plant_steps",
    "plants_step",
    "propeller_loads",
    "straight_running_balance",
    "write_outputs",
]

SIDES = ("port", "stbd")

KERNEL_MODULES = (
    "runtime.scalar",
    "client_plant.governor",
    "client_plant.diesel",
    "client_plant.gas_turbine",
    "client_plant.prime_mover",
    "client_plant.hull",
    "client_plant.rudder",
    "client_plant.ship_motion",
    "client_plant.propeller",
    "client_plant.pitch_mechanism",
    "client_plant.shaftline",
    "client_plant.plant",
)
"""The modules of the plant's numba-cached code, callee first (``runtime.kernel_cache``)."""

Pair = tuple[float, float]  # (port, starboard)
Triple = tuple[float, float, float]


class PlantParams(NamedTuple):
    """Parameters of one ship (``plant_params`` makes them from its config)."""

    hull: HullParams
    rudder: RudderParams
    propeller: PropellerParams
    shaftline: ShaftlineParams
    pitch: PitchMechanismParams
    prime_mover: pm.PrimeMoverParams
    inertia: float  # Ip: all rotating masses referred to the propeller shaft (kg m2)
    rudder_max: float  # rudder stop (rad)
    rudder_rate: float  # steering gear rate (rad/s)
    step: float  # fixed plant step (s)


class PlantState(NamedTuple):
    """State of one ship: motion, and per side (port, starboard) shaft speed, pitch, rudder, engine."""

    nu: Triple  # (u, v, r) body velocities (m/s, m/s, rad/s)
    eta: Triple  # (x, y, psi) earth-fixed position and heading (m, m, rad)
    n: Pair  # shaft speed (rev/s)
    pitch_ratio: Pair  # P/D at 0.7R (-)
    rudder: Pair  # rudder angle delta (rad), positive turns the ship to starboard
    engine: tuple[pm.PrimeMoverState, pm.PrimeMoverState]
    time: float  # simulated time (s)


class PlantInputs(NamedTuple):
    """Commands of one step: the automation's per side, the helm's per ship (floats in a step; arrays (B, 2), (B,) for a batch)."""

    engine_signal: Any  # S, governor setpoint in [0, 1], (port, stbd)
    pitch_command: Any  # u_pitch, pitch valve command in [-1, 1], (port, stbd)
    rudder_order: Any  # helm order (rad)


class PlantOutputs(NamedTuple):
    """Field I/O and internal signals at the start of a step; per side (port, stbd) unless noted.

    In a step, pairs and triples of floats (flags 0.0/1.0); for a batch (``outputs_of``),
    arrays (..., B, 2), (..., B, 3) and (..., B), the flags bool.
    """

    shaft_speed: Any  # n (rev/s)
    pitch_ratio: Any  # P/D (-)
    engine_speed: Any  # (rev/s at the engine)
    engine_torque: Any  # QE (N m at the engine)
    shaft_torque: Any  # QS, torsionmeter (N m)
    propeller_torque: Any  # Q absorbed (N m)
    thrust: Any  # T (N)
    advance_speed: Any  # Va (m/s)
    engine_power: Any  # brake power (W)
    fuel_rack: Any  # fuel actuator position (-)
    governor_limit: Any  # flag: the governor's torque or smoke limiter clips the fuel
    overspeed_cutoff: Any  # flag
    tripped: Any  # flag
    rudder_angle: Any  # delta (rad)
    nu: Any  # (u, v, r)
    eta: Any  # (x, y, psi)
    time: Any  # (s)


OUTPUT_SIZES: dict[str, int] = {name: 2 for name in PlantOutputs._fields} | {"nu": 3, "eta": 3, "time": 1}
"""Slots of each output field in a row."""
_FIRST = dict(zip(PlantOutputs._fields, np.cumsum([0] + [OUTPUT_SIZES[f] for f in PlantOutputs._fields[:-1]]).tolist()))
OUT_SIZE = sum(OUTPUT_SIZES.values())
MEAS_SIZE = 10
_FLAGS = ("governor_limit", "overspeed_cutoff", "tripped")


# ----------------------------------------------------------------------------- parameters


def plant_params(c: PlantConfig) -> PlantParams:
    """The parameters of one ship from its plant configuration."""
    gear = c.prime_mover.selected.gear_ratio
    shaft = shaftline_params(c.shaftline, gear)
    prime = pm.prime_mover_params(c.prime_mover)
    inertia = shaft.propeller_inertia + shaft.shaft_inertia + gear**2 * (shaft.engine_side_inertia + pm.rotating_inertia(prime))
    prop = c.propeller
    return PlantParams(
        hull=hull_params(c.hull),
        rudder=rudder_params(c.rudder),
        propeller=propeller_params(prop),
        shaftline=shaft,
        pitch=pitch_mechanism_params(c.pitch_mechanism, prop.blades, prop.diameter, prop.pitch_ratio_min, prop.pitch_ratio_max),
        prime_mover=prime,
        inertia=float(inertia),
        rudder_max=float(c.steering_gear.max_angle),
        rudder_rate=float(c.steering_gear.rate),
        step=float(c.step),
    )


# ------------------------------------------------------------------------------- the step


class Loads(NamedTuple):
    """What the propellers take from a state, shared by the measurement and the step: Va (m/s), theta (rad), T (N), Q (N m)."""

    va: Pair
    theta: Pair
    thrust: Pair
    torque: Pair


@inline_kernel
def propeller_loads(state: PlantState, p: PlantParams) -> Loads:
    """Advance speeds, blade angles, thrusts and absorbed torques of both propellers at ``state``."""
    u, v, r = state.nu
    va_port, va_stbd = ship_motion.advance_speeds(u, v, r, p.hull)
    theta_port, theta_stbd = pitch_angle(state.pitch_ratio[0]), pitch_angle(state.pitch_ratio[1])
    t_port, q_port = thrust_torque_at(state.n[0], va_port, theta_port, p.propeller, p.hull.water_density)
    t_stbd, q_stbd = thrust_torque_at(state.n[1], va_stbd, theta_stbd, p.propeller, p.hull.water_density)
    return Loads((va_port, va_stbd), (theta_port, theta_stbd), (t_port, t_stbd), (q_port, q_stbd))


class _Side(NamedTuple):
    """One shaftline's share of a step: its new engine state, rates and outputs at the step's start."""

    engine: pm.PrimeMoverState
    n_dot: float  # (rev/s2)
    pitch_ratio: float  # P/D at the end of the step
    engine_speed: float  # (rev/s)
    engine_out: pm.PrimeMoverOutputs  # QE (N m), power (W) and the governor's flags
    shaft_torque: float  # QS (N m)


@inline_kernel
def _side_step(
    dt: float, i: int, state: PlantState, inputs: PlantInputs, loads: Loads, prime_mover: pm.PrimeMoverParams,
    shaftline: ShaftlineParams, inertia: float, pitch_params: PitchMechanismParams,
) -> _Side:  # fmt: skip
    """Prime mover, shaft and pitch of side ``i`` over the step (the parameters each takes, not the whole ship's)."""
    n = state.n[i]
    n_engine = shaftline.gear_ratio * n
    new_engine, eo = pm.prime_mover_step(dt, state.engine[i], inputs.engine_signal[i], n_engine, prime_mover)
    shaft = shaft_torques(eo.torque, loads.torque[i], n, inertia, shaftline)
    pitch = step_pitch_at(dt, loads.theta[i], inputs.pitch_command[i], n, loads.thrust[i], pitch_params)
    return _Side(new_engine, shaft.n_dot, pitch, n_engine, eo, shaft.shaft)


@inline_kernel
def _steer(dt: float, delta: float, order: float, rudder_max: float, rudder_rate: float) -> float:
    """The rudder angle (rad) at the end of the step, following the helm order at the gear's rate (rad/s), within its stops (rad)."""
    target = clip(order, -rudder_max, rudder_max)
    return delta + clip(target - delta, -rudder_rate * dt, rudder_rate * dt)


@inline_kernel
def plant_step_loaded(
    dt: float, state: PlantState, inputs: PlantInputs, p: PlantParams, loads: Loads
) -> tuple[PlantState, PlantOutputs]:
    """``plant_step`` with the propeller loads of ``state`` given (``propeller_loads`` of the same state)."""
    port = _side_step(dt, 0, state, inputs, loads, p.prime_mover, p.shaftline, p.inertia, p.pitch)
    stbd = _side_step(dt, 1, state, inputs, loads, p.prime_mover, p.shaftline, p.inertia, p.pitch)
    u, v, r = state.nu
    x, y, psi = state.eta
    du, dv, dr, dx, dy, dpsi = ship_motion.rhs_at(
        u, v, r, psi, loads.va[0], loads.va[1], loads.thrust[0], loads.thrust[1], state.rudder[0], state.rudder[1],
        p.hull, p.rudder,
    )
    new = PlantState(
        (u + dt * du, v + dt * dv, r + dt * dr),
        (x + dt * dx, y + dt * dy, psi + dt * dpsi),
        (state.n[0] + dt * port.n_dot, state.n[1] + dt * stbd.n_dot),
        (port.pitch_ratio, stbd.pitch_ratio),
        (_steer(dt, state.rudder[0], inputs.rudder_order, p.rudder_max, p.rudder_rate),
         _steer(dt, state.rudder[1], inputs.rudder_order, p.rudder_max, p.rudder_rate)),  # fmt: skip
        (port.engine, stbd.engine),
        state.time + dt,
    )
    pe, se = port.engine_out, stbd.engine_out
    out = PlantOutputs(
        state.n, state.pitch_ratio, (port.engine_speed, stbd.engine_speed), (pe.torque, se.torque),
        (port.shaft_torque, stbd.shaft_torque), loads.torque, loads.thrust, loads.va, (pe.power, se.power),
        (state.engine[0].fuel, state.engine[1].fuel), (pe.at_torque_limit, se.at_torque_limit),
        (pe.overspeed_cutoff, se.overspeed_cutoff), (pe.tripped, se.tripped), state.rudder, state.nu, state.eta,
        state.time,
    )  # fmt: skip
    return new, out


@inline_kernel
def plant_step(dt: float, state: PlantState, inputs: PlantInputs, p: PlantParams) -> tuple[PlantState, PlantOutputs]:
    """Advance one ship by one fixed step ``dt`` (s); the new state and the outputs measured at the step's start."""
    return plant_step_loaded(dt, state, inputs, p, propeller_loads(state, p))


@inline_kernel
def measure_row(state: PlantState, p: PlantParams, meas: np.ndarray) -> Loads:
    """What the automation reads at ``state`` into ``meas`` (MEAS_SIZE): n, P/D, QE, QS, engine speed, 2 slots each.

    The same numbers ``plant_step`` reports as the outputs at the start of a step (they do not
    depend on that step's commands), so a controller can sample the plant before choosing the
    commands it holds over its cycle. Returns the propeller loads it took, for
    ``plant_step_loaded`` of the same state.
    """
    loads = propeller_loads(state, p)
    measure_loaded(state, p, loads, meas)
    return loads


@inline_kernel
def measure_loaded(state: PlantState, p: PlantParams, loads: Loads, meas: np.ndarray) -> None:
    """``measure_row`` with the propeller loads of ``state`` given (``propeller_loads`` of the same state)."""
    for i in range(2):
        n = state.n[i]
        n_engine = p.shaftline.gear_ratio * n
        qe = pm.brake_torque(state.engine[i], n_engine, p.prime_mover)
        meas[i] = n
        meas[2 + i] = state.pitch_ratio[i]
        meas[4 + i] = qe
        meas[6 + i] = shaft_torques(qe, loads.torque[i], n, p.inertia, p.shaftline).shaft
        meas[8 + i] = n_engine


# ------------------------------------------------------------------------------- rows


@inline_kernel
def _put(row: np.ndarray, k: int, values: Any) -> int:
    """``values`` (a tuple of floats) into ``row`` from slot ``k``; the next free slot."""
    for j in range(len(values)):
        row[k + j] = values[j]
    return k + len(values)


@inline_kernel
def write_outputs(out: PlantOutputs, row: np.ndarray) -> None:
    """A step's outputs into an output row (OUT_SIZE), in ``PlantOutputs`` field order."""
    k = 0
    for pair in out[:-3]:  # the per-side fields, all but nu, eta and time
        k = _put(row, k, pair)
    k = _put(row, k, out.nu)
    k = _put(row, k, out.eta)
    row[k] = out.time


@inline_kernel
def _inputs(commands: np.ndarray) -> PlantInputs:
    """A command row (5: S port, S stbd, u port, u stbd, helm order (rad)) as the step's inputs."""
    return PlantInputs((commands[0], commands[1]), (commands[2], commands[3]), commands[4])


@borrowing_kernel
def plant_steps(dt: float, state: PlantState, inputs: PlantInputs, p: PlantParams, loads: Loads, rows: np.ndarray) -> PlantState:
    """``rows.shape[0]`` steps of one ship with ``inputs`` held, the first from the ``loads`` of ``state``; step j's outputs in ``rows[j]``.

    The one compiled body of the plant's step (a call, not inlined into each caller): the
    controller cycle's steps of the offline driver and the real-time plant's single step.
    """
    for j in range(rows.shape[0]):
        if j > 0:
            loads = propeller_loads(state, p)
        state, out = plant_step_loaded(dt, state, inputs, p, loads)
        write_outputs(out, rows[j])
    return state


@kernel
def plants_step(dt: float, states: Any, commands: np.ndarray, params: Any, rows: np.ndarray) -> None:
    """One step of every ship of a batch: ``states[b]`` advanced in place, its outputs in ``rows[b]``."""
    for b in range(len(states)):
        state, p = states[b], params[b]
        states[b] = plant_steps(dt, state, _inputs(commands[b]), p, propeller_loads(state, p), rows[b : b + 1])


def output_offset(name: str) -> int:
    """The first slot of output field ``name`` in an output row."""
    return int(_FIRST[name])


def output_name(slot: int) -> str:
    """The output signal in slot ``slot`` of an output row, named: ``shaft_speed (port)``, ``nu[2]``, ``time``."""
    for name, first in _FIRST.items():
        size = OUTPUT_SIZES[name]
        if first <= slot < first + size:
            if size == 1:
                return name
            return f"{name} ({SIDES[slot - first]})" if size == 2 else f"{name}[{slot - first}]"
    raise IndexError(f"an output row has {OUT_SIZE} slots, not {slot + 1}")


def output_field(rows: np.ndarray, name: str, copy: bool = True) -> np.ndarray:
    """One ``PlantOutputs`` field of output rows (..., OUT_SIZE): (..., 2), (..., 3) or (...), flags bool.

    Raises:
        KeyError: ``name`` is not a ``PlantOutputs`` field.
    """
    first, size = _FIRST[name], OUTPUT_SIZES[name]
    block = rows[..., first] if size == 1 else rows[..., first : first + size]
    if name in _FLAGS:
        return block > 0.5
    return block.copy() if copy else block


def outputs_of(rows: np.ndarray, copy: bool = True) -> PlantOutputs:
    """Output rows (..., OUT_SIZE) as ``PlantOutputs`` of arrays: copies, or views of ``rows``."""
    rows = np.asarray(rows, dtype=np.float64)
    return PlantOutputs(*(output_field(rows, name, copy) for name in PlantOutputs._fields))


def commands_of(inputs: PlantInputs, batch: int, out: np.ndarray | None = None) -> np.ndarray:
    """Batch inputs (engine signal and pitch command (B, 2), helm (B,), or broadcastable) as command rows (B, 5)."""
    rows = np.empty((batch, 5)) if out is None else out
    rows[:, 0:2] = inputs.engine_signal
    rows[:, 2:4] = inputs.pitch_command
    rows[:, 4] = np.broadcast_to(np.asarray(inputs.rudder_order, dtype=np.float64).reshape(-1), (batch,))
    return rows


# --------------------------------------------------------------------- steady states


@kernel
def _surplus(u: float, n: Pair, pitch_ratio: Pair, p: PlantParams) -> float:
    """Net surge force (N) in straight running at speed u (m/s), shaft speeds n (rev/s) and pitch P/D."""
    va_port, va_stbd = ship_motion.advance_speeds(u, 0.0, 0.0, p.hull)
    t_port, _ = thrust_torque(n[0], va_port, pitch_ratio[0], p.propeller, p.hull.water_density)
    t_stbd, _ = thrust_torque(n[1], va_stbd, pitch_ratio[1], p.propeller, p.hull.water_density)
    return ship_motion.propeller_forces(t_port, t_stbd, p.hull)[0] - resistance(u, p.hull)


@kernel
def straight_running_balance(n: Pair, pitch_ratio: Pair, p: PlantParams) -> float:
    """Ship speed u (m/s) where (1 - t) sum T = R(u) in straight running at shaft speeds n (rev/s) and pitch P/D.

    Solved by 60 bisections on [-12, 20] m/s, where the net surge force changes sign once for
    any propeller setting of this model (thrust falls and resistance rises with u).
    """
    lo, hi = -12.0, 20.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _surplus(mid, n, pitch_ratio, p) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@kernel
def initial_state(p: PlantParams, n: float, pitch_ratio: float, u: float) -> PlantState:
    """A state in steady straight running at shaft speed n (rev/s) and pitch P/D on both sides.

    With u NaN the ship speed is that of the thrust-resistance balance; the engine is set to the
    steady state that holds n against the propeller and friction torque.
    """
    pair_n, pair_phi = (n, n), (pitch_ratio, pitch_ratio)
    speed = straight_running_balance(pair_n, pair_phi, p) if math.isnan(u) else u
    stopped = pm.stopped_state(p.prime_mover)
    probe = PlantState((speed, 0.0, 0.0), (0.0, 0.0, 0.0), pair_n, pair_phi, (0.0, 0.0), (stopped, stopped), 0.0)
    q_prop = propeller_loads(probe, p).torque[0]
    sh = p.shaftline
    load = (q_prop - friction_torque(n, sh)) / (sh.gear_ratio * sh.gear_efficiency)
    engine = pm.initial_state(p.prime_mover, sh.gear_ratio * n, load)
    return PlantState(probe.nu, probe.eta, pair_n, pair_phi, probe.rudder, (engine, engine), 0.0)


# ------------------------------------------------------------------------ the batch


class Plant:
    """B ships stepped together: inputs and outputs as arrays, each ship's state and parameters in ship lists."""

    def __init__(self, params: Sequence[PlantParams], states: Sequence[PlantState]) -> None:
        """Ships of ``params`` starting from ``states`` (one each).

        Raises:
            ValueError: no ship, a state per ship missing, or ships of different plant steps.
        """
        steps = {p.step for p in params}
        if len(steps) != 1:
            raise ValueError(f"all variants of a batch must share one plant step, got {sorted(steps) or 'no ship'}")
        if len(states) != len(params):
            raise ValueError(f"{len(params)} ships but {len(states)} states")
        self.batch = len(params)
        self.step_size = steps.pop()
        self._params = ship_list(params)
        self._states = ship_list(states)
        self._commands = np.zeros((self.batch, 5))
        self._rows = np.zeros((self.batch, OUT_SIZE))
        self._meas = np.zeros((self.batch, MEAS_SIZE))

    @property
    def states(self) -> tuple[PlantState, ...]:
        """Each ship's state now."""
        return tuple(list_get(self._states, b) for b in range(self.batch))

    @property
    def kernel_data(self) -> tuple[Any, Any]:
        """The ship lists (states, parameters) that a compiled driver steps in place."""
        return self._states, self._params

    def step(self, inputs: PlantInputs) -> PlantOutputs:
        """Advance every ship by one plant step; the outputs at its start, as arrays."""
        plants_step(self.step_size, self._states, commands_of(inputs, self.batch, self._commands), self._params, self._rows)
        return outputs_of(self._rows)

    def measure(self) -> np.ndarray:
        """What the automation reads now, measurement rows (B, MEAS_SIZE): n, P/D, QE, QS, engine speed, 2 slots each."""
        _measure_all(self._states, self._params, self._meas)
        return self._meas.copy()


@kernel
def _measure_all(states: Any, params: Any, meas: np.ndarray) -> None:
    """``measure_row`` of every ship."""
    for b in range(len(states)):
        measure_row(states[b], params[b], meas[b])
