"""The catalogue as an OPC UA address space: one folder per path chunk, one Variable per tag (pure).

:func:`address_space_items` turns a :class:`protocol.catalogue.Catalogue` into the AddNodes
items of the whole address space, in an order the server can add them (parents first):

- a Folder per group and side (``field``, ``field/ship``, ...) under the Objects folder, so that
  a tag's browse path is its tag path (``field/ship/speed``: Objects -> field -> ship -> speed);
- a Variable per tag, with the NodeId ``ns=<ns>;s=<path>``, the catalogue's data type,
  description and access, and its value ``BadWaitingForInitialData`` until the bench sends one;
- on a number, the properties ``EngineeringUnits`` (an EUInformation of UNECE Recommendation
  20, as OPC 10000-8 5.6.3 asks) and ``EURange`` (when the catalogue gives a range); an
  enumeration is a MultiStateDiscreteType with its ``EnumStrings`` instead.

AccessLevel says what the node allows anyone (CurrentWrite on ``op/*`` and on the plant's
``field/*`` and ``diag/plant/*``, which the plant writes), UserAccessLevel what an OPC UA client
of the gateway may do: write ``op/*`` only, as an operator (the gateway never writes as the
plant); in secure mode an observer's session reads it without the write bit
(``opcua_gateway._secure.user_access_level``). A client's write of a plant tag is therefore BadUserAccessDenied, of a controller tag
BadNotWritable, the bench's own answers (``protocol.catalogue.check_write``).
"""

from __future__ import annotations

from collections.abc import Iterator
from types import MappingProxyType
from typing import Final, NamedTuple

from asyncua import ua

from protocol.catalogue import Catalogue, DataType, TagDescriptor

__all__ = [
    "NAMESPACE_URI",
    "UNECE_NAMESPACE_URI",
    "VARIANT_TYPES",
    "UnitCode",
    "access_levels",
    "address_space_items",
    "eu_information",
    "folder_paths",
    "tag_node_id",
    "unit_id",
]

NAMESPACE_URI: Final = "urn:ship-propulsion-hil-bench:tags"  # the namespace of every tag and folder node
UNECE_NAMESPACE_URI: Final = "http://www.opcfoundation.org/UA/units/un/cefact"  # OPC 10000-8 5.6.3

VARIANT_TYPES: Final[MappingProxyType[DataType, ua.VariantType]] = MappingProxyType(
    {
        "Double": ua.VariantType.Double,
        "Int32": ua.VariantType.Int32,
        "UInt32": ua.VariantType.UInt32,
        "Boolean": ua.VariantType.Boolean,
        "String": ua.VariantType.String,
    }
)


class UnitCode(NamedTuple):
    """A unit's UNECE Recommendation 20 common code and its name there."""

    code: str  # the common code, e.g. "KNT"
    name: str  # its name in Recommendation 20, e.g. "knot"


# The catalogue's units (protocol.tag_table) and their UNECE Rec. 20 common codes. P/D, a
# pitch ratio, has no code of its own: it goes out with UnitId -1 ("no code", Part 8 5.6.3).
_UNITS: Final = MappingProxyType(
    {
        "1": UnitCode("C62", "one"),
        "%": UnitCode("P1", "percent"),
        "rpm": UnitCode("M46", "revolution per minute"),
        "ms": UnitCode("C26", "millisecond"),
        "s": UnitCode("SEC", "second"),
        "deg": UnitCode("DD", "degree [unit of angle]"),
        "deg/s": UnitCode("E96", "degree per second"),
        "m": UnitCode("MTR", "metre"),
        "kn": UnitCode("KNT", "knot"),
        "kN": UnitCode("B47", "kilonewton"),
        "kN m": UnitCode("B48", "kilonewton metre"),
        "kW": UnitCode("KWT", "kilowatt"),
    }
)

_OBJECTS: Final = ua.NodeId(ua.ObjectIds.ObjectsFolder)
_READ: Final = ua.AccessLevel.CurrentRead.mask
_READ_WRITE: Final = ua.AccessLevel.CurrentRead.mask | ua.AccessLevel.CurrentWrite.mask


def tag_node_id(path: str, namespace: int) -> ua.NodeId:
    """The NodeId of a tag's Variable or of a folder: its path as a string identifier."""
    return ua.NodeId(path, namespace)


def unit_id(code: str) -> int:
    """The EUInformation UnitId of a UNECE common code: its ASCII bytes, big-endian (Part 8 5.6.3)."""
    value = 0
    for character in code.upper():
        value = (value << 8) | ord(character)
    return value


def eu_information(unit: str) -> ua.EUInformation:
    """The EngineeringUnits of a catalogue unit; UnitId -1 where UNECE has no code for it."""
    known = _UNITS.get(unit)
    return ua.EUInformation(
        NamespaceUri=UNECE_NAMESPACE_URI,
        UnitId=unit_id(known.code) if known else -1,
        DisplayName=ua.LocalizedText(unit),
        Description=ua.LocalizedText(known.name if known else unit),
    )


def access_levels(descriptor: TagDescriptor) -> tuple[int, int]:
    """The AccessLevel and the UserAccessLevel of a tag (module docstring)."""
    node = _READ if descriptor.access == "none" else _READ_WRITE
    user = _READ_WRITE if descriptor.access == "operator" else _READ
    return node, user


def folder_paths(catalogue: Catalogue) -> tuple[str, ...]:
    """Every folder the tags need, parents before children, in catalogue order."""
    seen: dict[str, None] = {}
    for path in catalogue:
        chunks = path.split("/")[:-1]
        for depth in range(1, len(chunks) + 1):
            seen.setdefault("/".join(chunks[:depth]), None)
    return tuple(seen)


def address_space_items(catalogue: Catalogue, namespace: int) -> list[ua.AddNodesItem]:
    """The AddNodes items of the whole address space: folders, then each tag and its properties."""
    items = [_folder(path, namespace) for path in folder_paths(catalogue)]
    for descriptor in catalogue.values():
        items.append(_variable(descriptor, namespace))
        items.extend(_properties(descriptor, namespace))
    return items


def _parent_of(path: str, namespace: int) -> ua.NodeId:
    """The folder holding ``path``; the Objects folder for a top-level group."""
    parent = path.rpartition("/")[0]
    return tag_node_id(parent, namespace) if parent else _OBJECTS


def _folder(path: str, namespace: int) -> ua.AddNodesItem:
    """The AddNodes item of one folder."""
    name = path.rpartition("/")[2]
    attrs = ua.ObjectAttributes()
    attrs.DisplayName = ua.LocalizedText(name)
    attrs.Description = ua.LocalizedText(f"the bench's {path}/* tags")
    attrs.EventNotifier = 0
    return ua.AddNodesItem(
        ParentNodeId=_parent_of(path, namespace),
        ReferenceTypeId=ua.NodeId(ua.ObjectIds.Organizes),
        RequestedNewNodeId=tag_node_id(path, namespace),
        BrowseName=ua.QualifiedName(name, namespace),
        NodeClass=ua.NodeClass.Object,
        NodeAttributes=attrs,
        TypeDefinition=ua.NodeId(ua.ObjectIds.FolderType),
    )


def _type_definition(descriptor: TagDescriptor) -> int:
    """The VariableType of a tag: analog item for a ranged number, multi-state for an enumeration."""
    if descriptor.enum_strings:
        return ua.ObjectIds.MultiStateDiscreteType
    if descriptor.eu_range is not None:
        return ua.ObjectIds.AnalogItemType  # its EURange is mandatory, which a range gives
    return ua.ObjectIds.BaseDataVariableType


def _variable(descriptor: TagDescriptor, namespace: int) -> ua.AddNodesItem:
    """The AddNodes item of one tag's Variable, waiting for its first value from the bench."""
    name = descriptor.path.rpartition("/")[2]
    variant_type = VARIANT_TYPES[descriptor.data_type]
    attrs = ua.VariableAttributes()
    attrs.DisplayName = ua.LocalizedText(name)
    attrs.Description = ua.LocalizedText(descriptor.description)
    attrs.DataType = ua.NodeId(variant_type.value)  # the built-in types' DataType ids are their variant ids
    attrs.ValueRank = ua.ValueRank.Scalar
    attrs.ArrayDimensions = None
    attrs.Value = ua.Variant(None, ua.VariantType.Null)
    attrs.AccessLevel, attrs.UserAccessLevel = access_levels(descriptor)
    attrs.WriteMask = attrs.UserWriteMask = 0
    attrs.Historizing = False
    attrs.MinimumSamplingInterval = 0.0  # the bench publishes on change: any interval is served
    parent = _parent_of(descriptor.path, namespace)
    return ua.AddNodesItem(
        ParentNodeId=parent,
        ReferenceTypeId=ua.NodeId(ua.ObjectIds.Organizes),
        RequestedNewNodeId=tag_node_id(descriptor.path, namespace),
        BrowseName=ua.QualifiedName(name, namespace),
        NodeClass=ua.NodeClass.Variable,
        NodeAttributes=attrs,
        TypeDefinition=ua.NodeId(_type_definition(descriptor)),
    )


def _properties(descriptor: TagDescriptor, namespace: int) -> Iterator[ua.AddNodesItem]:
    """The standard properties of a tag: EngineeringUnits and EURange, or an enumeration's EnumStrings."""
    if descriptor.data_type in ("Boolean", "String"):
        return
    if descriptor.enum_strings:
        names = [ua.LocalizedText(text) for text in descriptor.enum_strings]
        yield _property(descriptor.path, "EnumStrings", ua.Variant(names, ua.VariantType.LocalizedText), namespace)
        return
    unit = ua.Variant(eu_information(descriptor.unit), ua.VariantType.ExtensionObject)
    yield _property(descriptor.path, "EngineeringUnits", unit, namespace, ua.ObjectIds.EUInformation)
    if descriptor.eu_range is not None:
        low, high = descriptor.eu_range
        span = ua.Variant(ua.Range(Low=low, High=high), ua.VariantType.ExtensionObject)
        yield _property(descriptor.path, "EURange", span, namespace, ua.ObjectIds.Range)


def _property(path: str, name: str, value: ua.Variant, namespace: int, data_type: int | None = None) -> ua.AddNodesItem:
    """The AddNodes item of a standard property (its browse name in namespace 0, as Part 8 defines it)."""
    attrs = ua.VariableAttributes()
    attrs.DisplayName = ua.LocalizedText(name)
    attrs.Description = ua.LocalizedText(name)
    attrs.DataType = ua.NodeId(data_type if data_type is not None else value.VariantType.value)
    attrs.Value = value
    attrs.ValueRank = ua.ValueRank.OneDimension if isinstance(value.Value, list) else ua.ValueRank.Scalar
    attrs.ArrayDimensions = [0] if isinstance(value.Value, list) else None
    attrs.AccessLevel = attrs.UserAccessLevel = _READ
    attrs.WriteMask = attrs.UserWriteMask = 0
    return ua.AddNodesItem(
        ParentNodeId=tag_node_id(path, namespace),
        ReferenceTypeId=ua.NodeId(ua.ObjectIds.HasProperty),
        RequestedNewNodeId=tag_node_id(f"{path}.{name}", namespace),
        BrowseName=ua.QualifiedName(name, 0),
        NodeClass=ua.NodeClass.Variable,
        NodeAttributes=attrs,
        TypeDefinition=ua.NodeId(ua.ObjectIds.PropertyType),
    )

