"""A router: controller, plant and an operator that know only the router's endpoint still meet."""

import subprocess

import pytest


def test_a_bench_and_an_operator_meet_through_a_router(hil, spawn) -> None:
    router, controller = hil.free_endpoint(), hil.free_endpoint()
    spawn("router", "--listen", router)
    spawn("controller", "--listen", controller, "--connect", router, "--bench", "routed", "--time-scale", "2")
    spawn("plant", "--connect", router, "--bench", "routed", "--time-scale", "2")
    with hil.operator_session(router) as session:

        def value(path: str) -> object:
            """The tag's value, None while no route to the server's queryables has formed yet."""
            dv = hil.read_if_answered(session, "routed", path)
            return None if dv is None else dv.value

        assert hil.wait_for_server(session, "routed"), "the tag server is not seen through the router"
        # The server's liveliness can reach the operator before its queryables' routes do: a
        # read in between finds nobody to answer, so the wait asks again rather than fail.
        assert hil.wait_until(lambda: value("diag/ctrl/plant_alive") is True)
        assert hil.write(session, "routed", "op/lever", 30.0).status.name == "Good"
        assert hil.wait_until(lambda: (v := value("field/ship/speed")) is not None and v > 0.05)


@pytest.mark.parametrize("endpoint", ["garbage", "tcp/127.0.0.1"])
def test_a_router_with_a_bad_endpoint_says_so_in_one_line(hil, endpoint) -> None:
    result = subprocess.run([*hil.CLI, "router", "--listen", endpoint], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "endpoint" in result.stderr
