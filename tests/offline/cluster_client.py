"""A study on a running cluster with one worker killed mid-study: ``python cluster_client.py ADDRESS VICTIM OUT``.

Runs the cluster tests' study (``cluster_support``) through ``offline.cluster.connect(ADDRESS)``.
The worker named VICTIM kills its own process (SIGKILL) the moment it starts one of the
study's chunks: a worker plugin does it there, so that the kill falls inside a chunk however
fast the chunks run (a client polling the scheduler could miss a chunk of a few milliseconds).
Then waits for the study and pickles its ``StudyRun`` to OUT. Run where the scheduler can be
reached (inside a test's network namespace when it lives there). Prints one line ``killed NAME
while it processed KEY`` on stdout.
"""

from __future__ import annotations

import importlib.util
import os
import pickle
import signal
import sys
from pathlib import Path
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from offline.cluster import connect
from offline.shipfile import load_ship
from offline.study import study_run


def _support() -> Any:
    """tests/cluster_support.py by its path: tests/ on sys.path would shadow the project's packages with its own folders."""
    spec = importlib.util.spec_from_file_location("cluster_support", Path(__file__).parents[1] / "cluster_support.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _KillInChunk(WorkerPlugin):
    """On the worker named ``victim``: write the key of the study chunk it starts to ``note``, then SIGKILL its own process."""

    def __init__(self, victim: str, note: str) -> None:
        self.victim, self.note = victim, note

    def setup(self, worker: Any) -> None:
        self.name = worker.name

    def transition(self, key: Any, start: str, finish: str, **kwargs: Any) -> None:
        if self.name == self.victim and finish == "executing" and "run_chunk" in str(key):
            Path(self.note).write_text(str(key))
            os.kill(os.getpid(), signal.SIGKILL)


def main(address: str, victim: str, out: Path) -> None:
    """Arm the victim, run the study, write it."""
    ship = load_ship()
    s = _support()
    note = out.with_suffix(".killed")
    with connect(address, chunk_variants=1) as runner:
        runner.client.register_plugin(_KillInChunk(victim, str(note)), name="kill-in-chunk")
        run = study_run(ship, s.SPEC, s.VALUES, monte_carlo=s.SHIPS, max_duration_s=s.DURATION_S, runner=runner)
    if not note.exists():
        sys.exit(f"worker {victim} was given no chunk of the study")
    print(f"killed {victim} while it processed {note.read_text()}", flush=True)
    out.write_bytes(pickle.dumps(run))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], Path(sys.argv[3]))
