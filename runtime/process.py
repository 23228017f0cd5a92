"""What every bench process is told about where and how it runs, whichever its role.

The roles' own configurations (``server_controller.tag_server.TagServerConfig``,
``client_plant.runner.PlantRunnerConfig``) extend it.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator

from protocol.keys import DEFAULT_BENCH, validate_bench_id
from protocol.session import Network, validate_endpoint

__all__ = ["ProcessConfig"]


class ProcessConfig(BaseModel):
    """What every bench process is told about where it runs: bench id, endpoints, network."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    bench: str = Field(default=DEFAULT_BENCH, description="Bench id, the second chunk of every key (no unit).")
    listen: tuple[str, ...] | None = Field(
        default=None, description="Zenoh endpoints to listen on; None for the role's default (no unit)."
    )
    connect: tuple[str, ...] | None = Field(
        default=None, description="Zenoh endpoints to connect to; None for the role's default (no unit)."
    )
    network: Network = Field(
        default=Network(), description="Zenoh mode, secure directory (make-certs) and site zenoh file (no unit)."
    )
    rt_priority: int | None = Field(
        default=None,
        ge=1,
        le=99,
        description="SCHED_FIFO priority of the process's loop (runtime.pacing.enter_real_time); None: ordinary scheduling (no unit).",
    )
    # Ours: 5 ms. The wake-up latencies it stands in for are 0.1-0.5 ms here; beyond that a spin only burns a core.
    spin_s: float = Field(
        default=0.0,
        ge=0.0,
        le=0.005,
        description="Wall time (s) before each cycle's deadline that the loop spends waiting on the clock instead "
        "of asleep, so that waking an idle core is not part of the cycle's start (runtime.pacing.Pacer); costs "
        "that share of a core; less than half the wall period.",
    )

    @field_validator("bench")
    @classmethod
    def _bench_id(cls, bench: str) -> str:
        """A bench id of the key layout."""
        return validate_bench_id(bench)

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, endpoints: tuple[str, ...] | None) -> tuple[str, ...] | None:
        """Zenoh locators."""
        return None if endpoints is None else tuple(validate_endpoint(e) for e in endpoints)
