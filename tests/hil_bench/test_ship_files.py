"""Ship files: the packaged ships validate, a variant builds on its base, a bad chain is refused."""

from pathlib import Path

import pytest

from offline.shipfile import load_ship
from runtime.errors import UserError
from ships import GAS_TURBINE_SHIP, ShipFileError, default_ship_path, installed_ships, read_ship_data


def test_every_packaged_ship_file_validates():
    for path in default_ship_path().parent.glob("*.toml"):
        ship = load_ship(path)
        assert ship.plant.prime_mover.selected.gear_ratio > 0


def test_gas_turbine_variant_takes_everything_else_from_its_base():
    base = load_ship()
    gt = load_ship(default_ship_path().parent / GAS_TURBINE_SHIP)
    assert base.plant.prime_mover.kind == "diesel" and gt.plant.prime_mover.kind == "gas_turbine"
    assert gt.plant.hull == base.plant.hull and gt.plant.propeller == base.plant.propeller
    assert gt.automation.combinator == base.automation.combinator
    assert gt.automation.limits.engine_torque_limit_nm < base.automation.limits.engine_torque_limit_nm
    # the automation's governor range is the gas turbine's
    rated = gt.plant.prime_mover.gas_turbine.rated_speed * 60
    assert gt.automation.speed_regulation.engine_rated_rpm == pytest.approx(rated)
    assert gt.automation.speed_regulation.gear_ratio == gt.plant.prime_mover.gas_turbine.gear_ratio


def test_a_base_chain_that_loops_is_a_clear_error(tmp_path: Path):
    (tmp_path / "a.toml").write_text('[ship]\nbase = "b.toml"\n')
    (tmp_path / "b.toml").write_text('[ship]\nbase = "a.toml"\n')
    with pytest.raises(ShipFileError, match="loops"):
        read_ship_data(tmp_path / "a.toml")


def test_a_missing_base_names_the_file(tmp_path: Path):
    (tmp_path / "a.toml").write_text('[ship]\nbase = "nowhere.toml"\n')
    with pytest.raises(UserError, match="nowhere.toml: not found"):
        load_ship(tmp_path / "a.toml")


def test_a_variant_overrides_only_what_it_states(tmp_path: Path):
    (tmp_path / "v.toml").write_text(
        f'[ship]\nname = "v"\nbase = "{default_ship_path()}"\n[plant.hull]\nlength_pp = 130.0\n'
    )
    v, base = load_ship(tmp_path / "v.toml"), load_ship()
    assert v.name == "v" and v.plant.hull.length_pp == 130.0
    assert v.plant.hull.beam == base.plant.hull.beam


def test_the_bench_roles_read_a_variant_through_its_base():
    from client_plant.runner import load_plant_config
    from server_controller.tag_server import load_automation

    path = default_ship_path().parent / GAS_TURBINE_SHIP
    assert load_plant_config(path).prime_mover.kind == "gas_turbine"
    assert load_automation(path) == load_ship(path).automation


@pytest.mark.parametrize("section, line, named", [
    ("plant.hull", "propeller_x = nan", "propeller_x"),
    ("plant.shaftline", "friction_static = inf", "friction_static"),
    ("plant.shaftline", "propeller_inertia = inf", "propeller_inertia"),
    ("plant.hull", "length_pp = 1e300", "length_pp"),
    ("plant.pitch_mechanism", "oil_bulk_modulus = -1e13", "oil_bulk_modulus"),
    ("automation.speed_regulation", "kp = 1e300", "kp"),
    ("automation.combinator.cruising", "pitch_ratio = [nan, -0.9, -0.9, -0.9, -0.9, -0.9, -0.9, -0.6878, -0.4755, "
     "-0.2633, -0.051, 0.3117, 0.6745, 1.0373, 1.4, 1.4, 1.4, 1.4, 1.4, 1.4, 1.4]", "pitch_ratio"),
])
def test_a_number_that_is_not_finite_or_beyond_any_ship_is_one_line_naming_the_field(tmp_path: Path, section, line, named):
    ship = tmp_path / "bad.toml"
    ship.write_text(f'[ship]\nbase = "{default_ship_path()}"\n[{section}]\n{line}\n')
    with pytest.raises(UserError) as err:
        load_ship(ship)
    message = str(err.value)
    assert named in message and section.split(".")[0] in message and "\n" not in message


def test_what_is_not_a_ship_file_is_refused_before_it_is_read_whole(tmp_path: Path):
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00\x01 not text")
    (tmp_path / "device.toml").write_text('[ship]\nbase = "/dev/zero"\n')
    (tmp_path / "huge.toml").write_text("# padding\n" * 200_000)  # 2 MB of comments
    for name, why in (("binary.toml", "not UTF-8 text"), ("device.toml", "/dev/zero: not a regular file"),
                      ("huge.toml", "larger than 1024 KiB")):
        with pytest.raises(UserError, match=why):
            load_ship(tmp_path / name)


@pytest.mark.parametrize("name", ["frigate_gt", "frigate_gt.toml"])
def test_an_installed_ship_is_found_by_name_from_any_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    monkeypatch.chdir(tmp_path)
    path, data = read_ship_data(name)
    assert path == default_ship_path().parent / GAS_TURBINE_SHIP and data["plant"]["prime_mover"]["kind"] == "gas_turbine"


def test_a_file_of_that_name_in_the_working_folder_wins_and_a_path_is_a_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "frigate.toml").write_text('[ship]\nname = "mine"\n')
    assert read_ship_data("frigate.toml")[1]["ship"]["name"] == "mine"
    with pytest.raises(ShipFileError) as missing:
        read_ship_data("elsewhere/frigate_gt.toml")  # a folder in it: a path only
    assert "not found (a path, or an installed ship: frigate, frigate_gt; hil-bench ships lists them)" in str(missing.value)


def test_hil_bench_ships_lists_the_installed_ships(capsys: pytest.CaptureFixture[str]) -> None:
    from hil_bench.cli import main

    assert main(["ships"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:2]] == ["frigate", "frigate_gt"]
    assert "gas-turbine drive (on frigate)" in lines[1] and "--ship NAME" in lines[-1]
    assert [ship.name for ship in installed_ships()] == ["frigate", "frigate_gt"]
