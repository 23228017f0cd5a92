"""The map of controller --external (pure): the file checked against the catalogue, the scaling, the values across."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest
from asyncua import ua

from opcua_gateway._plc_map import UNITS, Scaling, fits, load_plc_map, parse_node_id, value_codec
from opcua_gateway.external import bench_status
from opcua_gateway.plc import DEMO_MAP, NAMESPACE_URI, plc_variables
from protocol.status import StatusCode
from protocol.tag_table import PLANT_COMMANDS, default_catalogue
from runtime.errors import UserError

CATALOGUE = default_catalogue()
COMMANDS = "".join(
    f'[[output]]\ntag = "{path}"\nnode = "ns=2;s=Out.{i}"\n\n' for i, path in enumerate(PLANT_COMMANDS)
)  # the least map the bench takes: the plant's four commands


def _map(tmp_path: Path, text: str, commands: bool = True) -> Path:
    path = tmp_path / "plc.toml"
    path.write_text(textwrap.dedent(text) + ("\n" + COMMANDS if commands else ""))
    return path


def _refused(tmp_path: Path, text: str, commands: bool = True) -> str:
    path = _map(tmp_path, text, commands)
    with pytest.raises(UserError) as caught:
        load_plc_map(path, CATALOGUE)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"map {path}: "), message
    return message


def test_the_demo_map_names_the_demo_plcs_variables_with_its_scaling() -> None:
    plc_map = load_plc_map(DEMO_MAP, CATALOGUE)
    names = {f"nsu={NAMESPACE_URI};s=DemoPLC.{v.name}" for v in plc_variables()}
    assert {e.node for e in (*plc_map.inputs, *plc_map.outputs)} <= names
    assert plc_map.heartbeat is not None and plc_map.heartbeat.node in names
    assert set(PLANT_COMMANDS) <= {e.path for e in plc_map.outputs}
    scaling = {e.path: e.scaling for e in (*plc_map.inputs, *plc_map.outputs)}
    assert scaling["op/lever"].to_node(100.0) == pytest.approx(27648.0)
    assert scaling["op/lever"].to_node(-100.0) == pytest.approx(-27648.0)
    assert scaling["field/port/shaft_speed"].to_node(120.0) == pytest.approx(2.0)  # rpm -> rev/s
    assert scaling["field/stbd/engine_torque"].to_node(250.0) == pytest.approx(250_000.0)  # kN m -> N m
    assert scaling["ctrl/port/engine_signal"].to_tag(0.42) == pytest.approx(42.0)  # a fraction -> %
    assert scaling["ctrl/stbd/shaft_speed_setpoint"].to_tag(2.0) == pytest.approx(120.0)
    assert scaling["op/mode"] == Scaling()
    assert plc_map.exchange == "subscription" and plc_map.timeout_s > 0


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ('[[input]]\ntag = "field/port/shaft_sped"\nnode = "ns=2;s=X"', "input 1: no tag 'field/port/shaft_sped' in the bench's catalogue"),
        ('[[input]]\ntag = "ctrl/port/logic"\nnode = "ns=2;s=X"', "input 1 (ctrl/port/logic): ctrl/* tags are the PLC's outputs"),
        ('[[output]]\ntag = "op/lever"\nnode = "ns=2;s=X"', "output 1 (op/lever): an output is a ctrl/* tag"),
        ('[[output]]\ntag = "ctrl/port/engine_signal"\nnode = "ns=2;s=Y"', "the tag ctrl/port/engine_signal is already output 1"),
        ('[[input]]\ntag = "op/lever"\nnode = "ns=2;s=Out.0"', "the node ns=2;s=Out.0 is already input 1 (op/lever)'s"),
        ('[[input]]\ntag = "op/lever"\nnode = "PLC.Lever"', "input 1 (op/lever): 'PLC.Lever' is not an OPC UA NodeId"),
        ('[[input]]\ntag = "field/port/shaft_speed"\nnode = "ns=2;s=X"\nunit = "kn"', "unit 'kn' is not one field/port/shaft_speed (rpm) converts to: rpm, rev/s, rad/s, deg/s"),
        ('[[input]]\ntag = "field/port/pitch"\nnode = "ns=2;s=X"\nunit = "1"', "field/port/pitch's unit 'P/D' converts to no other"),
        ('[[input]]\ntag = "op/adaptive"\nnode = "ns=2;s=X"\nunit = "%"', "a unit is for a number; op/adaptive is a Boolean"),
        ('[[input]]\ntag = "op/lever"\nnode = "ns=2;s=X"\ninvert = true', "invert is for a Boolean tag; op/lever is a Double"),
        ('[[input]]\ntag = "diag/plant/step_count"\nnode = "ns=2;s=X"\nrange = [0, 100]', "range maps the tag's EU range, and diag/plant/step_count has none"),
        ('[[input]]\ntag = "op/lever"\nnode = "ns=2;s=X"\nrange = [5, 5]', "range [5, 5] spans nothing"),
        ('[[input]]\ntag = "op/lever"\nnode = "ns=2;s=X"\nrange = [0, 100]\nunit = "1"', "give one of unit, range and invert, not unit and range"),
        ('[[input]]\ntag = "op/lever"\nnode = "ns=2;s=X"\nscale = 2', "input.0.scale: not a known key"),
        ('[plc]\nexchange = "poll"', "plc.exchange: must be 'subscription' or 'read'"),
        ('[plc.heartbeat]\nnode = "Heartbeat"', "plc.heartbeat: 'Heartbeat' is not an OPC UA NodeId"),
    ],
)
def test_a_map_that_does_not_fit_the_bench_is_refused_in_one_line_naming_the_entry(tmp_path: Path, text: str, said: str) -> None:
    assert said in _refused(tmp_path, text)


def test_a_map_without_the_plants_commands_is_refused(tmp_path: Path) -> None:
    text = '[[output]]\ntag = "ctrl/port/engine_signal"\nnode = "ns=2;s=A"\n'
    said = _refused(tmp_path, text, commands=False)
    assert "no output for ctrl/port/pitch_command, ctrl/stbd/engine_signal, ctrl/stbd/pitch_command" in said
    assert "output: missing" in _refused(tmp_path, "[plc]\n", commands=False)


def test_a_file_that_is_not_a_map_is_refused(tmp_path: Path) -> None:
    assert "not a TOML file" in _refused(tmp_path, "[[input]\n", commands=False)
    with pytest.raises(UserError, match="cannot read it"):
        load_plc_map(tmp_path / "absent.toml", CATALOGUE)


def test_node_ids_by_index_and_by_namespace_uri() -> None:
    assert parse_node_id("ns=3;i=12") == ua.NodeId(12, 3)
    assert parse_node_id('ns=2;s="DB_Bench"."Lever"') == ua.NodeId('"DB_Bench"."Lever"', 2)
    by_uri = parse_node_id("nsu=urn:plc;s=In.Lever")
    assert by_uri.NamespaceUri == "urn:plc" and by_uri.Identifier == "In.Lever"
    with pytest.raises(ValueError, match="another server"):
        parse_node_id("srv=1;nsu=urn:plc;s=X")


def test_units_convert_within_their_dimension() -> None:
    assert UNITS["rpm"][1] / UNITS["rev/s"][1] == pytest.approx(1 / 60)
    assert UNITS["deg/s"][0] == UNITS["rad/s"][0] == UNITS["rpm"][0]
    assert UNITS["kn"][1] == pytest.approx(0.514444, rel=1e-5)
    assert UNITS["%"][1] / UNITS["1"][1] == 0.01


def _codec(tmp_path: Path, entry: str, variant: ua.VariantType, index: int = 0):  # noqa: ANN202
    plc_map = load_plc_map(_map(tmp_path, entry), CATALOGUE)
    return value_codec((*plc_map.inputs, *plc_map.outputs)[index], variant)


def test_values_go_to_the_nodes_type_scaled_and_come_back(tmp_path: Path) -> None:
    lever = _codec(tmp_path, '[[input]]\ntag = "op/lever"\nnode = "ns=2;s=L"\nrange = [-27648, 27648]', ua.VariantType.Int16)
    assert lever.to_node(100.0) == 27648 and lever.to_node(-50.0) == -13824 and lever.to_node(0.01) == 3
    assert lever.to_tag(13824) == pytest.approx(50.0)
    signal = _codec(tmp_path, '[[output]]\ntag = "ctrl/port/lever_ramped"\nnode = "ns=2;s=S"\nunit = "1"', ua.VariantType.Float, 0)
    assert signal.to_tag(0.25) == pytest.approx(25.0)
    assert signal.to_tag(1.5) is StatusCode.BadOutOfRange  # 150 %: outside the tag's -100..100
    assert signal.to_tag(math.nan) is StatusCode.BadOutOfRange
    assert signal.to_tag(None) is StatusCode.BadTypeMismatch and signal.to_tag([0.1]) is StatusCode.BadTypeMismatch
    trip = _codec(tmp_path, '[[input]]\ntag = "field/port/overspeed_trip"\nnode = "ns=2;s=T"\ninvert = true', ua.VariantType.Boolean)
    assert trip.to_node(True) is False and trip.to_node(False) is True
    alive = _codec(tmp_path, '[[input]]\ntag = "diag/ctrl/plant_alive"\nnode = "ns=2;s=A"', ua.VariantType.Byte)
    assert alive.to_node(True) == 1 and alive.to_node(False) == 0
    count = _codec(tmp_path, '[[input]]\ntag = "diag/ctrl/cycle_count"\nnode = "ns=2;s=C"', ua.VariantType.UInt16)
    assert count.to_node(70_000) == 65_535  # clipped to the node's type
    logic = _codec(tmp_path, '[[output]]\ntag = "ctrl/logic"\nnode = "ns=2;s=G"', ua.VariantType.Double, 0)
    assert logic.to_tag(2.0000001) == 2 and logic.to_tag(True) == 1
    assert logic.to_tag(7.0) is StatusCode.BadOutOfRange  # no such logic


def test_which_node_types_carry_which_tags() -> None:
    vt = ua.VariantType
    assert fits("Double", vt.Float) and fits("Double", vt.Int16) and not fits("Double", vt.Boolean)
    assert fits("Int32", vt.Boolean) and fits("Boolean", vt.UInt32) and not fits("Boolean", vt.Double)
    assert fits("String", vt.String) and not fits("String", vt.Int32) and not fits("Double", vt.String)


def test_a_node_of_the_wrong_type_is_said_with_what_the_tag_takes(tmp_path: Path) -> None:
    plc_map = load_plc_map(_map(tmp_path, '[[input]]\ntag = "op/lever"\nnode = "ns=2;s=L"'), CATALOGUE)
    with pytest.raises(ValueError, match=r"node ns=2;s=L is a String; op/lever is a Double \(takes Double, Float or an integer type\)"):
        value_codec(plc_map.inputs[0], ua.VariantType.String)


def test_a_plcs_status_codes_become_the_benchs() -> None:
    assert bench_status(0) is StatusCode.Good
    assert bench_status(0x808C0000) is StatusCode.BadSensorFailure
    assert bench_status(0x80310000 | 0x0400) is StatusCode.BadNoCommunication  # flag bits ignored
    assert bench_status(0x80FF0000) is StatusCode.Bad  # one the bench does not know: by its severity
    assert bench_status(0x40FF0000) is StatusCode.Uncertain
