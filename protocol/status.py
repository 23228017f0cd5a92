"""OPC UA StatusCodes: the names and numbers of the specification, with severity helpers.

The numbers are those of OPC 10000-6 (Part 6) Annex A, as published by the OPC Foundation
in ``Schema/StatusCode.csv`` (repository OPCFoundation/UA-Nodeset); the meaning of each is
the description there (OPC 10000-4, Part 4, section 7.39). Only the codes this bench can
meet are listed; every one was checked against that table. Where other stacks number a
code differently, the specification wins (e.g. BadSensorFailure is 0x808C0000; 0x808B0000 is
BadDeviceFailure).

A StatusCode is a 32-bit word: bits 31..30 the severity (00 Good, 01 Uncertain, 10 Bad,
11 reserved and treated as Bad), bits 29..16 the sub-code, bits 15..0 flags (info type,
limit bits, overflow) that these helpers ignore. On the wire the bench writes the name
(``"BadOutOfRange"``), not the number.
"""

from __future__ import annotations

from enum import IntEnum
from types import MappingProxyType
from typing import Final

from protocol._error_base import UnknownStatusError

__all__ = [
    "Severity",
    "StatusCode",
    "from_code",
    "from_name",
    "is_bad",
    "is_good",
    "is_uncertain",
    "severity",
]


class Severity(IntEnum):
    """The severity of a StatusCode, bits 31..30 (Part 4, 7.39.2)."""

    GOOD = 0
    UNCERTAIN = 1
    BAD = 2


class StatusCode(IntEnum):
    """An OPC UA StatusCode: the specification's name and 32-bit number (Part 6, Annex A)."""

    Good = 0x00000000
    GoodOverload = 0x002F0000
    GoodClamped = 0x00300000
    GoodLocalOverride = 0x00960000

    Uncertain = 0x40000000
    UncertainNoCommunicationLastUsableValue = 0x408F0000
    UncertainLastUsableValue = 0x40900000
    UncertainSubstituteValue = 0x40910000
    UncertainInitialValue = 0x40920000
    UncertainSensorNotAccurate = 0x40930000
    UncertainEngineeringUnitsExceeded = 0x40940000
    UncertainSimulatedValue = 0x42090000

    Bad = 0x80000000
    BadUnexpectedError = 0x80010000
    BadInternalError = 0x80020000
    BadOutOfMemory = 0x80030000
    BadResourceUnavailable = 0x80040000
    BadCommunicationError = 0x80050000
    BadEncodingError = 0x80060000
    BadDecodingError = 0x80070000
    BadEncodingLimitsExceeded = 0x80080000
    BadTimeout = 0x800A0000
    BadServiceUnsupported = 0x800B0000
    BadShutdown = 0x800C0000
    BadServerNotConnected = 0x800D0000
    BadServerHalted = 0x800E0000
    BadNothingToDo = 0x800F0000
    BadTooManyOperations = 0x80100000
    BadSecurityChecksFailed = 0x80130000
    BadUserAccessDenied = 0x801F0000
    BadIdentityTokenInvalid = 0x80200000
    BadIdentityTokenRejected = 0x80210000
    BadInvalidTimestamp = 0x80230000
    BadNoCommunication = 0x80310000
    BadWaitingForInitialData = 0x80320000
    BadNodeIdInvalid = 0x80330000
    BadNodeIdUnknown = 0x80340000
    BadNotReadable = 0x803A0000
    BadNotWritable = 0x803B0000
    BadOutOfRange = 0x803C0000
    BadNotSupported = 0x803D0000
    BadNotFound = 0x803E0000
    BadNotImplemented = 0x80400000
    BadWriteNotSupported = 0x80730000
    BadTypeMismatch = 0x80740000
    BadRequestTimeout = 0x80850000
    BadConfigurationError = 0x80890000
    BadNotConnected = 0x808A0000
    BadDeviceFailure = 0x808B0000
    BadSensorFailure = 0x808C0000
    BadOutOfService = 0x808D0000
    BadNoData = 0x809B0000
    BadDataLost = 0x809D0000
    BadInvalidArgument = 0x80AB0000
    BadConnectionRejected = 0x80AC0000
    BadDisconnect = 0x80AD0000
    BadConnectionClosed = 0x80AE0000
    BadInvalidState = 0x80AF0000
    BadSyntaxError = 0x80B60000
    BadMaxConnectionsReached = 0x80B70000
    BadRequestTooLarge = 0x80B80000
    BadResponseTooLarge = 0x80B90000
    BadTooManyArguments = 0x80E50000
    BadServerTooBusy = 0x80EE0000

    @property
    def severity(self) -> Severity:
        """The severity of this code (bits 31..30)."""
        return severity(self)

    @property
    def description(self) -> str:
        """The specification's one-line description of this code."""
        return _DESCRIPTIONS[self]

    def __str__(self) -> str:
        """The specification's name, as written on the wire."""
        return self.name


# The specification's descriptions (Schema/StatusCode.csv), used as default messages.
_DESCRIPTIONS: Final = MappingProxyType(
    {
        StatusCode.Good: "The operation succeeded.",
        StatusCode.GoodOverload: "Sampling has slowed down due to resource limitations.",
        StatusCode.GoodClamped: "The value written was accepted but was clamped.",
        StatusCode.GoodLocalOverride: "The value has been overridden.",
        StatusCode.Uncertain: "The operation was uncertain.",
        StatusCode.UncertainNoCommunicationLastUsableValue: (
            "Communication to the data source has failed. The variable value is the last value that had a good quality."
        ),
        StatusCode.UncertainLastUsableValue: "Whatever was updating this value has stopped doing so.",
        StatusCode.UncertainSubstituteValue: "The value is an operational value that was manually overwritten.",
        StatusCode.UncertainInitialValue: (
            "The value is an initial value for a variable that normally receives its value from another variable."
        ),
        StatusCode.UncertainSensorNotAccurate: "The value is at one of the sensor limits.",
        StatusCode.UncertainEngineeringUnitsExceeded: (
            "The value is outside of the range of values defined for this parameter."
        ),
        StatusCode.UncertainSimulatedValue: "The value is simulated.",
        StatusCode.Bad: "The operation failed.",
        StatusCode.BadUnexpectedError: "An unexpected error occurred.",
        StatusCode.BadInternalError: (
            "An internal error occurred as a result of a programming or configuration error."
        ),
        StatusCode.BadOutOfMemory: "Not enough memory to complete the operation.",
        StatusCode.BadResourceUnavailable: "An operating system resource is not available.",
        StatusCode.BadCommunicationError: "A low level communication error occurred.",
        StatusCode.BadEncodingError: "Encoding halted because of invalid data in the objects being serialized.",
        StatusCode.BadDecodingError: "Decoding halted because of invalid data in the stream.",
        StatusCode.BadEncodingLimitsExceeded: (
            "The message encoding/decoding limits imposed by the stack have been exceeded."
        ),
        StatusCode.BadTimeout: "The operation timed out.",
        StatusCode.BadServiceUnsupported: "The server does not support the requested service.",
        StatusCode.BadShutdown: "The operation was cancelled because the application is shutting down.",
        StatusCode.BadServerNotConnected: (
            "The operation could not complete because the client is not connected to the server."
        ),
        StatusCode.BadServerHalted: "The server has stopped and cannot process any requests.",
        StatusCode.BadNothingToDo: "No processing could be done because there was nothing to do.",
        StatusCode.BadTooManyOperations: (
            "The request could not be processed because it specified too many operations."
        ),
        StatusCode.BadSecurityChecksFailed: "An error occurred verifying security.",
        StatusCode.BadUserAccessDenied: "User does not have permission to perform the requested operation.",
        StatusCode.BadIdentityTokenInvalid: "The user identity token is not valid.",
        StatusCode.BadIdentityTokenRejected: "The user identity token is valid but the server has rejected it.",
        StatusCode.BadInvalidTimestamp: "The timestamp is outside the range allowed by the server.",
        StatusCode.BadNoCommunication: (
            "Communication with the data source is defined, but not established, and there is no "
            "last known value available."
        ),
        StatusCode.BadWaitingForInitialData: (
            "Waiting for the server to obtain values from the underlying data source."
        ),
        StatusCode.BadNodeIdInvalid: (
            "The syntax the node id is not valid or refers to a node that is not valid for the operation."
        ),
        StatusCode.BadNodeIdUnknown: "The node id refers to a node that does not exist in the server address space.",
        StatusCode.BadNotReadable: "The access level does not allow reading or subscribing to the Node.",
        StatusCode.BadNotWritable: "The access level does not allow writing to the Node.",
        StatusCode.BadOutOfRange: "The value was out of range.",
        StatusCode.BadNotSupported: "The requested operation is not supported.",
        StatusCode.BadNotFound: "A requested item was not found or a search operation ended without success.",
        StatusCode.BadNotImplemented: "Requested operation is not implemented.",
        StatusCode.BadWriteNotSupported: (
            "The server does not support writing the combination of value, status and timestamps provided."
        ),
        StatusCode.BadTypeMismatch: (
            "The value supplied for the attribute is not of the same type as the attribute's value."
        ),
        StatusCode.BadRequestTimeout: "Timeout occurred while processing the request.",
        StatusCode.BadConfigurationError: (
            "There is a problem with the configuration that affects the usefulness of the value."
        ),
        StatusCode.BadNotConnected: (
            "The variable should receive its value from another variable, but has never been configured to do so."
        ),
        StatusCode.BadDeviceFailure: (
            "There has been a failure in the device/data source that generates the value that has affected the value."
        ),
        StatusCode.BadSensorFailure: (
            "There has been a failure in the sensor from which the value is derived by the device/data source."
        ),
        StatusCode.BadOutOfService: "The source of the data is not operational.",
        StatusCode.BadNoData: "No data exists for the requested time range or event filter.",
        StatusCode.BadDataLost: "Data is missing due to collection started/stopped/lost.",
        StatusCode.BadInvalidArgument: "One or more arguments are invalid.",
        StatusCode.BadConnectionRejected: "Could not establish a network connection to remote server.",
        StatusCode.BadDisconnect: "The server has disconnected from the client.",
        StatusCode.BadConnectionClosed: "The network connection has been closed.",
        StatusCode.BadInvalidState: (
            "The operation cannot be completed because the object is closed, uninitialized or in "
            "some other invalid state."
        ),
        StatusCode.BadSyntaxError: "A value had an invalid syntax.",
        StatusCode.BadMaxConnectionsReached: (
            "The operation could not be finished because all available connections are in use."
        ),
        StatusCode.BadRequestTooLarge: "The request message size exceeds limits set by the server.",
        StatusCode.BadResponseTooLarge: "The response message size exceeds limits set by the client or server.",
        StatusCode.BadTooManyArguments: "Too many arguments were provided.",
        StatusCode.BadServerTooBusy: "The Server does not have the resources to process the request at this time.",
    }
)

_BY_NAME: Final = MappingProxyType({code.name: code for code in StatusCode})

_SEVERITY_SHIFT: Final = 30  # bits 31..30 hold the severity (Part 4, 7.39.2)
_SUBCODE_MASK: Final = 0xFFFF0000  # the code proper; bits 15..0 are flags


# The two severity bits to the severity, a tuple lookup rather than an enum call (a server
# asks it for every tag every cycle). Part 4 7.39.2: "11 Reserved for future use. All
# Clients should treat a StatusCode with this severity as 'Bad'."
_SEVERITY_OF_BITS: Final = (Severity.GOOD, Severity.UNCERTAIN, Severity.BAD, Severity.BAD)


def severity(code: int) -> Severity:
    """The severity of a 32-bit StatusCode word; the reserved value 11 counts as Bad.

    Args:
        code: a StatusCode or any 32-bit status word (flag bits allowed).

    Returns:
        GOOD, UNCERTAIN or BAD.
    """
    return _SEVERITY_OF_BITS[(int(code) >> _SEVERITY_SHIFT) & 0b11]


def is_good(code: int) -> bool:
    """True if the status word has Good severity."""
    return severity(code) is Severity.GOOD


def is_uncertain(code: int) -> bool:
    """True if the status word has Uncertain severity."""
    return severity(code) is Severity.UNCERTAIN


def is_bad(code: int) -> bool:
    """True if the status word has Bad (or reserved) severity."""
    return severity(code) is Severity.BAD


def from_name(name: str) -> StatusCode:
    """The StatusCode with the specification's name ``name`` (case-sensitive, as on the wire).

    Raises:
        UnknownStatusError: the name is not a StatusCode defined here.
    """
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise UnknownStatusError(f"unknown OPC UA StatusCode name {name!r}") from None


def from_code(code: int) -> StatusCode:
    """The StatusCode of a 32-bit status word, ignoring its flag bits (15..0).

    Raises:
        UnknownStatusError: the code proper is not a StatusCode defined here.
    """
    try:
        return StatusCode(int(code) & _SUBCODE_MASK)
    except ValueError:
        raise UnknownStatusError(f"unknown OPC UA StatusCode 0x{int(code):08X}") from None
