"""The bench at OPC UA's doors: ``hil-bench opcua-server``, the bench's catalogue served to SCADA and OPC UA clients;
``controller --external``, a PLC's program as the bench's control step (``opcua_gateway.external``, its map
``opcua_gateway._plc_map``, and ``hil-bench opcua-plc``, a demo PLC: ``opcua_gateway.plc``).

Public surface here: :func:`gateway_main` (the command), the pure mappings it rests on
(:func:`address_space_items`, :func:`ua_datavalue`, :func:`ua_status`,
:func:`write_request_value`, :func:`parse_endpoint`) and the namespace URI of the tags. The
external mode's modules are imported where they are used, not here: the gateway does not load them.
"""

from opcua_gateway._address_space import NAMESPACE_URI, access_levels, address_space_items, eu_information, folder_paths
from opcua_gateway._endpoint import DEFAULT_ENDPOINT, Endpoint, parse_endpoint
from opcua_gateway._values import ua_datavalue, ua_status, write_request_value
from opcua_gateway.server import gateway_main

__all__ = [
    "DEFAULT_ENDPOINT",
    "NAMESPACE_URI",
    "Endpoint",
    "access_levels",
    "address_space_items",
    "eu_information",
    "folder_paths",
    "gateway_main",
    "parse_endpoint",
    "ua_datavalue",
    "ua_status",
    "write_request_value",
]
