"""The offline batch on a Dask cluster: ``run_manoeuvres`` cut into chunks of variants, each run on a worker.

``--cluster ADDRESS`` on ``study``, ``tune`` and ``--monte-carlo`` hands the batch to a
``ClusterRunner`` instead of ``offline.manoeuvres.run_manoeuvres``; without it nothing here
is imported. ADDRESS is a scheduler's (``tcp://HOST:8786``) or ``local:N``, a cluster of N
worker processes on this machine (one thread each, listening on 127.0.0.1 only, no dashboard).

Why the results are those of the run in the process, bit for bit: a variant's run in a
compiled batch does not depend on the other variants of its batch (``tests/offline/test_compiled.py``
pins it), so a chunk of variants gives each the result the whole batch gives it. A batch with
a caller's stop criterion is the exception: the criterion sees the whole batch (the tuning
search's incumbent is the best of its batch), so such a batch runs as one chunk, its criterion
built on the worker from the factory that travels with it.

What a chunk carries (``Chunk``): the plant and automation sections and the manoeuvre of each
of its variants, the end criteria, the stop factory, and the identity of the code that
computes it (``code_identity``); a worker with other code refuses the chunk, and a cluster
whose workers differ from this process is refused at connection, in one line either way.
Workers need only the project installed; each compiles the kernels once (numba's cache, beside
the sources or under ``NUMBA_CACHE_DIR``) when it joins (``warm_up``) and loads them after.

A worker lost in the middle of a batch: the scheduler runs its chunks again on the others
(Dask's own recovery), and since a chunk's result does not depend on where it ran, the batch
is the same. A scheduler that cannot be reached is an ``UnreachableError`` (exit 3).
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import platform
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import version
from typing import Any

from client_plant.config import PlantConfig
from offline.coupling import StopCriterion
from offline.manoeuvres import EndCriteria, Keep, Manoeuvre, References, run_manoeuvres, shifted
from runtime.errors import UnreachableError, UserError
from server_controller.config import AutomationConfig

__all__ = [
    "CONNECT_TIMEOUT_S",
    "DEFAULT_CHUNK_VARIANTS",
    "LOCAL_PREFIX",
    "Chunk",
    "ChunkProgress",
    "ClusterRunner",
    "VersionMismatchError",
    "chunk_bounds",
    "code_identity",
    "connect",
    "parse_address",
    "run_chunk",
    "warm_up",
]

LOCAL_PREFIX = "local:"
"""``local:N``: a cluster of N worker processes on this machine."""

DEFAULT_CHUNK_VARIANTS = 64
"""Most variants in one chunk (benchmarks/cluster.py measures the overhead per chunk it is chosen from)."""

CONNECT_TIMEOUT_S = 10.0
"""How long a scheduler is tried before it counts as unreachable (s)."""

_PACKAGES = frozenset({"protocol", "runtime", "client_plant", "server_controller", "offline", "ships"})

ChunkProgress = Callable[[int, int, int], None]
"""Called with (chunks done, chunks in all, workers in use) as a batch's chunks come back."""


class VersionMismatchError(UserError):
    """A worker runs other code than this process: its results could differ, so none is taken."""


@lru_cache(maxsize=1)
def code_identity() -> str:
    """What a chunk's result depends on: the project's version and sources, Python, numpy and numba."""
    from runtime.kernel_cache import kernel_sources

    sources = kernel_sources("offline.manoeuvres", _PACKAGES)
    h = hashlib.sha256()
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name].read_bytes())
    stack = (version("ship-propulsion-hil-bench"), platform.python_version(), version("numpy"), version("numba"))
    return f"{stack[0]}+{h.hexdigest()[:12]} (python {stack[1]}, numpy {stack[2]}, numba {stack[3]})"


@dataclass(frozen=True)
class Chunk:
    """Everything a worker needs to run variants ``start`` ... ``start + len(plants) - 1`` of a batch."""

    start: int
    plants: tuple[PlantConfig, ...]
    automations: tuple[AutomationConfig, ...]
    manoeuvres: tuple[Manoeuvre, ...]
    criteria: EndCriteria
    sample_interval_s: float | None
    stop: Callable[[References], StopCriterion] | None
    identity: str
    keep: Keep | None = None  # what the worker sends back of each result (offline.manoeuvres.Keep); None: all of it


def run_chunk(chunk: Chunk) -> list[Any]:
    """A chunk's batch on this worker: ``run_manoeuvres`` of its variants, after checking the code is the client's.

    Raises:
        VersionMismatchError: this worker's code is not the one the chunk was made with.
    """
    here = code_identity()
    if chunk.identity != here:
        raise VersionMismatchError(f"worker runs {here}, the client {chunk.identity}")
    keep = None if chunk.keep is None else shifted(chunk.keep, chunk.start)
    return run_manoeuvres(
        chunk.plants, chunk.automations, chunk.manoeuvres, chunk.criteria, chunk.sample_interval_s, stop=chunk.stop, keep=keep
    )


def warm_up() -> str:
    """The offline kernels compiled (or loaded from numba's cache) in this worker; its code identity."""
    from offline.compiled import KERNEL_MODULES, PARALLEL_FROM_BATCH
    from offline.first_compile import compile_sides
    from offline.manoeuvres import crash_stop, run_manoeuvres
    from offline.shipfile import load_ship
    from runtime.kernel_cache import kernels_cached

    ship = load_ship()
    if not kernels_cached(KERNEL_MODULES, "offline.compiled"):  # a cold cache: both sides at once, as a first run here
        compile_sides(ship)
    n = PARALLEL_FROM_BATCH  # the threaded driver as well as the one-ship one
    run_manoeuvres([ship.plant] * n, [ship.automation] * n, [crash_stop(max_duration_s=0.5)] * n)
    run_manoeuvres([ship.plant], [ship.automation], [crash_stop(max_duration_s=0.5)])
    return code_identity()


def chunk_bounds(batch: int, workers: int, most: int) -> list[tuple[int, int]]:
    """(start, stop) of each chunk: at most ``most`` variants, at least one chunk per worker where the batch allows, sizes within one."""
    count = max(math.ceil(batch / max(most, 1)), min(max(workers, 1), batch))
    size, extra = divmod(batch, count)
    stops = [size * (k + 1) + min(k + 1, extra) for k in range(count)]
    return list(zip([0, *stops[:-1]], stops))


def parse_address(address: str) -> int | str:
    """``local:N`` as N (worker processes), a scheduler address as it is; a mistake is a one-line UserError."""
    if address.startswith(LOCAL_PREFIX):
        count = address[len(LOCAL_PREFIX) :]
        if not count.isdigit() or not 1 <= int(count) <= 256:
            raise UserError(f"--cluster {address!r}: local:N needs a number of worker processes N from 1 to 256")
        return int(count)
    scheme, sep, rest = address.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme != "tcp" or not colon or not host or not port.isdigit():
        raise UserError(f"--cluster {address!r}: expected a scheduler address tcp://HOST:PORT or local:N")
    return address


class ClusterRunner:
    """``run_manoeuvres`` on a Dask cluster: same arguments, same results, the batch cut into chunks.

    ``progress`` (the simulated-time callback) has no meaning across chunks and is not called;
    ``on_chunks(total)`` is, if set, for a ``ChunkProgress`` of each batch.
    """

    def __init__(self, client: Any, chunk_variants: int = DEFAULT_CHUNK_VARIANTS) -> None:
        """Batches on the cluster behind ``client`` (a ``distributed.Client``), at most ``chunk_variants`` per chunk."""
        self.client = client
        self.chunk_variants = chunk_variants
        self.on_chunks: Callable[[int], ChunkProgress] | None = None

    def workers(self) -> int:
        """The workers the scheduler knows now."""
        return len(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def __call__(
        self,
        plants: Sequence[PlantConfig],
        automations: Sequence[AutomationConfig],
        manoeuvres: Sequence[Manoeuvre],
        criteria: EndCriteria = EndCriteria(),
        sample_interval_s: float | None = None,
        progress: Callable[[float], None] | None = None,
        progress_every_s: float = 1.0,
        stop: Callable[[References], StopCriterion] | None = None,
        compiled: bool = True,
        keep: Keep | None = None,
    ) -> list[Any]:
        """One result per variant, in order, as ``run_manoeuvres`` gives them (``compiled`` must be true)."""
        from distributed import as_completed

        if not len(plants) == len(automations) == len(manoeuvres) > 0:
            raise ValueError("one plant, one automation and one manoeuvre per variant are needed")
        if not compiled:
            raise ValueError("a cluster runs the compiled batch only")
        batch = len(plants)
        bounds = [(0, batch)] if stop is not None else chunk_bounds(batch, self.workers(), self.chunk_variants)
        identity = code_identity()
        chunks = [
            Chunk(a, tuple(plants[a:b]), tuple(automations[a:b]), tuple(manoeuvres[a:b]), criteria, sample_interval_s,
                  stop, identity, keep)
            for a, b in bounds
        ]  # fmt: skip
        futures = self.client.map(run_chunk, chunks, pure=False)
        position = {f.key: i for i, f in enumerate(futures)}
        parts: list[list[Any]] = [[] for _ in chunks]
        report = self.on_chunks(len(chunks)) if self.on_chunks is not None else None
        try:
            # Each chunk's results taken as it comes back and released on its worker, so that a
            # worker holds only what it is computing (a crash stop's record is about 0.8 MB).
            for done, (future, part) in enumerate(as_completed(futures, with_results=True, raise_errors=False), 1):
                if future.status == "error":
                    _raise_remote(future)
                parts[position[future.key]] = part
                future.release()
                if report is not None:
                    report(done, len(chunks), self.workers())
        finally:
            self.client.cancel(futures)
        return [r for part in parts for r in part]


def _raise_remote(future: Any) -> None:
    """A chunk's failure: a refused version in one line, anything else as it was raised."""
    err = future.exception()
    if isinstance(err, VersionMismatchError):
        raise VersionMismatchError(f"--cluster: refused, {err}") from None
    if isinstance(err, RuntimeError) and "deserializ" in str(err):  # the scheduler unpickles the chunks too
        raise VersionMismatchError(
            f"--cluster: refused, the scheduler could not read a chunk: its environment lacks this project or "
            f"differs ({_first_line(err)})"
        ) from None
    raise err


def _check_workers(client: Any, address: str) -> None:
    """At least one worker, each warmed up and running this process's code, or a one-line error."""
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError):
        raise UnreachableError(f"--cluster {address}: the scheduler has no workers") from None
    here = code_identity()
    workers = sorted(client.scheduler_info(n_workers=-1)["workers"])
    # As tasks on each worker's thread, not client.run on its event loop: a first compile takes a while.
    futures = [client.submit(warm_up, workers=[w], allow_other_workers=False, pure=False) for w in workers]
    theirs = dict(zip(workers, client.gather(futures)))
    for worker, identity in sorted(theirs.items()):
        if identity != here:
            raise VersionMismatchError(f"--cluster: refused, worker {worker} runs {identity}, this process {here}")


@contextmanager
def connect(address: str, chunk_variants: int = DEFAULT_CHUNK_VARIANTS) -> Iterator[ClusterRunner]:
    """A ``ClusterRunner`` on the scheduler at ``address`` or on a ``local:N`` cluster; closed on exit.

    The workers there are warmed up (kernels compiled or loaded) and their code checked first.

    Raises:
        UserError: ``address`` is not a scheduler address nor ``local:N``.
        UnreachableError: no scheduler answers at ``address`` within ``CONNECT_TIMEOUT_S``.
        VersionMismatchError: a worker runs other code than this process.
    """
    target = parse_address(address)
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if isinstance(target, int):
            threads = max(1, (os.cpu_count() or 1) // target)  # numba's threads: the cores shared among the workers
            cluster = LocalCluster(
                n_workers=target, processes=True, threads_per_worker=1, dashboard_address=None, host="127.0.0.1",
                scheduler_port=0, silence_logs=logging.ERROR, env={"NUMBA_NUM_THREADS": str(threads)},
                # No dashboard; the scheduler's health endpoint on a free loopback port, not on 8787, which
                # another cluster here may hold.
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            )  # fmt: skip
            client = Client(cluster)
        else:
            try:
                client = Client(target, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as err:
                raise UnreachableError(f"--cluster {address}: no scheduler answers there ({_first_line(err)})") from None
        try:
            _check_workers(client, address)
            yield ClusterRunner(client, chunk_variants)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _first_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text[:160]
