"""Ship files: the packaged ships validate, a variant builds on its base, a bad chain is refused."""

from pathlib import Path

import pytest

from offline.shipfile import load_ship
from runtime.errors import UserError
from ships import GAS_TURBINE_SHIP, ShipFileError, default_ship_path, read_ship_data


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
