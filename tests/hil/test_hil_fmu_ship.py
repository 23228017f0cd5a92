"""The exported ship FMU as the bench's plant: a slam start on the bench agrees with the built-in plant's within 1 % of each signal's peak.

Two benches one after the other, each with controller, plant and logger as processes: the
built-in plant, then the FMU of ``export-fmu`` through its map. Each run's samples are put on
the plant's simulated time (a step's field values and its sim time share the step's source
timestamp) and aligned on the first step the shaft answers the order, so that where the order
fell between two plant steps does not count. Within 1 % when both plants kept real time
(overruns in at most 0.5 % of their steps), within 5 % on a host too loaded for that.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from client_plant.fmu_export import export_fmu
from offline.compare_command import read_tag_table
from protocol.status import StatusCode

pytestmark = pytest.mark.long(56)  # s, its tests together: scheduled first (tests/conftest.py)

SCALE = "1"
SETTLE_S, AFTER_S = 2.0, 24.0  # simulated s before the order, and after it
CYCLE_S = 0.05  # the controller's cycle: where in it the order fell is the scheduler's
COMPARED = ("field/port/shaft_speed", "field/stbd/shaft_speed", "field/port/pitch", "field/ship/speed")


def _slam_start(hil, spawn, logs: Path, name: str, model: tuple[str, ...], kept: dict[str, float]) -> dict[str, np.ndarray]:
    """One bench run of a slam start from rest; each compared tag against simulated time, and the sim times."""
    endpoint, bench = hil.free_endpoint(), f"{name}{os.getpid()}"
    log = logs / f"{name}.csv"
    spawn("controller", "--listen", endpoint, "--bench", bench, "--time-scale", SCALE)
    plant = spawn("plant", "--connect", endpoint, "--bench", bench, "--time-scale", SCALE, *model)
    plant_index = spawn.count
    logger = spawn("log", "--out", str(log), "--bench", bench, "--connect", endpoint)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)

        def sim_time() -> float:
            dv = hil.read(session, bench, "diag/plant/sim_time_s")
            return float(dv.value) if dv.value is not None else 0.0

        assert hil.wait_until(lambda: sim_time() >= SETTLE_S, timeout=120.0), "the plant did not run"
        assert hil.write(session, bench, "op/lever", 100.0).status is StatusCode.Good
        ordered = sim_time()
        assert hil.wait_until(lambda: sim_time() >= ordered + AFTER_S, timeout=120.0)
    hil.stop_process(plant)
    hil.stop_process(logger)
    kept[name] = _overrun_share(spawn.log_of(plant_index, "plant"))
    table = read_tag_table(log, frozenset({*COMPARED, "diag/plant/sim_time_s"}))
    at = {s.source_ts: s.value for s in table["diag/plant/sim_time_s"].values()}
    series = {}
    for path in COMPARED:
        pairs = sorted((at[s.source_ts], s.value) for s in table[path].values() if s.source_ts in at and s.value is not None)
        series[path] = np.asarray(pairs)
    return series


def _answered(series: dict[str, np.ndarray]) -> float:
    """The sim time (s) of the first step whose port pitch is 0.05 above its value at the start (the thrust's onset)."""
    pitch = series["field/port/pitch"]
    return float(pitch[np.argmax(pitch[:, 1] > pitch[0, 1] + 0.05), 0])


def _overrun_share(log: str) -> float:
    """The plant's overruns over its steps, from its exit line."""
    found = re.search(r"stopped: (\d+) steps .*?, (\d+) overruns", log)
    assert found is not None, log
    return int(found.group(2)) / max(int(found.group(1)), 1)


@pytest.mark.timeout(400)
def test_a_slam_start_on_the_exported_ship_fmu_agrees_with_the_built_in_plant_within_1_pct(hil, spawn, tmp_path) -> None:
    fmu = export_fmu(None, tmp_path / "ship.fmu")
    kept: dict[str, float] = {}
    built_in = _slam_start(hil, spawn, tmp_path, "builtin", (), kept)
    exported = _slam_start(hil, spawn, tmp_path, "fmu", ("--fmu", str(fmu), "--map", str(fmu.with_suffix(".map.toml"))), kept)
    # A plant that kept real time takes each command at the step it was meant for; on a host so
    # loaded that a plant overran in more than 0.5 % of its steps, commands land on other steps
    # and the two runs part by more than the plants do (the plants agree exactly: test_fmu_plant).
    rel = 0.01 if max(kept.values()) <= 0.005 else 0.05
    t_a, t_b = _answered(built_in), _answered(exported)
    for path in COMPARED:
        a, b = built_in[path], exported[path]
        for after in (6.0, 12.0, 18.0):
            # The two controllers' cycles fall on the plants' steps with phases of their own: a
            # value is compared with the other run's over one cycle either side, not at one instant.
            # The pitch goes by the slam start's freezing (eq. 8), decided at cycle instants on a
            # shaft speed that a plant step's timing moves: the two runs' pitches part by whole
            # cycles (seen: 3 cycles ahead 12 s on, with no overrun), the speeds by far less.
            span = (4 if path.endswith("pitch") else 1) * CYCLE_S
            near = np.interp(t_a + after + np.linspace(-span, span, 41), a[:, 0], a[:, 1])
            got = np.interp(t_b + after, b[:, 0], b[:, 1])
            # In % of the signal's peak, as `compare` states its differences: a pitch on its
            # ramp, frozen and released at cycle instants (eq. 8), parts by a cycle or two there.
            slack = rel * float(np.max(np.abs(a[:, 1])))
            assert near.min() - slack <= got <= near.max() + slack, f"{path} {after} s after the thrust's onset (overruns {kept})"

