"""Track files: the shipped ones load; every kind of bad field is one clear ConfigError."""

import copy

import pytest
import yaml

from racer.config import DATA_DIR
from racer.errors import ConfigError
from racer.track import load_track, shipped_tracks
from tests.conftest import DELETE, mutated

GOOD = yaml.safe_load((DATA_DIR / "tracks" / "demo.yaml").read_text())


def test_five_shipped_tracks_load():
    assert {"demo", "washington", "baltimore", "littleton", "austin"} <= set(shipped_tracks())
    for name in shipped_tracks():
        t = load_track(name)
        assert len(t.gates) >= 3 and t.altitude_m > 0


def test_austin_is_about_74_m_with_close_gates():
    t = load_track("austin")
    assert t.length_m == pytest.approx(74, abs=2)
    gaps = [((a.center_ned_m - b.center_ned_m)[:2] ** 2).sum() ** 0.5 for a, b in zip(t.gates, t.gates[1:])]
    assert max(gaps) < 12


def test_gate_frame_axes_follow_yaw():
    g = load_track("demo").gates[1]  # yaw 30 deg
    assert g.normal_ned[0] == pytest.approx(3**0.5 / 2)
    assert g.normal_ned[1] == pytest.approx(0.5)


def write(tmp_path, data):
    p = tmp_path / "track.yaml"
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def mutate(**changes):
    data = copy.deepcopy(GOOD)
    for path, value in changes.items():  # keys as gates__0__name: `mutated`'s dotted paths
        data = mutated(data, path.replace("__", "."), value)
    return data


@pytest.mark.parametrize(
    ("changes", "field", "expected"),
    [
        ({"altitude_m": DELETE}, "altitude_m", "missing"),
        ({"gate__inner_size_m": "wide"}, "gate.inner_size_m", "number"),
        ({"gate__outer_size_m": -3.0}, "gate.outer_size_m", "greater than 0"),
        ({"gates": []}, "gates", "at least 1"),
        ({"colour": "blue"}, "colour", "unknown key"),
        ({"gates__0__position_ned_m": [1.0, 2.0]}, "gates[0].position_ned_m", ""),
        ({"gates__1__name": "g1"}, "gates", "duplicate gate name"),
        ({"order": ["g1", "g9"]}, "", "unknown gate 'g9'"),
        ({"gate__inner_size_m": 4.0}, "gate", "outer_size_m must be larger"),
        ({"gate_position_error_m": -1.0}, "gate_position_error_m", "greater than or equal to 0"),
        ({"gate_yaw_error_deg": 120.0}, "gate_yaw_error_deg", "less than or equal to 90"),
    ],
)
def test_bad_field_names_file_field_and_expectation(tmp_path, changes, field, expected):
    path = write(tmp_path, mutate(**changes))
    with pytest.raises(ConfigError) as err:
        load_track(path)
    msg = str(err.value)
    assert msg.startswith(str(path))
    assert field in msg and expected in msg
    assert "\n" not in msg


def test_unreadable_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "name: x\ngates: [\n")
    with pytest.raises(ConfigError, match=r"line \d+.*unreadable YAML"):
        load_track(path)


def test_missing_file_and_unknown_name():
    with pytest.raises(ConfigError, match="file not found"):
        load_track("/nonexistent/track.yaml")
    with pytest.raises(ConfigError, match="shipped: .*austin"):
        load_track("no-such-track")


def test_a_track_declares_how_far_its_gates_may_be_off(tmp_path):
    assert load_track("austin").gate_position_error_m == 0.0  # a map is exact unless it says
    assert load_track(write(tmp_path, mutate(gate_position_error_m=2.5))).gate_position_error_m == 2.5
    assert load_track("austin").gate_yaw_error_deg == 0.0
    assert load_track(write(tmp_path, mutate(gate_yaw_error_deg=20.0))).gate_yaw_error_deg == 20.0
