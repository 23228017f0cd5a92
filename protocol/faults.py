"""Fault injection, the contract: faults, the request to the plant and its reply, and the command grammar.

The plant declares the queryable ``hil/<bench>/fault`` (protocol.keys.fault_key). A get
with a :class:`FaultRequest` as its JSON payload sets, clears or lists faults; the answer
is a :class:`FaultReply` with a StatusCode and the faults now active. Each change is also
published as an event on ``hil/<bench>/event/plant/fault``.

Faults (all act in the plant, at the field I/O, as a failing sensor or link would):

=================  ==========================================================================
``freeze TAG``     the tag's value stops changing (a stuck transmitter)
``bias TAG X``     X (in the tag's unit) is added to the tag's value (a drifting transmitter)
``bad TAG``        the tag is written with status BadSensorFailure and no value (a broken wire
                   detected by the input card)
``cut SIDE``       one shaftline's link is cut: its field tags are not written and its
                   commands are not taken (the plant holds the last ones)
``delay MS``       every field write and every command is held MS milliseconds before it goes
=================  ==========================================================================

TAG is a field/* tag path; SIDE is port or stbd. ``clear`` clears every fault, ``clear
KIND [TARGET]`` the matching ones; ``list`` only lists.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from protocol._wire import Payload, first_error, payload_bytes
from protocol.errors import DecodeError, ProtocolError
from protocol.status import StatusCode

__all__ = [
    "FAULT_EVENT",
    "FAULT_KINDS",
    "MAX_DELAY_MS",
    "Fault",
    "FaultCommandError",
    "FaultKind",
    "FaultReply",
    "FaultRequest",
    "decode_fault_reply",
    "decode_fault_request",
    "parse_fault_command",
]

FaultKind = Literal["freeze", "bias", "bad", "cut", "delay"]
FAULT_KINDS: Final[tuple[str, ...]] = ("freeze", "bias", "bad", "cut", "delay")
FAULT_EVENT: Final = "plant/fault"  # hil/<bench>/event/plant/fault
MAX_DELAY_MS: Final = 10_000.0  # beyond the watchdogs' 3 s a delay is a lost link: cut it instead
_SIDES: Final = ("port", "stbd")
_MAX_BYTES: Final = 4096


class FaultCommandError(ProtocolError, ValueError):
    """A fault command or request that does not say a valid fault."""


class Fault(BaseModel):
    """One fault: what, on which tag or side, and how much."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: FaultKind = Field(description="freeze, bias, bad, cut or delay (no unit).")
    target: str | None = Field(
        default=None, max_length=200, description="field/* tag path (freeze, bias, bad), port or stbd (cut) (no unit)."
    )
    amount: float | None = Field(
        default=None, allow_inf_nan=False, description="Bias in the tag's unit, or delay (ms); else None."
    )

    @model_validator(mode="after")
    def _fits_kind(self) -> Fault:
        """The target and amount each kind needs, and nothing else."""
        kind, target, amount = self.kind, self.target, self.amount
        if kind in ("freeze", "bias", "bad") and (target is None or not target.startswith("field/")):
            raise ValueError(f"{kind} needs a field/* tag path, got {target!r}")
        if kind == "cut" and target not in _SIDES:
            raise ValueError(f"cut needs a side, port or stbd, got {target!r}")
        if kind == "delay" and target is not None:
            raise ValueError("delay takes no target")
        if (kind in ("bias", "delay")) != (amount is not None):
            raise ValueError(f"{kind} {'needs' if kind in ('bias', 'delay') else 'takes no'} amount")
        if kind == "delay" and not 0.0 < amount <= MAX_DELAY_MS:  # type: ignore[operator]
            raise ValueError(f"delay must be in (0, {MAX_DELAY_MS:g}] ms, got {amount}")
        return self

    def describe(self) -> str:
        """The fault as the command that sets it, e.g. ``bias field/port/shaft_speed 5``."""
        words = [self.kind, *([self.target] if self.target else []), *([f"{self.amount:g}"] if self.amount is not None else [])]
        return " ".join(words)


class FaultRequest(BaseModel):
    """What a fault request asks the plant: set one fault, clear some, or list them."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    action: Literal["set", "clear", "list"] = Field(description="set, clear or list (no unit).")
    fault: Fault | None = Field(default=None, description="The fault to set (set only) (no unit).")
    kind: FaultKind | None = Field(default=None, description="clear: only faults of this kind (no unit).")
    target: str | None = Field(default=None, max_length=200, description="clear: only on this target (no unit).")

    @model_validator(mode="after")
    def _fits_action(self) -> FaultRequest:
        """A set carries a fault; clear and list do not."""
        if (self.action == "set") != (self.fault is not None):
            raise ValueError("set needs a fault, and only set takes one")
        if self.action != "clear" and (self.kind is not None or self.target is not None):
            raise ValueError("kind and target select faults to clear")
        return self


class FaultReply(BaseModel):
    """The plant's answer: a StatusCode, why, and the faults active after the request."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    status: StatusCode = Field(description="Good, or why the request was refused (no unit).")
    message: str = Field(default="", max_length=1024, description="Human-readable detail (no unit).")
    active: tuple[Fault, ...] = Field(default=(), description="Faults active after the request (no unit).")


def parse_fault_command(words: Sequence[str]) -> FaultRequest:
    """The request a command line says: ``freeze TAG``, ``bias TAG X``, ``bad TAG``, ``cut SIDE``,
    ``delay MS``, ``clear [KIND [TARGET]]`` or ``list``.

    Raises:
        FaultCommandError: anything else, saying what was expected.
    """
    if not words:
        raise FaultCommandError("give a fault: freeze TAG, bias TAG X, bad TAG, cut SIDE, delay MS, clear or list")
    head, *rest = words
    try:
        if head == "list" and not rest:
            return FaultRequest(action="list")
        if head == "clear" and len(rest) <= 2:
            if rest and rest[0] not in FAULT_KINDS:
                raise FaultCommandError(f"clear what? {rest[0]!r} is not a fault kind ({', '.join(FAULT_KINDS)})")
            return FaultRequest(action="clear", kind=rest[0] if rest else None, target=rest[1] if len(rest) > 1 else None)  # type: ignore[arg-type]
        return FaultRequest(action="set", fault=_fault(head, rest))
    except ValidationError as error:
        raise FaultCommandError(first_error(error)) from None


def _fault(kind: str, args: list[str]) -> Fault:
    """The fault of a ``set`` command line."""
    shapes = {"freeze": 1, "bad": 1, "cut": 1, "bias": 2, "delay": 1}
    if kind not in shapes:
        raise FaultCommandError(f"unknown fault {kind!r}: expected one of {', '.join(FAULT_KINDS)}, clear or list")
    if len(args) != shapes[kind]:
        usage = {"freeze": "freeze TAG", "bad": "bad TAG", "cut": "cut SIDE", "bias": "bias TAG X", "delay": "delay MS"}
        raise FaultCommandError(f"usage: {usage[kind]}")
    if kind == "delay":
        return Fault(kind="delay", amount=_number(args[0]))
    if kind == "bias":
        return Fault(kind="bias", target=args[0], amount=_number(args[1]))
    return Fault(kind=kind, target=args[0])  # type: ignore[arg-type]


def _number(text: str) -> float:
    """A finite number from the command line."""
    try:
        value = float(text)
    except ValueError:
        raise FaultCommandError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise FaultCommandError(f"{text!r} is not a finite number")
    return value


def decode_fault_request(data: Payload) -> FaultRequest:
    """The FaultRequest in a payload.

    Raises:
        DecodeError: not a FaultRequest's JSON (the plant answers BadDecodingError).
    """
    try:
        return FaultRequest.model_validate_json(payload_bytes(data, _MAX_BYTES))
    except ValidationError as error:
        raise DecodeError(f"not a fault request: {first_error(error)}") from None


def decode_fault_reply(data: Payload) -> FaultReply:
    """The FaultReply in a payload.

    Raises:
        DecodeError: not a FaultReply's JSON.
    """
    try:
        return FaultReply.model_validate_json(payload_bytes(data, 65536))
    except ValidationError as error:
        raise DecodeError(f"not a fault reply: {first_error(error)}") from None
