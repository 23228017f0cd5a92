"""The controller's retain file: what is kept, what is refused, and that a write never leaves half a file."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from protocol.tag_table import default_catalogue
from server_controller._server_retain import MAX_FILE_BYTES, RetainWriter, load_retained, save_retained

CATALOGUE = default_catalogue()
VALUES = {"op/lever": -100.0, "op/mode": 1, "ctrl/port/engine_signal": 43.0, "ctrl/stbd/engine_signal": 44.0}


def test_saved_values_load_back_within_the_age_limit(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    save_retained(path, VALUES, now=1000.0)
    assert load_retained(path, CATALOGUE, now=1030.0, max_age_s=60.0) == VALUES
    assert not path.with_name("r.json.tmp").exists()


@pytest.mark.parametrize("now", [1061.0, 999.0])
def test_a_file_too_old_or_from_the_future_is_ignored(tmp_path: Path, now: float) -> None:
    path = tmp_path / "r.json"
    save_retained(path, VALUES, now=1000.0)
    assert load_retained(path, CATALOGUE, now=now, max_age_s=60.0) == {}


@pytest.mark.parametrize("text", ["", "{", "[]", '{"time": "x", "values": {}}', '{"values": {}}', "\\xff"])
def test_a_file_that_cannot_be_read_is_ignored(tmp_path: Path, text: str) -> None:
    path = tmp_path / "r.json"
    path.write_text(text)
    assert load_retained(path, CATALOGUE, now=0.0, max_age_s=60.0) == {}


def test_values_that_do_not_fit_their_tags_and_tags_not_retained_are_dropped(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    bad = {"op/lever": 500.0, "op/mode": "fast", "field/ship/speed": 3.0, "op/rudder": 10.0}
    path.write_text(json.dumps({"time": 0.0, "values": bad}))
    assert load_retained(path, CATALOGUE, now=1.0, max_age_s=60.0) == {"op/rudder": 10.0}


def test_no_file_is_nothing_retained(tmp_path: Path) -> None:
    assert load_retained(tmp_path / "none.json", CATALOGUE, now=0.0, max_age_s=60.0) == {}


def test_a_crash_stop_under_way_is_retained_and_taken_up_on_its_sides_only(tmp_path: Path) -> None:
    import math

    from server_controller._server_control import crash_stop_pitch, retained_values

    tags = {**VALUES, "ctrl/port/logic": 2, "ctrl/port/pitch_setpoint": 0.36, "ctrl/stbd/logic": 0, "ctrl/stbd/pitch_setpoint": -0.9}
    kept = retained_values(lambda path: tags.get(path))
    path = tmp_path / "r.json"
    save_retained(path, kept, now=0.0)
    loaded = load_retained(path, CATALOGUE, now=1.0, max_age_s=60.0)
    assert loaded == tags
    port, stbd = crash_stop_pitch(loaded)
    assert port == 0.36 and math.isnan(stbd)  # starboard was under the standard logic
    assert all(math.isnan(x) for x in crash_stop_pitch({k: v for k, v in loaded.items() if k != "ctrl/port/pitch_setpoint"}))


def test_a_slam_start_under_way_is_taken_up_from_its_shaft_speed_setpoint_in_rev_per_s() -> None:
    import math

    from server_controller._server_control import crash_stop_pitch, slam_start_speed

    retained = {"ctrl/port/logic": 1, "ctrl/port/shaft_speed_setpoint": 120.0, "ctrl/stbd/logic": 1}
    port, stbd = slam_start_speed(retained)
    assert port == 2.0 and math.isnan(stbd)  # 120 rpm; starboard's setpoint was not kept
    assert all(math.isnan(x) for x in crash_stop_pitch(retained))


def test_the_retain_writer_keeps_the_newest_values_offered_and_writes_the_last_on_close(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    writer = RetainWriter(path)
    for lever in range(-100, 101):
        writer.offer({**VALUES, "op/lever": float(lever)}, now=1000.0 + lever)
    writer.close()
    assert load_retained(path, CATALOGUE, now=1101.0, max_age_s=60.0)["op/lever"] == 100.0
    assert not path.with_name("r.json.tmp").exists()


def test_a_file_nested_too_deep_or_too_large_is_ignored_without_a_crash(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    path.write_text('{"time": 0.0, "values": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert load_retained(path, CATALOGUE, now=1.0, max_age_s=60.0) == {}
    path.write_text(json.dumps({"time": 0.0, "values": VALUES, "pad": "x" * (MAX_FILE_BYTES + 1)}))
    assert load_retained(path, CATALOGUE, now=1.0, max_age_s=60.0) == {}


def test_a_link_planted_at_the_old_temporary_name_is_never_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    path = tmp_path / "r.json"
    path.with_name("r.json.tmp").symlink_to(victim)
    save_retained(path, VALUES, now=1000.0)
    assert victim.read_text() == "keep me"
    assert load_retained(path, CATALOGUE, now=1001.0, max_age_s=60.0) == VALUES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json", "r.json.tmp", "victim.txt"]  # no temporary left


def test_a_file_of_another_bench_or_ship_is_not_taken_however_fresh(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    save_retained(path, VALUES, now=1000.0, owner="bench sha256:aaaa")
    assert load_retained(path, CATALOGUE, now=1001.0, max_age_s=60.0, owner="bench sha256:aaaa") == VALUES
    assert load_retained(path, CATALOGUE, now=1001.0, max_age_s=60.0, owner="other sha256:aaaa") == {}
    assert load_retained(path, CATALOGUE, now=1001.0, max_age_s=60.0, owner="bench sha256:bbbb") == {}


def test_a_temporary_file_that_cannot_be_opened_leaves_no_descriptor_and_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "r.json"
    save_retained(path, VALUES, now=1000.0)
    refused: list[int] = []

    def refuse(handle: int, *args: object, **kwargs: object) -> object:
        refused.append(handle)
        raise OSError(errno.ENOMEM, "Cannot allocate memory")

    monkeypatch.setattr(os, "fdopen", refuse)
    save_retained(path, {**VALUES, "op/lever": 0.0}, now=1001.0)
    monkeypatch.undo()
    assert len(refused) == 1
    with pytest.raises(OSError) as closed:
        os.fstat(refused[0])
    assert closed.value.errno == errno.EBADF  # the descriptor mkstemp opened is closed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary left
    assert load_retained(path, CATALOGUE, now=1001.0, max_age_s=60.0) == VALUES  # the old file stands
    assert "not written: Cannot allocate memory" in caplog.text
