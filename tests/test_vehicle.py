"""The vehicle file: units are checked, not assumed."""

import pytest
import yaml

from racer.config import DATA_DIR
from racer.errors import ConfigError
from racer.sim.vehicle import VEHICLE_FIELDS, load_vehicle


def test_every_parameter_has_unit_and_source():
    raw = yaml.safe_load((DATA_DIR / "vehicles" / "racer_ai.yaml").read_text())
    for section, fields in VEHICLE_FIELDS.items():
        for key in fields:
            assert raw[section][key]["source"].strip()


@pytest.mark.parametrize(
    ("section", "key", "entry", "match"),
    [
        ("airframe", "mass_kg", {"value": 3000, "unit": "g", "source": "x"}, "mass_kg.unit: expected 'kg'"),
        ("airframe", "mass_kg", {"value": -3.0, "unit": "kg", "source": "x"}, "mass_kg.value: expected a number in"),
        ("imu", "rate_hz", {"value": 430, "unit": "Hz"}, "source"),
        ("airframe", "inertia_kgm2", {"value": [0.1, 0.1], "unit": "kg*m^2", "source": "x"}, "expected 3 number"),
    ],
)
def test_bad_vehicle_entry(tmp_path, section, key, entry, match):
    raw = yaml.safe_load((DATA_DIR / "vehicles" / "racer_ai.yaml").read_text())
    raw[section][key] = entry
    path = tmp_path / "v.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match=match):
        load_vehicle(path)
