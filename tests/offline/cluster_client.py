"""A study on a running cluster with one worker killed mid-study: ``python cluster_client.py ADDRESS VICTIM PID OUT``.

Runs the cluster tests' study (``cluster_support``) through ``offline.cluster.connect(ADDRESS)``
in a thread; once the worker named VICTIM is processing one of the study's chunks, kills its
process PID (SIGKILL), then waits for the study and pickles its ``StudyRun`` to OUT. Run where
the scheduler can be reached (inside a test's network namespace when it lives there).
Prints one line ``killed NAME while it processed KEY`` on stdout.
"""

from __future__ import annotations

import importlib.util
import os
import pickle
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from offline.cluster import connect
from offline.shipfile import load_ship
from offline.study import study_run

DEADLINE_S = 300.0


def _support() -> Any:
    """tests/cluster_support.py by its path: tests/ on sys.path would shadow the project's packages with its own folders."""
    spec = importlib.util.spec_from_file_location("cluster_support", Path(__file__).parents[1] / "cluster_support.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _victim_chunk(client: Any, name: str) -> str | None:
    """The key of a study chunk the worker ``name`` is processing now, if any."""
    workers = client.scheduler_info(n_workers=-1)["workers"]
    address = next((a for a, w in workers.items() if w.get("name") == name), None)
    if address is None:
        return None
    keys = client.processing(workers=[address]).get(address, ())
    return next((str(k) for k in keys if "run_chunk" in str(k)), None)


def main(address: str, victim: str, pid: int, out: Path) -> None:
    """Run, kill, wait, write."""
    ship = load_ship()
    s = _support()
    with connect(address, chunk_variants=1) as runner:
        done: dict[str, Any] = {}

        def study() -> None:
            try:
                done["run"] = study_run(ship, s.SPEC, s.VALUES, monte_carlo=s.SHIPS, max_duration_s=s.DURATION_S,
                                        runner=runner)  # fmt: skip
            except BaseException as err:  # reported by the main thread
                done["error"] = err

        worker = threading.Thread(target=study)
        worker.start()
        deadline = time.monotonic() + DEADLINE_S
        key = None
        while key is None and worker.is_alive() and time.monotonic() < deadline:
            key = _victim_chunk(runner.client, victim)
            time.sleep(0.005)  # polling the scheduler, not waiting for an outcome
        if key is None:
            sys.exit(f"worker {victim} was never seen processing a chunk")
        os.kill(pid, signal.SIGKILL)
        print(f"killed {victim} while it processed {key}", flush=True)
        worker.join(DEADLINE_S)
        if "error" in done:
            raise done["error"]
        out.write_bytes(pickle.dumps(done["run"]))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), Path(sys.argv[4]))
