"""The panel in secure mode: its certificate lets it move the lever of a secure controller."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time
from pathlib import Path

from dashboard_tui.link import BenchLink
from dashboard_tui.panel import OperatorPanel
from dashboard_tui.state import EVERY_SAMPLE_PATHS
from protocol.certs import make_certs
from protocol.datavalue import decode
from protocol.keys import tag_key
from protocol.session import Network, open_session


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _lever(session, bench: str, deadline: float) -> object:
    replies = [r.ok for r in session.get(tag_key("op/lever", bench=bench), timeout=deadline) if r.ok is not None]
    return decode(replies[0].payload).value if replies else None


def test_a_secure_panel_moves_the_lever_of_a_secure_controller(tui, tmp_path: Path) -> None:
    make_certs(tmp_path / "certs", bench="secure")
    network = Network(secure=tmp_path / "certs")
    endpoint, bench = f"tls/127.0.0.1:{_port()}", "secure"
    log = tmp_path / "controller.log"
    command = [sys.executable, "-m", "hil_bench.cli", "controller", "--listen", endpoint, "--bench", bench]
    with log.open("wb") as err:
        controller = subprocess.Popen([*command, "--secure", str(network.secure)], stderr=err, start_new_session=True)
    try:
        with open_session(network.config("operator", connect=(endpoint,), bench=bench)) as session, open_session(
            network.config("operator", listen=(), connect=(endpoint,), bench=bench)
        ) as probe:
            assert tui.wait_for_server(probe, bench), log.read_text()
            link = BenchLink(session, bench, connect=[endpoint], every_sample=EVERY_SAMPLE_PATHS)
            try:

                async def main() -> None:
                    app = OperatorPanel(link, refresh_hz=10.0)
                    async with app.run_test(size=(170, 50)) as pilot:
                        deadline = time.monotonic() + tui.DEADLINE_S
                        while "op/lever" not in app.state.values and time.monotonic() < deadline:
                            await pilot.pause(0.05)
                        await pilot.press("plus")
                        while _lever(probe, bench, 1.0) != 10.0 and time.monotonic() < deadline:
                            await pilot.pause(0.05)

                asyncio.run(main())
            finally:
                link.close()
            assert _lever(probe, bench, tui.DEADLINE_S) == 10.0
    finally:
        tui.stop_process(controller)
