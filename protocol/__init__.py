"""The contract every process shares: tag catalogue, DataValue, StatusCode, keys, codec, zenoh config.

Modules (import from them; the names below are re-exported for convenience):

- ``protocol.status``: OPC UA StatusCode names and numbers, severity helpers;
- ``protocol.datavalue``: DataValue, write request and reply, and their JSON codecs;
- ``protocol.catalogue``: tag descriptors, the catalogue, the default catalogue, check_write;
- ``protocol.keys``: the key layout ``hil/<bench>/...``, builders and parsers;
- ``protocol.roles``: writer roles and the identity attachment of a write;
- ``protocol.session``: make_config, the one place that configures zenoh, and open_session;
- ``protocol.errors``: ProtocolError and its tree.
"""

from protocol.catalogue import Catalogue, TagDescriptor, check_write
from protocol.tag_table import default_catalogue
from protocol.datavalue import DataValue, WriteReply, WriteRequest, decode, encode
from protocol.errors import DecodeError, EncodeError, ProtocolError
from protocol.status import StatusCode

__all__ = [
    "Catalogue",
    "DataValue",
    "DecodeError",
    "EncodeError",
    "ProtocolError",
    "StatusCode",
    "TagDescriptor",
    "WriteReply",
    "WriteRequest",
    "check_write",
    "decode",
    "default_catalogue",
    "encode",
]
