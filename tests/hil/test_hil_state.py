"""A plant whose state goes NaN stops with an alarm that names the signal, instead of running on NaN torques."""

from __future__ import annotations

import json
import os

import zenoh

from protocol.keys import event_key, writes_key
from protocol.status import StatusCode
from ships import default_ship_path

# Inertias some 1/2000 of the frigate's: stable at idle, beyond what the 50 ms step can
# integrate once the pitch is up (the explicit step diverges to infinity, then NaN; at zero
# pitch it holds at any engine signal: measured with the plant's stepper alone). With the
# adaptive logic the plant once ran on for 480 s in a suite run, not reproduced since: that
# logic answers the shaft speed, which here alternates every step and is read at one phase or
# the other. The standard scheme takes the pitch up its combinator whatever the shaft does
# (its pitch reduction takes 0.14 P/D off at most), past where the step diverges.
UNSTABLE = """
[ship]
name = "too light to integrate"
base = "{base}"

[automation]
adaptive = false

[plant]
step = 0.05

[plant.shaftline]
propeller_inertia = 3.0
shaft_inertia = 3.0
engine_side_inertia = 3.0

[plant.prime_mover.diesel]
inertia = 3.0
coupling_inertia = 3.0
"""


def test_a_plant_whose_state_goes_nan_stops_with_an_alarm_naming_the_signal(hil, spawn, tmp_path) -> None:
    ship = tmp_path / "unstable.toml"
    ship.write_text(UNSTABLE.format(base=default_ship_path()))
    endpoint, bench = hil.free_endpoint(), f"n{os.getpid()}"
    fast = ("--bench", bench, "--time-scale", "4", "--ship", str(ship))
    spawn("controller", "--listen", endpoint, *fast)
    plant = spawn("plant", "--connect", endpoint, *fast)
    with hil.operator_session(endpoint) as session:
        assert hil.wait_for_server(session, bench)
        assert hil.wait_until(lambda: hil.read(session, bench, "diag/ctrl/plant_alive").value is True, 60.0)
        alarms = session.declare_subscriber(event_key("plant/alarm", bench=bench), zenoh.handlers.FifoChannel(64))
        batches = session.declare_subscriber(writes_key(bench=bench), zenoh.handlers.RingChannel(1))
        try:
            # declared after the alarms' subscriber on the same link: its samples say that one is routed too
            assert hil.wait_until(lambda: batches.try_recv() is not None)
            assert hil.write(session, bench, "op/lever", 100.0).status is StatusCode.Good  # load the engines
            assert hil.wait_until(lambda: plant.poll() is not None, 120.0), "the plant ran on"
            alarm = json.loads(alarms.recv().payload.to_bytes())
        finally:
            batches.undeclare()
            alarms.undeclare()
    assert plant.returncode == 1
    assert (alarm["alarm"], alarm["active"], alarm["status"]) == ("plant_state_invalid", True, "BadInternalError")
    assert "is NaN or infinite" in alarm["message"] and ("(port)" in alarm["message"] or "(stbd)" in alarm["message"])
    log = next(tmp_path.glob("plant-*.log")).read_text()
    assert log.strip().splitlines()[-1].endswith("the ship file's physics cannot be integrated at this step"), log
