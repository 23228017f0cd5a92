"""Fault injection at the plant's field I/O: a pure block, stepped with the wall clock it is given.

:class:`FaultInjector` holds the faults set and applies them, each as ``protocol.faults`` tells
it, to each step's field values on their way out and to the commands on their way in. What its
table leaves to the plant: a freeze keeps the value the tag had when the fault was set, a bias
takes numeric tags only, a cut drops the side's ctrl/<side>/* commands, and a delay releases
values and commands in the order they were produced or received.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, NamedTuple, TypeVar

from protocol.datavalue import Scalar
from protocol.faults import Fault, FaultReply, FaultRequest
from protocol.status import StatusCode

__all__ = ["FaultInjector", "FieldWrite"]

T = TypeVar("T")


class FieldWrite(NamedTuple):
    """One field tag's write after the faults: its index in the plant's paths, value and status.

    A NamedTuple, not a frozen dataclass: under a fault the plant makes 28 of them every step
    (without one it writes its values directly, ``FaultInjector.passes_through``).
    """

    index: int
    value: Scalar | None
    status: StatusCode | None  # None: Good; BadSensorFailure under a ``bad`` fault


@dataclass
class _DelayLine(Generic[T]):
    """Items released ``delay_s`` after they went in, in order."""

    delay_s: float = 0.0
    _queue: deque[tuple[float, T]] = field(default_factory=deque)

    def pass_through(self, now: float, item: T) -> list[T]:
        """Put ``item`` in at ``now`` and take out everything due."""
        if self.idle:
            return [item]
        self._queue.append((now + self.delay_s, item))
        return self.take(now)

    @property
    def idle(self) -> bool:
        """True when nothing is delayed and nothing waits."""
        return self.delay_s <= 0.0 and not self._queue

    def take(self, now: float) -> list[T]:
        """Everything due at ``now``, in order."""
        due = []
        while self._queue and self._queue[0][0] <= now:
            due.append(self._queue.popleft()[1])
        return due


@dataclass
class FaultInjector:
    """The faults on the plant's field I/O (module docstring); one ``outputs`` per step."""

    paths: tuple[str, ...]  # the plant's field tag paths, in write order
    _faults: dict[tuple[str, str | None], Fault] = field(default_factory=dict)
    _frozen: dict[int, Scalar] = field(default_factory=dict)
    _out: _DelayLine[list[FieldWrite]] = field(default_factory=_DelayLine)
    _in: _DelayLine[tuple[str, object]] = field(default_factory=_DelayLine)  # type: ignore[type-arg]

    @property
    def active(self) -> tuple[Fault, ...]:
        """The faults set, in the order they were set."""
        return tuple(self._faults.values())

    @property
    def passes_through(self) -> bool:
        """True when no fault is set and no output waits: ``outputs`` gives the values as they are, Good, in one batch."""
        return not self._faults and self._out.idle

    def request(self, request: FaultRequest, current: Sequence[Scalar]) -> FaultReply:
        """Set, clear or list faults; ``current`` are this step's field values (what a freeze keeps)."""
        if request.action == "set":
            assert request.fault is not None  # FaultRequest guarantees it
            refusal = self._refusal(request.fault, current)
            if refusal is not None:
                return FaultReply(status=refusal[0], message=refusal[1], active=self.active)
            self._set(request.fault, current)
            return FaultReply(status=StatusCode.Good, message=f"set: {request.fault.describe()}", active=self.active)
        if request.action == "clear":
            cleared = [f for f in self.active if _matches(f, request.kind, request.target)]
            for fault in cleared:
                self._clear(fault)
            message = f"cleared {len(cleared)}: {'; '.join(f.describe() for f in cleared)}" if cleared else "nothing to clear"
            return FaultReply(status=StatusCode.Good, message=message, active=self.active)
        return FaultReply(status=StatusCode.Good, message=f"{len(self._faults)} active", active=self.active)

    def outputs(self, now: float, values: Sequence[Scalar]) -> list[list[FieldWrite]]:
        """The step's field writes after the faults; the batches due at ``now`` (s, monotonic)."""
        cut = {f.target for f in self._faults.values() if f.kind == "cut"}
        writes = []
        for index, (path, value) in enumerate(zip(self.paths, values, strict=True)):
            if cut and path.split("/")[1] in cut:
                continue
            writes.append(self._apply(index, path, value))
        return self._out.pass_through(now, writes)

    def commands(self, now: float, path: str, sample: T) -> list[tuple[str, T]]:
        """A received command after the faults: the ones due at ``now``, none from a cut side."""
        return self._uncut(self._in.pass_through(now, (path, sample)))

    def due_commands(self, now: float) -> list[tuple[str, object]]:
        """The delayed commands due at ``now`` (s, monotonic), none from a cut side."""
        return self._uncut(self._in.take(now))

    def _uncut(self, commands: list[tuple[str, T]]) -> list[tuple[str, T]]:
        """The commands not addressed to a cut shaftline (ctrl/<side>/...)."""
        cut = {f.target for f in self._faults.values() if f.kind == "cut"}
        return [(p, s) for p, s in commands if not (cut and p.count("/") >= 2 and p.split("/")[1] in cut)]

    def _apply(self, index: int, path: str, value: Scalar) -> FieldWrite:
        """One tag's write under its own faults."""
        if ("bad", path) in self._faults:
            return FieldWrite(index, None, StatusCode.BadSensorFailure)
        if ("freeze", path) in self._faults:
            value = self._frozen[index]
        bias = self._faults.get(("bias", path))
        if bias is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = value + bias.amount  # type: ignore[operator]
        return FieldWrite(index, value, None)

    def _refusal(self, fault: Fault, current: Sequence[Scalar]) -> tuple[StatusCode, str] | None:
        """Why the plant cannot set ``fault``, or None."""
        if fault.kind in ("freeze", "bias", "bad") and fault.target not in self.paths:
            return StatusCode.BadNodeIdUnknown, f"{fault.target} is not a field tag the plant writes"
        if fault.kind == "bias":
            value = current[self.paths.index(fault.target)]  # type: ignore[arg-type]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return StatusCode.BadTypeMismatch, f"{fault.target} is not a number: it takes no bias"
        return None

    def _set(self, fault: Fault, current: Sequence[Scalar]) -> None:
        """Record the fault (replacing one of the same kind on the same target)."""
        self._faults[(fault.kind, fault.target)] = fault
        if fault.kind == "freeze":
            index = self.paths.index(fault.target)  # type: ignore[arg-type]
            self._frozen[index] = current[index]
        if fault.kind == "delay":
            self._out.delay_s = self._in.delay_s = fault.amount / 1000.0  # type: ignore[operator]

    def _clear(self, fault: Fault) -> None:
        """Forget the fault."""
        del self._faults[(fault.kind, fault.target)]
        if fault.kind == "freeze":
            self._frozen.pop(self.paths.index(fault.target), None)  # type: ignore[arg-type]
        if fault.kind == "delay":
            self._out.delay_s = self._in.delay_s = 0.0  # what is queued still goes, in order


def _matches(fault: Fault, kind: str | None, target: str | None) -> bool:
    """True if a clear of ``kind`` and ``target`` (None: any) takes ``fault``."""
    return (kind is None or fault.kind == kind) and (target is None or fault.target == target)
