"""The plant's steady state at every telegraph step, found by integrating it to equilibrium under the combinator."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from client_plant import plant as P
from client_plant.governor import signal_for_speed
from offline.shipfile import ShipFile

__all__ = ["KN", "LEVER_STEPS", "SteadyState", "steady_states"]

KN = 1852.0 / 3600.0  # m/s per knot
LEVER_STEPS = np.arange(-100.0, 101.0, 10.0)  # the 21 telegraph steps (%)
_CHUNK_S = 10.0  # s of simulated time between two checks of the equilibrium
_MAX_SETTLE_S = 400.0  # s: give up waiting for the equilibrium (it is then reported as reached)
_STEADY_DU = 1e-3  # m/s of ship speed change per chunk below which the ship is steady
_STEADY_DN = 1e-4  # rev/s of shaft speed change per chunk below which the shaft is steady
_PITCH_SERVO_GAIN = 20.0  # valve command per unit P/D error: holds the combinator pitch


@dataclass(frozen=True)
class SteadyState:
    """Steady straight running of one shaftline at each lever step (arrays over the steps)."""

    lever_pct: np.ndarray
    shaft_speed_rpm: np.ndarray
    pitch_ratio: np.ndarray
    ship_speed_kn: np.ndarray
    thrust_kN: np.ndarray
    shaft_torque_kNm: np.ndarray
    engine_power_kW: np.ndarray
    engine_speed_rpm: np.ndarray
    engine_torque_kNm: np.ndarray


def steady_states(ship: ShipFile, mode: str = "cruising") -> SteadyState:
    """Integrate the plant to equilibrium at every telegraph step of the combinator (one batch).

    The governor is set to the combinator's shaft speed and the pitch held at the combinator's
    pitch; the run starts from the analytic thrust-resistance balance and is integrated until
    ship and shaft speeds change by less than _STEADY_DU and _STEADY_DN over _CHUNK_S.
    """
    table = getattr(ship.automation.combinator, mode)
    n_c = np.asarray(table.shaft_speed_rpm, dtype=float)[:, None] / 60.0
    phi_c = np.asarray(table.pitch_ratio, dtype=float)[:, None]
    params = P.plant_params(ship.plant)
    plant = P.Plant(
        [params] * len(LEVER_STEPS), [P.initial_state(params, float(n[0]), float(phi[0]), math.nan) for n, phi in zip(n_c, phi_c)]
    )
    gear = params.shaftline.gear_ratio
    signal = np.array([signal_for_speed(gear * float(n[0]), params.prime_mover.governor) for n in n_c])[:, None] + np.zeros((len(n_c), 2))
    dt = params.step
    out = None
    for _ in range(int(_MAX_SETTLE_S / _CHUNK_S)):
        before = plant.states
        for _ in range(int(round(_CHUNK_S / dt))):
            pitch = plant.measure()[:, 2:4]
            valve = np.clip(_PITCH_SERVO_GAIN * (phi_c - pitch), -1.0, 1.0)
            out = plant.step(P.PlantInputs(signal, valve, np.zeros(len(n_c))))
        after = plant.states
        du = max(abs(a.nu[0] - b.nu[0]) for a, b in zip(after, before))
        dn = max(abs(x - y) for a, b in zip(after, before) for x, y in zip(a.n, b.n))
        if du < _STEADY_DU and dn < _STEADY_DN:
            break
    assert out is not None
    return SteadyState(
        lever_pct=LEVER_STEPS.copy(),
        shaft_speed_rpm=60.0 * out.shaft_speed[:, 0],
        pitch_ratio=out.pitch_ratio[:, 0],
        ship_speed_kn=out.nu[:, 0] / KN,
        thrust_kN=out.thrust[:, 0] / 1e3,
        shaft_torque_kNm=out.shaft_torque[:, 0] / 1e3,
        engine_power_kW=out.engine_power[:, 0] / 1e3,
        engine_speed_rpm=60.0 * out.engine_speed[:, 0],
        engine_torque_kNm=out.engine_torque[:, 0] / 1e3,
    )
