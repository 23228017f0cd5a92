"""The control step served by another machine (``controller --external``): what the tag server asks of it.

The tag server, its catalogue, services and watchdogs stay as they are; only the control step
is another's, a PLC's program reached over OPC UA (``opcua_gateway.external``). Each cycle, as
a PLC's I/O scan does it, the server takes the ctrl/* values the PLC last gave, where its own
step would be (:meth:`ExternalControl.take_commands`), and once the cycle's publication is out
hands the external controller the tag values of the cycle (:meth:`ExternalControl.offer_inputs`:
it writes the ones its map names to the PLC's inputs, in the cycle's idle time). Neither call
waits on the network. The tag server does not know how the exchange is made; nothing here
imports asyncua.

What the server does with an :class:`ExternalCycle` (``server_controller.tag_server``):

- ``values`` become the ctrl/* tags' values, stamped with the cycle's time (the commands leave
  for the plant then), ``reported`` mark the tags the PLC gave no usable value for (its Bad
  status, or BadOutOfRange for a value outside the tag's EU range), as a plant's failed sensor
  marks a field tag;
- ``taken``: ctrl/* are Good this cycle; else they keep their last values as
  UncertainLastUsableValue, as when the bench's own controller holds them;
- ``lost``: the PLC is lost (its connection dropped, no answer within the map's timeout, or its
  heartbeat stale): the cycle frame is not sent, so the plant sees a lost controller, holds its
  last commands (fail-as-set) and raises its ``controller_lost`` alarm; the server raises
  ``plc_lost`` (``change``, ``message``). The PLC back, the frame goes again.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

from protocol.datavalue import Scalar
from protocol.status import StatusCode
from runtime.watchdog import WatchdogChange

if TYPE_CHECKING:  # the controller's code is not loaded for an annotation
    from server_controller.ship_controller import Resume

__all__ = ["EXTERNAL_ALARM", "ExternalControl", "ExternalCycle"]

EXTERNAL_ALARM: Final = "plc_lost"  # on hil/<bench>/event/alarm, as plant_lost


@dataclass(frozen=True)
class ExternalCycle:
    """What one cycle took from the external controller (module docstring)."""

    taken: bool  # the commands were taken: ctrl/* Good this cycle
    values: tuple[tuple[str, Scalar], ...]  # ctrl/* tags and their new values (EU)
    reported: tuple[tuple[str, StatusCode], ...]  # ctrl/* tags without a usable value, and why
    lost: bool  # the external controller is lost: no cycle frame to the plant
    change: WatchdogChange | None = None  # the plc_lost alarm raised or cleared this cycle
    message: str = ""  # what that change means, for the alarm


class ExternalControl(ABC):
    """A control step served elsewhere; the tag server's side of it (module docstring).

    Stands where ``server_controller._server_control.ControlTask`` stands: the same
    ``cycle_time_s``, ``apply_tuning`` and ``restart``, which do nothing here (the PLC takes
    the operator's tuning through its map's inputs, and has its own retentive memory).
    """

    cycle_time_s: float  # the bench's cycle (s, simulated): how often it exchanges with the PLC
    describe: str  # the external controller, for the log (e.g. its URL and map)

    def apply_tuning(self, path: str, value: Scalar) -> None:
        """Nothing: an op/* tag reaches the PLC as one of its inputs, if the map names it."""

    def restart(
        self, lever_pct: float, mode: int, engine_signal_pct: tuple[float, float], resume: Resume | None = None
    ) -> None:
        """Nothing: the PLC's program starts itself (a retain file's op/* still come back)."""

    @abstractmethod
    def take_commands(self, take: bool) -> ExternalCycle:
        """Judge the external controller now, and take the commands it last gave if ``take``; never waits on the network.

        Args:
            take: the bench's own controller would step this cycle (fresh, valid field data);
                False holds ctrl/* as the bench holds its own outputs.
        """

    @abstractmethod
    def offer_inputs(self, value: Callable[[str], Scalar | None]) -> None:
        """Hand over this cycle's tag values, for the PLC's inputs; never waits on the network.

        Args:
            value: the current value of a tag path (None if it never had one).
        """

    @abstractmethod
    def close(self) -> None:
        """Stop exchanging and let the PLC go (idempotent)."""
