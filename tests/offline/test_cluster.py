"""`--cluster local:N`: the study, the tuning and the Monte Carlo on a local Dask cluster, equal to the run in the process."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator

import pytest
from cluster_support import DURATION_S, SHIPS, SPEC, VALUES, assert_same_results, plain
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_equal

from hil_bench.cli import main
from offline import cluster
from offline.cluster import ClusterRunner, VersionMismatchError, chunk_bounds, connect, parse_address
from offline.shipfile import ShipFile, load_ship
from offline.study import StudyRun, study_run
from offline.tune import tune, tune_record
from runtime.errors import UserError


@pytest.fixture(scope="module")
def ship() -> ShipFile:
    return load_ship()


@pytest.fixture(scope="module")
def in_process(ship: ShipFile) -> StudyRun:
    return study_run(ship, SPEC, VALUES, monte_carlo=SHIPS, max_duration_s=DURATION_S)


@pytest.fixture(scope="module")
def local2() -> Iterator[ClusterRunner]:
    with connect("local:2", chunk_variants=2) as runner:
        yield runner


def test_a_study_with_a_monte_carlo_on_local_2_equals_the_run_in_the_process(ship, in_process, local2):
    chunks: list[tuple[int, int, int]] = []
    local2.on_chunks = lambda total: lambda done, n, workers: chunks.append((done, n, workers))
    try:
        on_cluster = study_run(ship, SPEC, VALUES, monte_carlo=SHIPS, max_duration_s=DURATION_S, runner=local2)
    finally:
        local2.on_chunks = None
    assert_same_results(in_process, on_cluster)
    # 12 variants in chunks of 2; each reported as it came back, with the two workers in use.
    assert [c[:2] for c in chunks] == [(k, 6) for k in range(1, 7)]
    assert all(workers == 2 for _, _, workers in chunks)


def test_a_tuning_with_its_stop_criterion_on_local_2_equals_the_run_in_the_process(ship, local2):
    kwargs = dict(rounds=2, per_round=2, first_round=VALUES, monte_carlo=2, max_duration_s=DURATION_S)
    here = tune_record(tune(ship, SPEC, **kwargs))
    there = tune_record(tune(ship, SPEC, runner=local2, **kwargs))
    here.pop("wall_time_s"), there.pop("wall_time_s")
    assert_equal(plain(there), plain(here))
    assert any(e.get("decision") for e in there["evaluations"])  # the decisions came back from the worker


def test_a_worker_with_other_code_refuses_its_chunk_in_one_line(ship, local2, monkeypatch):
    monkeypatch.setattr(cluster, "code_identity", lambda: "0.0.0+other")  # this process only: the workers keep theirs
    with pytest.raises(VersionMismatchError) as err:
        study_run(ship, SPEC, VALUES, max_duration_s=1.0, runner=local2)
    assert len(str(err.value).splitlines()) == 1
    assert "0.0.0+other" in str(err.value) and "refused" in str(err.value)


def test_a_cluster_whose_workers_run_other_code_is_refused_at_connection(local2, monkeypatch):
    monkeypatch.setattr(cluster, "code_identity", lambda: "0.0.0+other")
    with pytest.raises(VersionMismatchError, match="refused, worker tcp://127.0.0.1:"):
        cluster._check_workers(local2.client, "local:2")


@given(batch=st.integers(1, 500), workers=st.integers(1, 16), most=st.integers(1, 100))
def test_chunks_cover_the_batch_in_order_within_the_size_one_per_worker_at_least(batch, workers, most):
    bounds = chunk_bounds(batch, workers, most)
    assert bounds[0][0] == 0 and bounds[-1][1] == batch
    assert all(a < b and b - a <= most for a, b in bounds)
    assert all(b == c for (_, b), (c, _) in zip(bounds, bounds[1:]))
    assert len(bounds) >= min(workers, batch)


@pytest.mark.parametrize(
    "address", ["local:0", "local:x", "tcp://", "udp://127.0.0.1:8786", "tls://127.0.0.1:8786", "127.0.0.1:8786", "tcp://host"]
)
def test_a_bad_address_is_a_user_error(address):
    with pytest.raises(UserError, match="--cluster"):
        parse_address(address)


def test_the_help_text_names_the_default_chunk():
    from hil_bench import cli_offline

    assert cli_offline._DEFAULT_CHUNK_VARIANTS == cluster.DEFAULT_CHUNK_VARIANTS


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize(
    "extra, code, named",
    [
        (["--cluster", "local:none"], 2, "local:N"),
        (["--chunk", "4"], 2, "only with --cluster"),
        (["--cluster", "local:2", "--chunk", "0"], 2, "--chunk 0"),
    ],
)
@pytest.mark.parametrize("command", ["study", "tune"])
def test_a_mistake_in_the_cluster_options_is_one_line_before_anything_runs(tmp_path, command, extra, code, named):
    out = tmp_path / "never"
    rc, stdout, stderr = _cli([command, "crash-stop", *extra, "--out", str(out)])
    assert (rc, stdout) == (code, "")
    assert len(stderr.strip().splitlines()) == 1 and named in stderr
    assert not out.exists()


def test_a_scheduler_that_cannot_be_reached_is_one_line_and_exit_3(tmp_path, monkeypatch):
    from support import free_port

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)
    out = tmp_path / "never"
    rc, stdout, stderr = _cli(["study", "crash-stop", "--cluster", f"tcp://127.0.0.1:{free_port()}", "--out", str(out)])
    assert (rc, stdout) == (3, "")
    assert len(stderr.strip().splitlines()) == 1 and "no scheduler answers" in stderr
    assert not out.exists()


def test_a_local_cluster_listens_on_loopback_only(local2):
    info = local2.client.scheduler_info(n_workers=-1)
    addresses = [info["address"], *info["workers"], *(w["nanny"] for w in info["workers"].values())]
    assert len(addresses) == 5
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
    assert all(w["nthreads"] == 1 for w in info["workers"].values())
