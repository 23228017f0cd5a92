"""Compiled kernel of the whole plant step (``client_plant.plant.step``) and of ``offline.coupling.measure``.

Scalar code over ONE ship, for the offline driver that loops over the batch itself (numba
``prange``); the numpy models stay the readable reference and are not changed. Each kernel
mirrors one reference function with the same operations in the same order (same products'
association, the section table's node/frac/modulo arithmetic, numpy's pairwise summation of the
20 cross-flow strips, numpy's complex product with its fused multiply-adds), so results agree to
the bit but for libm ulps: numpy's SIMD exp, tanh, tan, arctan, arctan2 and arcsin differ from
libm's in the last bit for a few % of arguments. Over a 60 s crash stop (6000 steps) those ulps
stay below 1e-14 of each signal's scale (tests/client_plant/test_kernel_plant.py).

Parameters: ``pack_params(PlantParams)`` gives one record per ship, dtype ``plant_dtype()``,
with nested records ``hull``, ``rudder``, ``propeller``, ``shaftline``, ``pitch`` and
``prime_mover`` (``client_plant._kernel_prime_mover``), and the plant's own ``inertia``, ``rho``,
``rudder_max``, ``rudder_rate``, ``step``. Field names are the reference dataclasses'; a (B, 1)
field is one scalar per ship, a table a sub-array. The propeller's shared ``section_tables``
(K, N + 1) with its ``table_index`` becomes the ship's own row ``section_table`` (c16, N + 1).

State row (float64, ``STATE_SIZE``), per-side fields [port, stbd]::

    x[S_NU:S_NU+3]          nu = (u, v, r) (m/s, m/s, rad/s)
    x[S_ETA:S_ETA+3]        eta = (x, y, psi) (m, m, rad)
    x[S_N:S_N+2]            n, shaft speed (rev/s)
    x[S_PITCH_RATIO:+2]     P/D at 0.7R (-)
    x[S_RUDDER:+2]          delta (rad)
    x[S_ENGINE:+12]         prime-mover state, side-major: port's PM_STATE_SIZE slots, then stbd's
    x[S_TIME]               simulated time (s)

Output row (float64, ``OUT_SIZE``): every ``PlantOutputs`` field in its declared order (``O_*``),
per-side 2 slots, nu and eta 3, time 1, the flags 0.0 / 1.0. Measurement row (``MEAS_SIZE``):
``M_SHAFT_SPEED, M_PITCH, M_ENGINE_TORQUE, M_SHAFT_TORQUE, M_ENGINE_SPEED``, 2 slots each.

Kernels (``@njit``; ``p`` a plant record, sub-models take their sub-record, side 0 port, 1 stbd)::

    plant_step(dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port,
               pitch_command_stbd, rudder_order, p, out)
    plant_measure(x, p, meas)
    thrust_torque(n, va, pitch_ratio, prop, rho) -> (T, Q)
    open_water(beta, pitch_ratio, prop) -> (CT*, CQ*);  section(alpha, prop) -> (CL, CD)
    resistance(u, hull) -> R;  propeller_wake_fraction(u, v, r, hull) -> w_P
    hull_forces(u, v, r, hull) -> (X_H, Y_H, N_H)
    advance_speeds(u, v, r, hull) -> (Va_port, Va_stbd)
    propeller_forces(T_port, T_stbd, hull) -> (X_P, Y_P, N_P)
    normal_force_coefficient(alpha, rudder) -> C_N
    rudder_inflow(va, thrust, v, r, rudder, rho, diameter) -> (u_R, v_R)
    rudder_forces(delta, u_R, v_R, side, rudder, rho) -> (X_R, Y_R, N_R, F_N, alpha_R)
    rhs(u, v, r, psi, T_port, T_stbd, delta_port, delta_stbd, hull, rudder)
        -> (u', v', r', x', y', psi')
    pitch_rate(u, theta, n, thrust, pitch) -> (theta', p_load, stalled)
    step_pitch(dt, pitch_ratio, u, n, thrust, pitch) -> P/D at the end of the step
    gear_torque(QE, n, sh);  friction_torque(n, sh) -> Qf
    shaft_torques(QE, Q, n, Ip, sh) -> (gear, Qf, QS, n')
    steer(dt, delta, order, rudder_max, rudder_rate) -> delta at the end of the step
"""

from __future__ import annotations

import math
from dataclasses import fields

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from client_plant import hull as _hull
from client_plant import plant as P
from client_plant import propeller as _propeller
from client_plant._kernel_prime_mover import (
    PM_FUEL,
    PM_STATE_SIZE,
    _maximum,
    _minimum,
    brake_torque,
    pack_prime_mover,
    pack_prime_mover_state,
    prime_mover_dtype,
    prime_mover_step,
    unpack_prime_mover_state,
)
from client_plant.hull import HullParams
from client_plant.pitch_mechanism import PitchMechanismParams, pitch_angle_of
from client_plant.rudder import RudderParams
from client_plant.shaftline import ShaftlineParams

__all__ = [
    "KERNEL_MODULES",
    "MEAS_SIZE",
    "M_ENGINE_SPEED",
    "M_ENGINE_TORQUE",
    "M_PITCH",
    "M_SHAFT_SPEED",
    "M_SHAFT_TORQUE",
    "OUT_SIZE",
    "O_ADVANCE_SPEED",
    "O_ENGINE_POWER",
    "O_ENGINE_SPEED",
    "O_ENGINE_TORQUE",
    "O_ETA",
    "O_FUEL_RACK",
    "O_GOVERNOR_LIMIT",
    "O_NU",
    "O_OVERSPEED_CUTOFF",
    "O_PITCH_RATIO",
    "O_PROPELLER_TORQUE",
    "O_RUDDER_ANGLE",
    "O_SHAFT_SPEED",
    "O_SHAFT_TORQUE",
    "O_THRUST",
    "O_TIME",
    "O_TRIPPED",
    "STATE_SIZE",
    "S_ENGINE",
    "S_ETA",
    "S_N",
    "S_NU",
    "S_PITCH_RATIO",
    "S_RUDDER",
    "S_TIME",
    "advance_speeds",
    "friction_torque",
    "gear_torque",
    "hull_forces",
    "normal_force_coefficient",
    "open_water",
    "output_field",
    "pack_params",
    "pack_state",
    "pitch_rate",
    "plant_dtype",
    "plant_measure",
    "plant_measure_loads",
    "plant_step",
    "plant_step_of",
    "plant_step_loaded",
    "propeller_forces",
    "propeller_wake_fraction",
    "resistance",
    "rhs",
    "rhs_at",
    "rudder_forces",
    "rudder_inflow",
    "section",
    "shaft_torques",
    "steer",
    "step_pitch",
    "step_pitch_at",
    "thrust_torque",
    "thrust_torque_at",
    "unpack_outputs",
    "unpack_state",
]  # fmt: skip

# ----------------------------------------------------------------------------------------------
# Layouts
# ----------------------------------------------------------------------------------------------

S_NU = 0  # nu = (u, v, r) (m/s, m/s, rad/s), 3 slots
S_ETA = 3  # eta = (x, y, psi) (m, m, rad), 3 slots
S_N = 6  # n, shaft speed (rev/s), 2 sides
S_PITCH_RATIO = 8  # P/D at 0.7R (-), 2 sides
S_RUDDER = 10  # delta (rad), 2 sides
S_ENGINE = 12  # prime-mover state, 2 x PM_STATE_SIZE, side-major
S_TIME = S_ENGINE + 2 * PM_STATE_SIZE  # simulated time (s)
STATE_SIZE = S_TIME + 1

O_SHAFT_SPEED = 0  # n (rev/s)
O_PITCH_RATIO = 2  # P/D (-)
O_ENGINE_SPEED = 4  # rev/s at the engine
O_ENGINE_TORQUE = 6  # QE (N m at the engine)
O_SHAFT_TORQUE = 8  # QS, torsionmeter (N m)
O_PROPELLER_TORQUE = 10  # Q absorbed (N m)
O_THRUST = 12  # T (N)
O_ADVANCE_SPEED = 14  # Va (m/s)
O_ENGINE_POWER = 16  # brake power (W)
O_FUEL_RACK = 18  # fuel actuator position (-)
O_GOVERNOR_LIMIT = 20  # flag 0.0 / 1.0
O_OVERSPEED_CUTOFF = 22  # flag 0.0 / 1.0
O_TRIPPED = 24  # flag 0.0 / 1.0
O_RUDDER_ANGLE = 26  # delta (rad)
O_NU = 28  # (u, v, r), 3 slots
O_ETA = 31  # (x, y, psi), 3 slots
O_TIME = 34  # (s)
OUT_SIZE = 35

M_SHAFT_SPEED = 0  # n (rev/s)
M_PITCH = 2  # P/D (-)
M_ENGINE_TORQUE = 4  # QE (N m at the engine)
M_SHAFT_TORQUE = 6  # QS (N m)
M_ENGINE_SPEED = 8  # rev/s at the engine
MEAS_SIZE = 10

# PlantOutputs fields in declared order: (name, first slot, slots); the three flags are bool.
_OUTPUT_LAYOUT = (
    ("shaft_speed", O_SHAFT_SPEED, 2), ("pitch_ratio", O_PITCH_RATIO, 2),
    ("engine_speed", O_ENGINE_SPEED, 2), ("engine_torque", O_ENGINE_TORQUE, 2),
    ("shaft_torque", O_SHAFT_TORQUE, 2), ("propeller_torque", O_PROPELLER_TORQUE, 2),
    ("thrust", O_THRUST, 2), ("advance_speed", O_ADVANCE_SPEED, 2),
    ("engine_power", O_ENGINE_POWER, 2), ("fuel_rack", O_FUEL_RACK, 2),
    ("governor_limit", O_GOVERNOR_LIMIT, 2), ("overspeed_cutoff", O_OVERSPEED_CUTOFF, 2),
    ("tripped", O_TRIPPED, 2), ("rudder_angle", O_RUDDER_ANGLE, 2),
    ("nu", O_NU, 3), ("eta", O_ETA, 3), ("time", O_TIME, 1),
)  # fmt: skip
_FLAGS = ("governor_limit", "overspeed_cutoff", "tripped")
_OUTPUT_SLOTS = {name: (first, size) for name, first, size in _OUTPUT_LAYOUT}

# The reference's constants, read from the reference modules so that a change there reaches here.
_LEVER = _propeller._LEVER  # 0.35: 0.7R over D, the lever of the tangential force
KERNEL_MODULES = ("client_plant._kernel_prime_mover", "client_plant.kernel", "client_plant._kernel_fields")
"""The modules of the plant's numba-cached code, callee first (``runtime.kernel_cache``)."""

_PITCH_SCALE = 0.7 * np.pi  # P/D = 0.7 pi tan(theta)
_HULL_SPEED_FLOOR = _hull._SPEED_FLOOR  # m/s, keeps r' = r L / U finite at rest
_RUDDER_SPEED_FLOOR = 1e-9  # m/s, client_plant.rudder._SPEED_FLOOR
_U_SMOOTH = 0.02  # client_plant.pitch_mechanism._U_SMOOTH
_FRICTION_SMOOTHING_REV_S = 0.01  # client_plant.shaftline._FRICTION_SMOOTHING_REV_S
_TWO_PI = 2.0 * np.pi

# ----------------------------------------------------------------------------------------------
# Parameter records
# ----------------------------------------------------------------------------------------------


def _float_record(cls: type, tables: dict[str, tuple] | None = None) -> np.dtype:
    """Record of a params dataclass: float64 per field, sub-arrays for the named tables."""
    tables = tables or {}
    return np.dtype([(f.name, np.float64, tables[f.name]) if f.name in tables else (f.name, np.float64) for f in fields(cls)])


def _propeller_record(section_nodes: int) -> np.dtype:
    """Record of ``PropellerParams`` for one ship: its own section table row instead of the shared ones."""
    scalars = [(f.name, np.float64) for f in fields(_propeller.PropellerParams) if f.name not in ("table_index", "section_tables", "alpha_step")]
    return np.dtype(scalars + [("table_index", np.int64), ("section_table", np.complex128, (section_nodes,)), ("alpha_step", np.float64)])


def plant_dtype(
    strips: int = _hull._CROSSFLOW_STRIPS,
    resistance_nodes: int = _hull._TABLE_POINTS,
    section_nodes: int = _propeller._ALPHA_NODES + 1,
) -> np.dtype:
    """Record dtype of one ship's ``client_plant.plant.PlantParams`` (tables of the sizes given)."""
    return np.dtype(
        [
            ("hull", _float_record(HullParams, {"strip_x": (strips,), "resistance_k": (resistance_nodes,)})),
            ("rudder", _float_record(RudderParams)),
            ("propeller", _propeller_record(section_nodes)),
            ("shaftline", _float_record(ShaftlineParams)),
            ("pitch", _float_record(PitchMechanismParams)),
            ("prime_mover", prime_mover_dtype()),
            ("inertia", np.float64),
            ("rho", np.float64),
            ("rudder_max", np.float64),
            ("rudder_rate", np.float64),
            ("step", np.float64),
            # theta at the hub's stops (rad), as the reference's step_pitch takes them each step:
            # constants of the ship, so taken once here, with numpy's arctan as there.
            ("pitch_angle_min", np.float64),
            ("pitch_angle_max", np.float64),
        ]
    )


def _fill(rec: np.ndarray, obj: object) -> None:
    """Copy the fields of a params dataclass into the records rec (B,): (B, 1) fields to one scalar a ship."""
    batch = rec.shape[0]
    for name in rec.dtype.names:
        sub = rec.dtype[name].shape
        rec[name] = np.broadcast_to(np.asarray(getattr(obj, name)).reshape((-1,) + sub), (batch,) + sub)


def pack_params(p: P.PlantParams) -> np.ndarray:
    """Records (B,) of ``client_plant.plant.PlantParams`` for the kernels."""
    batch = p.batch
    prop = p.propeller
    dtype = plant_dtype(p.hull.strip_x.shape[-1], p.hull.resistance_k.shape[-1], prop.section_tables.shape[-1])
    rec = np.zeros(batch, dtype=dtype)
    for name in ("hull", "rudder", "shaftline", "pitch"):
        _fill(rec[name], getattr(p, name))
    r = rec["propeller"]
    for name in r.dtype.names:
        if name == "section_table":
            r[name] = prop.section_tables[np.asarray(prop.table_index).reshape(batch)]
        else:
            r[name] = np.broadcast_to(np.asarray(getattr(prop, name)).reshape(-1), (batch,))
    rec["prime_mover"] = pack_prime_mover(p.prime_mover, p.step)
    for name in ("inertia", "rho", "rudder_max", "rudder_rate", "step"):
        rec[name] = np.broadcast_to(np.asarray(getattr(p, name), dtype=np.float64).reshape(-1), (batch,))
    rec["pitch_angle_min"] = np.broadcast_to(pitch_angle_of(np.asarray(p.pitch.pitch_ratio_min)).reshape(-1), (batch,))
    rec["pitch_angle_max"] = np.broadcast_to(pitch_angle_of(np.asarray(p.pitch.pitch_ratio_max)).reshape(-1), (batch,))
    return rec


# ----------------------------------------------------------------------------------------------
# State and output rows
# ----------------------------------------------------------------------------------------------


def pack_state(state: P.PlantState) -> np.ndarray:
    """State rows (B, STATE_SIZE) of a ``client_plant.plant.PlantState``."""
    batch = int(np.asarray(state.time).reshape(-1).shape[0])
    x = np.empty((batch, STATE_SIZE))
    x[:, S_NU : S_NU + 3] = state.nu
    x[:, S_ETA : S_ETA + 3] = state.eta
    x[:, S_N : S_N + 2] = state.n
    x[:, S_PITCH_RATIO : S_PITCH_RATIO + 2] = state.pitch_ratio
    x[:, S_RUDDER : S_RUDDER + 2] = state.rudder
    x[:, S_ENGINE:S_TIME] = pack_prime_mover_state(state.engine)
    x[:, S_TIME] = state.time
    return x


def unpack_state(x: np.ndarray) -> P.PlantState:
    """The ``client_plant.plant.PlantState`` of state rows (B, STATE_SIZE), exact."""
    x = np.asarray(x, dtype=np.float64)
    return P.PlantState(
        nu=x[:, S_NU : S_NU + 3].copy(),
        eta=x[:, S_ETA : S_ETA + 3].copy(),
        n=x[:, S_N : S_N + 2].copy(),
        pitch_ratio=x[:, S_PITCH_RATIO : S_PITCH_RATIO + 2].copy(),
        rudder=x[:, S_RUDDER : S_RUDDER + 2].copy(),
        engine=unpack_prime_mover_state(x[:, S_ENGINE:S_TIME]),
        time=x[:, S_TIME].copy(),
    )


def output_field(rows: np.ndarray, name: str, copy: bool = True) -> np.ndarray:
    """One ``PlantOutputs`` field of output rows (..., B, OUT_SIZE), as ``unpack_outputs`` gives it.

    With ``copy`` false a float field is a view into ``rows`` (the flags are always new arrays).

    Raises:
        KeyError: ``name`` is not a ``PlantOutputs`` field.
    """
    first, size = _OUTPUT_SLOTS[name]
    block = rows[..., first] if size == 1 else rows[..., first : first + size]
    if name in _FLAGS:
        return block > 0.5
    return block.copy() if copy else block


def unpack_outputs(rows: np.ndarray, copy: bool = True) -> P.PlantOutputs:
    """The ``client_plant.plant.PlantOutputs`` of output rows (..., B, OUT_SIZE): fields (..., B, 2|3) or (..., B).

    With ``copy`` false the float fields are views into ``rows``.
    """
    rows = np.asarray(rows, dtype=np.float64)
    return P.PlantOutputs(**{name: output_field(rows, name, copy) for name, _, _ in _OUTPUT_LAYOUT})


# ----------------------------------------------------------------------------------------------
# Shared scalar helpers: numpy's maximum / minimum (the prime mover's) / clip / sign (NaN
# propagates, as there)
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _clip(a, lo, hi):
    """``np.clip`` of a float: minimum(maximum(a, lo), hi)."""
    return _minimum(_maximum(a, lo), hi)


@numba.njit(cache=True, error_model="numpy")
def _sign(a):
    """``np.sign`` of a float: -1, 0 or 1 (NaN stays NaN)."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return a


@intrinsic
def _fma(typingctx, a, b, c):
    """a b + c rounded once (llvm.fma: the hardware instruction, or an exact software fallback)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, error_model="numpy")
def _complex_product(a, b, c, d):
    """(a + i b)(c + i d) as numpy's complex multiply: (ac - bd) + i (ad + bc).

    numpy's SIMD loop for complex128 (AVX-512 here) fuses one product of each part,
    re = fma(a, c, -(b d)), im = fma(a, d, b c); done the same way the results agree to the
    bit. On a CPU where numpy's loop does not fuse, the two differ by an ulp.
    """
    return _fma(a, c, -(b * d)), _fma(a, d, b * c)


@numba.njit(cache=True, error_model="numpy")
def _side_sign(side):
    """y_i / |y|: -1 port (side 0), +1 starboard (side 1)."""
    return -1.0 if side == 0 else 1.0


# ----------------------------------------------------------------------------------------------
# Propeller
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def section(alpha, prop):
    """Kernel of ``client_plant.propeller._section``: (CL, CD) (-) at attack angle alpha (rad)."""
    table = prop.section_table
    nodes = table.shape[0] - 1
    x = alpha / prop.alpha_step
    if math.isnan(x):  # a NaN angle has no node: NaN out, never a read outside the table
        return math.nan, math.nan
    node = np.floor(x)
    frac = x - node
    # node is integer-valued, so its modulo taken on integers (floor semantics, as numpy's on
    # floats) is exact and node 0 and node N (the same angle) agree; the float modulo is a slow call.
    j = int(node) % nodes
    lower = table[j]
    upper = table[j + 1]
    # numpy's real * complex is exact componentwise here (the zero imaginary part adds nothing).
    return lower.real + frac * (upper.real - lower.real), lower.imag + frac * (upper.imag - lower.imag)


@numba.njit(cache=True, error_model="numpy")
def open_water(beta, pitch_ratio, prop):
    """Kernel of ``client_plant.propeller.open_water``: (CT*, CQ*) (-) at beta (rad) and P/D."""
    cl, cd = section(math.atan(pitch_ratio / _PITCH_SCALE) - beta, prop)
    ct, cq = _complex_product(cl, cd, math.cos(beta), math.sin(beta))
    return ct, _LEVER * cq


@numba.njit(cache=True, error_model="numpy")
def thrust_torque(n, va, pitch_ratio, prop, rho):
    """Kernel of ``client_plant.propeller.thrust_torque``: (T (N), Q (N m)) at n (rev/s), Va (m/s), P/D."""
    return thrust_torque_at(n, va, math.atan(pitch_ratio / _PITCH_SCALE), prop, rho)


@numba.njit(cache=True, error_model="numpy")
def thrust_torque_at(n, va, theta, prop, rho):
    """``thrust_torque`` at the blade pitch angle theta = atan(P/D / 0.7 pi) (rad), which the pitch step shares."""
    v_t = _PITCH_SCALE * n * prop.diameter
    beta = math.atan2(va, v_t)  # atan2(0, 0) = 0: finite at rest, and Vr = 0 there
    cl, cd = section(theta - beta, prop)
    dynamic = 0.5 * rho * prop.disc_area * math.hypot(va, v_t)
    # T + i Q/(0.35 D) = dynamic (Vt + i Va)(CL + i CD), as numpy's complex product.
    thrust, torque = _complex_product(dynamic * v_t, dynamic * va, cl, cd)
    return thrust, _LEVER * prop.diameter * torque


# ----------------------------------------------------------------------------------------------
# Hull
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _strip(j, v, r, hull):
    """Cross-flow drag term |v + x r| (v + x r) dx of strip j, and its moment x times that."""
    x = hull.strip_x[j]
    local = v + x * r
    drag = local * abs(local) * hull.strip_width
    return drag, x * drag


@numba.njit(cache=True, error_model="numpy")
def _crossflow_sums(v, r, hull):
    """Sums over the strips of the drag terms and their moments, in numpy's pairwise order.

    numpy sums up to 128 terms with 8 interleaved accumulators joined as a tree, then the tail;
    the same order here makes the sums agree to the bit, and the terms are made on the fly so
    that nothing is allocated.
    """
    n = hull.strip_x.shape[0]
    if n < 8:
        d_sum, m_sum = 0.0, 0.0
        for j in range(n):
            d, m = _strip(j, v, r, hull)
            d_sum += d
            m_sum += m
        return d_sum, m_sum
    d0, m0 = _strip(0, v, r, hull)
    d1, m1 = _strip(1, v, r, hull)
    d2, m2 = _strip(2, v, r, hull)
    d3, m3 = _strip(3, v, r, hull)
    d4, m4 = _strip(4, v, r, hull)
    d5, m5 = _strip(5, v, r, hull)
    d6, m6 = _strip(6, v, r, hull)
    d7, m7 = _strip(7, v, r, hull)
    end = n - n % 8
    for i in range(8, end, 8):
        d, m = _strip(i, v, r, hull)
        d0 += d
        m0 += m
        d, m = _strip(i + 1, v, r, hull)
        d1 += d
        m1 += m
        d, m = _strip(i + 2, v, r, hull)
        d2 += d
        m2 += m
        d, m = _strip(i + 3, v, r, hull)
        d3 += d
        m3 += m
        d, m = _strip(i + 4, v, r, hull)
        d4 += d
        m4 += m
        d, m = _strip(i + 5, v, r, hull)
        d5 += d
        m5 += m
        d, m = _strip(i + 6, v, r, hull)
        d6 += d
        m6 += m
        d, m = _strip(i + 7, v, r, hull)
        d7 += d
        m7 += m
    d_sum = ((d0 + d1) + (d2 + d3)) + ((d4 + d5) + (d6 + d7))
    m_sum = ((m0 + m1) + (m2 + m3)) + ((m4 + m5) + (m6 + m7))
    for j in range(end, n):
        d, m = _strip(j, v, r, hull)
        d_sum += d
        m_sum += m
    return d_sum, m_sum


@numba.njit(cache=True, error_model="numpy")
def resistance(u, hull):
    """Kernel of ``client_plant.hull.resistance``: R (N) of one ship at surge speed u (m/s)."""
    speed = abs(u)
    table = hull.resistance_k
    last = table.shape[0] - 1
    s = _minimum(speed / hull.resistance_step, float(last))
    j = min(math.floor(s), last - 1)
    f = s - j
    k0 = table[j]
    k = k0 + f * (table[j + 1] - k0)
    factor = hull.astern_resistance_factor if u < 0.0 else 1.0
    return factor * k * u * speed


@numba.njit(cache=True, error_model="numpy")
def propeller_wake_fraction(u, v, r, hull):
    """Kernel of ``client_plant.hull.propeller_wake_fraction``: w_P (-) with the drift/yaw correction."""
    speed = _maximum(math.hypot(u, v), _HULL_SPEED_FLOOR)
    beta = math.atan2(-v, abs(u))
    beta_p = beta - hull.propeller_x * r / speed
    return hull.wake_fraction * math.exp(-4.0 * (beta_p * beta_p))


@numba.njit(cache=True, error_model="numpy")
def hull_forces(u, v, r, hull):
    """Kernel of ``client_plant.hull.hull_forces``: (X_H, Y_H, N_H) (N, N, N m) at nu = (u, v, r)."""
    speed = math.hypot(u, v)
    p = hull
    y_lin = p.y_v * speed * v + (p.y_r * speed - p.x_udot * u) * r
    n_lin = (p.n_v * speed - (p.y_vdot - p.x_udot) * u) * v + (p.n_r * speed - p.y_rdot * u) * r
    drag, moment = _crossflow_sums(v, r, p)
    y_cf = -p.crossflow_gain * drag
    n_cf = -p.crossflow_gain * moment
    return -resistance(u, p), y_lin + y_cf, n_lin + n_cf


# ----------------------------------------------------------------------------------------------
# Rudders
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def normal_force_coefficient(alpha, rudder):
    """Kernel of ``client_plant.rudder.normal_force_coefficient``: C_N (-) at attack angle alpha (rad)."""
    fade = _clip((abs(alpha) - rudder.stall_angle) / rudder.stall_width, 0.0, 1.0)
    attached = rudder.lift_slope * math.sin(alpha)
    return (1.0 - fade) * attached + fade * rudder.post_stall_normal_coefficient * _sign(alpha)


@numba.njit(cache=True, error_model="numpy")
def _signed_square(x):
    """x |x|: a square that keeps the direction of the flow."""
    return x * abs(x)


@numba.njit(cache=True, error_model="numpy")
def rudder_inflow(va, thrust, v, r, rudder, rho, diameter):
    """Kernel of ``client_plant.rudder.rudder_inflow`` for one side: (u_R, v_R) (m/s)."""
    ahead_thrust = _maximum(thrust, 0.0)
    loading = 8.0 * ahead_thrust / (rho * np.pi * (diameter * diameter))
    race = va + rudder.race_factor * (math.sqrt(va * va + loading) - abs(va))
    eta = _minimum(diameter / rudder.span, 1.0)
    mean_square = eta * _signed_square(race) + (1.0 - eta) * _signed_square(va)
    u_r = rudder.wake_ratio * _sign(mean_square) * math.sqrt(abs(mean_square))
    v_r = rudder.flow_straightening * (v + rudder.straightening_x * r)
    return u_r, v_r


@numba.njit(cache=True, error_model="numpy")
def rudder_forces(delta, u_r, v_r, side, rudder, rho):
    """Kernel of ``client_plant.rudder.rudder_forces`` for one side (0 port, 1 stbd): (X_R, Y_R, N_R, F_N, alpha_R)."""
    speed = math.hypot(u_r, v_r)
    sin_d, cos_d = math.sin(delta), math.cos(delta)
    normal_velocity = u_r * sin_d + v_r * cos_d
    alpha = math.asin(_clip(normal_velocity / _maximum(speed, _RUDDER_SPEED_FLOOR), -1.0, 1.0))
    dynamic = 0.5 * rho * rudder.area * (speed * speed)
    f_n = dynamic * normal_force_coefficient(alpha, rudder)
    x = -(1.0 - rudder.steering_resistance_deduction) * f_n * sin_d
    cos_term = f_n * cos_d
    y = -(1.0 + rudder.hull_force_factor) * cos_term
    side_y = rudder.y * _side_sign(side)
    n = -(rudder.x + rudder.hull_force_factor * rudder.hull_force_x) * cos_term - side_y * x
    return x, y, n, f_n, alpha


# ----------------------------------------------------------------------------------------------
# Ship motion
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def advance_speeds(u, v, r, hull):
    """Kernel of ``client_plant.ship_motion.advance_speeds``: (Va_port, Va_stbd) (m/s)."""
    wake = propeller_wake_fraction(u, v, r, hull)
    y_p = hull.propeller_y
    port = u - r * -y_p
    stbd = u - r * y_p
    va_port = port * (1.0 - wake) if port > 0.0 else port
    va_stbd = stbd * (1.0 - wake) if stbd > 0.0 else stbd
    return va_port, va_stbd


@numba.njit(cache=True, error_model="numpy")
def propeller_forces(t_port, t_stbd, hull):
    """Kernel of ``client_plant.ship_motion.propeller_forces``: (X_P, Y_P, N_P) (N, N, N m)."""
    share = 1.0 - hull.thrust_deduction
    e_port = share * t_port
    e_stbd = share * t_stbd
    y_p = hull.propeller_y
    return e_port + e_stbd, 0.0, -(-y_p * e_port + y_p * e_stbd)


@numba.njit(cache=True, error_model="numpy")
def _mass_terms(hull):
    """Kernel of ``client_plant.ship_motion._mass_terms``: m11, m22, m23, m33 of M = M_RB + M_A."""
    return (
        hull.mass - hull.x_udot,
        hull.mass - hull.y_vdot,
        hull.mass * hull.x_g - hull.y_rdot,
        hull.inertia_z - hull.n_rdot,
    )


@numba.njit(cache=True, error_model="numpy")
def rhs(u, v, r, psi, t_port, t_stbd, delta_port, delta_stbd, hull, rudder):
    """Kernel of ``client_plant.ship_motion.rhs``: (u', v', r', x', y', psi') of nu, psi, thrusts and rudder angles."""
    va_port, va_stbd = advance_speeds(u, v, r, hull)
    return rhs_at(u, v, r, psi, va_port, va_stbd, t_port, t_stbd, delta_port, delta_stbd, hull, rudder)


@numba.njit(cache=True, error_model="numpy")
def rhs_at(u, v, r, psi, va_port, va_stbd, t_port, t_stbd, delta_port, delta_stbd, hull, rudder):
    """``rhs`` with the advance speeds given (``advance_speeds`` of the same nu), which the step has already."""
    rho = hull.water_density
    d = hull.propeller_diameter
    u_r, v_r = rudder_inflow(va_port, t_port, v, r, rudder, rho, d)
    x_port, y_port, n_port, _, _ = rudder_forces(delta_port, u_r, v_r, 0, rudder, rho)
    u_r, v_r = rudder_inflow(va_stbd, t_stbd, v, r, rudder, rho, d)
    x_stbd, y_stbd, n_stbd, _, _ = rudder_forces(delta_stbd, u_r, v_r, 1, rudder, rho)
    x_h, y_h, n_h = hull_forces(u, v, r, hull)
    x_p, y_p, n_p = propeller_forces(t_port, t_stbd, hull)
    m11, m22, m23, m33 = _mass_terms(hull)
    c_x = -m22 * v * r - m23 * (r * r)
    c_y = m11 * u * r
    c_n = (m22 - m11) * u * v + m23 * u * r
    f_x = x_h + x_p + (x_port + x_stbd) - c_x
    f_y = y_h + y_p + (y_port + y_stbd) - c_y
    f_n = n_h + n_p + (n_port + n_stbd) - c_n
    det = m22 * m33 - m23 * m23
    v_dot = (m33 * f_y - m23 * f_n) / det
    r_dot = (m22 * f_n - m23 * f_y) / det
    c, s = math.cos(psi), math.sin(psi)
    return f_x / m11, v_dot, r_dot, u * c - v * s, u * s + v * c, r


# ----------------------------------------------------------------------------------------------
# Pitch mechanism
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def pitch_rate(u, theta, n, thrust, pitch):
    """Kernel of ``client_plant.pitch_mechanism.pitch_rate``: (theta' (rad/s), p_load (Pa), stalled 0.0/1.0)."""
    p = pitch
    u = _clip(u, -1.0, 1.0)
    w = _TWO_PI * n
    omega2 = w * w
    q_spindle = -p.spindle_load_coefficient * p.diameter * thrust / p.blades
    q_twist = -p.centrifugal_twist_coefficient * omega2 * math.sin(2.0 * theta)
    friction = p.bearing_friction * p.blade_mass * p.blade_cg_radius * omega2
    direction = math.tanh(u / _U_SMOOTH)
    # Q_phi opposes the commanded motion; p_load > 0 means the loads push towards lower pitch.
    load_pressure = -p.blades * (q_spindle + q_twist - friction * direction) / (p.yoke_area * p.crank_radius)
    margin = 1.0 - direction * load_pressure / p.supply_pressure
    q_valve = p.max_valve_flow * u * math.sqrt(_clip(margin, 0.0, 2.0))
    q_in = _clip(q_valve, -p.pump_flow, p.pump_flow)
    theta_dot = (q_in - p.leakage * load_pressure) / (p.yoke_area * p.crank_radius)
    return theta_dot, load_pressure, 1.0 if margin <= 0.0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def step_pitch(dt, pitch_ratio, u, n, thrust, pitch):
    """Kernel of ``client_plant.pitch_mechanism.step_pitch``: P/D (-) at the end of the step, within the stops."""
    theta_min = math.atan(pitch.pitch_ratio_min / _PITCH_SCALE)
    theta_max = math.atan(pitch.pitch_ratio_max / _PITCH_SCALE)
    return step_pitch_at(dt, math.atan(pitch_ratio / _PITCH_SCALE), u, n, thrust, pitch, theta_min, theta_max)


@numba.njit(cache=True, error_model="numpy")
def step_pitch_at(dt, theta, u, n, thrust, pitch, theta_min, theta_max):
    """``step_pitch`` from the blade angle theta (rad) between the stops' angles theta_min, theta_max (rad)."""
    theta_dot, _, _ = pitch_rate(u, theta, n, thrust, pitch)
    return _PITCH_SCALE * math.tan(_clip(theta + dt * theta_dot, theta_min, theta_max))


# ----------------------------------------------------------------------------------------------
# Shaftline and steering gear
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def gear_torque(qe, n, sh):
    """Kernel of ``client_plant.shaftline.gear_torque``: QE (N m at the engine) delivered to the shaft (N m)."""
    if qe * n >= 0.0:
        return sh.gear_ratio * sh.gear_efficiency * qe
    return sh.gear_ratio * qe / sh.gear_efficiency


@numba.njit(cache=True, error_model="numpy")
def friction_torque(n, sh):
    """Kernel of ``client_plant.shaftline.friction_torque``: Qf (N m) at n (rev/s), opposing rotation."""
    return -(sh.friction_static * math.tanh(n / _FRICTION_SMOOTHING_REV_S) + sh.friction_viscous * n)


@numba.njit(cache=True, error_model="numpy")
def shaft_torques(qe, q_prop, n, inertia_total, sh):
    """Kernel of ``client_plant.shaftline.shaft_torques``: (gear, Qf, QS (N m), n' (rev/s2))."""
    gear = gear_torque(qe, n, sh)
    friction = friction_torque(n, sh)
    n_dot = (gear - q_prop + friction) / (_TWO_PI * inertia_total)
    shaft = q_prop + _TWO_PI * sh.propeller_inertia * n_dot
    return gear, friction, shaft, n_dot


@numba.njit(cache=True, error_model="numpy")
def steer(dt, delta, order, rudder_max, rudder_rate):
    """Kernel of ``client_plant.plant._steer`` for one side: delta (rad) at the end of the step."""
    target = _clip(order, -rudder_max, rudder_max)
    move = _clip(target - delta, -rudder_rate * dt, rudder_rate * dt)
    return delta + move


# ----------------------------------------------------------------------------------------------
# The plant step and the measurement
# ----------------------------------------------------------------------------------------------


@numba.njit(cache=True, error_model="numpy")
def _propeller_loads(x, p):
    """Kernel of ``client_plant.plant._propeller_loads``, with the blade angles: (Va, theta, T, Q) of both sides.

    Returned as one tuple (port before stbd in each pair), the ``loads`` that ``plant_step_loaded``
    takes: Va_port, Va_stbd, theta_port, theta_stbd, T_port, T_stbd, Q_port, Q_stbd.
    """
    va_port, va_stbd = advance_speeds(x[S_NU], x[S_NU + 1], x[S_NU + 2], p.hull)
    theta_port = math.atan(x[S_PITCH_RATIO] / _PITCH_SCALE)
    theta_stbd = math.atan(x[S_PITCH_RATIO + 1] / _PITCH_SCALE)
    t_port, q_port = thrust_torque_at(x[S_N], va_port, theta_port, p.propeller, p.rho)
    t_stbd, q_stbd = thrust_torque_at(x[S_N + 1], va_stbd, theta_stbd, p.propeller, p.rho)
    return va_port, va_stbd, theta_port, theta_stbd, t_port, t_stbd, q_port, q_stbd


@numba.njit(cache=True, error_model="numpy")
def _side_step(dt, x, out, i, signal, pitch_command, va, theta, thrust, q_prop, p):
    """Prime mover, shaft and pitch of side i over the step: writes side i's outputs, returns (n', P/D end)."""
    n = x[S_N + i]
    k = S_ENGINE + i * PM_STATE_SIZE
    n_engine = p.shaftline.gear_ratio * n
    out[O_FUEL_RACK + i] = x[k + PM_FUEL]  # the rack at the start of the step, before the engine moves it
    torque, power, _, _, limited, cutoff, tripped = prime_mover_step(dt, x, k, signal, n_engine, p.prime_mover)
    _, _, shaft, n_dot = shaft_torques(torque, q_prop, n, p.inertia, p.shaftline)
    pitch = step_pitch_at(dt, theta, pitch_command, n, thrust, p.pitch, p.pitch_angle_min, p.pitch_angle_max)
    out[O_SHAFT_SPEED + i] = n
    out[O_PITCH_RATIO + i] = x[S_PITCH_RATIO + i]
    out[O_ENGINE_SPEED + i] = n_engine
    out[O_ENGINE_TORQUE + i] = torque
    out[O_SHAFT_TORQUE + i] = shaft
    out[O_PROPELLER_TORQUE + i] = q_prop
    out[O_THRUST + i] = thrust
    out[O_ADVANCE_SPEED + i] = va
    out[O_ENGINE_POWER + i] = power
    out[O_GOVERNOR_LIMIT + i] = limited
    out[O_OVERSPEED_CUTOFF + i] = cutoff
    out[O_TRIPPED + i] = tripped
    out[O_RUDDER_ANGLE + i] = x[S_RUDDER + i]
    return n_dot, pitch


@numba.njit(cache=True, error_model="numpy")
def plant_step(dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order, p, out):
    """Kernel of ``client_plant.plant.step`` for one ship: outputs at the start of the step into out, x advanced in place."""
    plant_step_loaded(
        dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order, p, out,
        _propeller_loads(x, p),
    )


@numba.njit(cache=True, error_model="numpy")
def plant_step_of(dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order, records, ship, out):
    """``plant_step`` with the parameters of ``records[ship]``, for a caller in Python.

    numba takes an array by reference but copies a record passed on its own at every call:
    the plant's record is 62 kB, some 18 us a step, against 0.2 us for the array.
    """
    plant_step(
        dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order,
        records[ship], out,
    )


@numba.njit(cache=True, error_model="numpy")
def plant_step_loaded(dt, x, engine_signal_port, engine_signal_stbd, pitch_command_port, pitch_command_stbd, rudder_order, p, out, loads):
    """``plant_step`` with the propeller loads of the state x given (from ``plant_measure_loads`` of the same x)."""
    va_port, va_stbd, theta_port, theta_stbd, t_port, t_stbd, q_port, q_stbd = loads
    n_dot_port, pitch_port = _side_step(dt, x, out, 0, engine_signal_port, pitch_command_port, va_port, theta_port, t_port, q_port, p)
    n_dot_stbd, pitch_stbd = _side_step(dt, x, out, 1, engine_signal_stbd, pitch_command_stbd, va_stbd, theta_stbd, t_stbd, q_stbd, p)
    u, v, r, psi = x[S_NU], x[S_NU + 1], x[S_NU + 2], x[S_ETA + 2]
    du, dv, dr, dx, dy, dpsi = rhs_at(
        u, v, r, psi, va_port, va_stbd, t_port, t_stbd, x[S_RUDDER], x[S_RUDDER + 1], p.hull, p.rudder
    )
    for j in range(3):
        out[O_NU + j] = x[S_NU + j]
        out[O_ETA + j] = x[S_ETA + j]
    out[O_TIME] = x[S_TIME]
    # The engine slots were advanced by the prime-mover kernel; the rest of x moves only now,
    # after every output and rate of the step has been taken from the state at its start.
    x[S_NU] = u + dt * du
    x[S_NU + 1] = v + dt * dv
    x[S_NU + 2] = r + dt * dr
    x[S_ETA] += dt * dx
    x[S_ETA + 1] += dt * dy
    x[S_ETA + 2] = psi + dt * dpsi
    x[S_N] += dt * n_dot_port
    x[S_N + 1] += dt * n_dot_stbd
    x[S_PITCH_RATIO] = pitch_port
    x[S_PITCH_RATIO + 1] = pitch_stbd
    x[S_RUDDER] = steer(dt, x[S_RUDDER], rudder_order, p.rudder_max, p.rudder_rate)
    x[S_RUDDER + 1] = steer(dt, x[S_RUDDER + 1], rudder_order, p.rudder_max, p.rudder_rate)
    x[S_TIME] += dt


@numba.njit(cache=True, error_model="numpy")
def plant_measure(x, p, meas):
    """Kernel of ``offline.coupling.measure`` for one ship: n, P/D, QE, QS, engine speed into meas (MEAS_SIZE)."""
    plant_measure_loads(x, p, meas)


@numba.njit(cache=True, error_model="numpy")
def plant_measure_loads(x, p, meas):
    """``plant_measure``, returning the propeller loads it took, for ``plant_step_loaded`` of the same state."""
    loads = _propeller_loads(x, p)
    q_port, q_stbd = loads[6], loads[7]
    for i in range(2):
        n = x[S_N + i]
        n_engine = p.shaftline.gear_ratio * n
        qe = brake_torque(x, S_ENGINE + i * PM_STATE_SIZE, n_engine, p.prime_mover)
        _, _, shaft, _ = shaft_torques(qe, q_port if i == 0 else q_stbd, n, p.inertia, p.shaftline)
        meas[M_SHAFT_SPEED + i] = n
        meas[M_PITCH + i] = x[S_PITCH_RATIO + i]
        meas[M_ENGINE_TORQUE + i] = qe
        meas[M_SHAFT_TORQUE + i] = shaft
        meas[M_ENGINE_SPEED + i] = n_engine
    return loads
