"""Parameter schema: loading ros__parameters files and clear errors for bad values."""
import pytest

from flightwind_ros.core.params import (ConfigError, Param, ParamSchema, check_multiple,
                                        check_positive_definite, fail, flatten, nest,
                                        read_ros_params, write_ros_params)


def _schema():
    def twr(v):
        if v["thrust_max_n"] / (v["mass_kg"] * 9.80665) < 1.2:
            fail("thrust_max_n", v["thrust_max_n"], "thrust-to-weight must be at least 1.2")

    def inertia(v):
        check_positive_definite("inertia_kg_m2", v["inertia_kg_m2"])

    def dt(v):
        check_multiple("control.dt_s", v["control.dt_s"], "plant.dt_s", v["plant.dt_s"])

    return ParamSchema("demo", [
        Param("mass_kg", 1.2, "mass", "kg", min=0.0, min_exclusive=True),
        Param("thrust_max_n", 25.0, "max thrust", "N", min=0.0),
        Param("inertia_kg_m2", [0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.04], "inertia", "kg m^2", length=9),
        Param("plant.dt_s", 0.001, "plant step", "s", min=1e-6, max=0.1),
        Param("control.dt_s", 0.004, "control step", "s", min=1e-6, max=1.0),
        Param("mode", "lqr", "controller", choices=("lqr", "pid")),
        Param("count", 3, "a count", min=1),
        Param("enabled", True, "switch"),
    ], checks=[twr, inertia, dt])


def test_defaults_validate():
    s = _schema()
    assert s.validate({}) == s.defaults()


def test_nested_file_roundtrip(tmp_path):
    s = _schema()
    path = tmp_path / "p.yaml"
    write_ros_params(path, {"mass_kg": 1.5, "plant.dt_s": 0.002, "control.dt_s": 0.004})
    values = s.load(path)
    assert values["mass_kg"] == 1.5 and values["plant.dt_s"] == 0.002
    assert nest(flatten({"a": {"b": 1}})) == {"a": {"b": 1}}


def test_node_sections_merge(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    mass_kg: 1.0\nquad_plant:\n  ros__parameters:\n    mass_kg: 2.0\n")
    assert read_ros_params(path, "quad_plant")["mass_kg"] == 2.0
    assert read_ros_params(path, "other")["mass_kg"] == 1.0


def test_int_to_float_is_accepted():
    assert _schema().validate({"mass_kg": 2})["mass_kg"] == 2.0


@pytest.mark.parametrize("values, key, words", [
    ({"mas_kg": 1.0}, "mas_kg", "unknown parameter"),
    ({"mass_kg": "heavy"}, "mass_kg", "expected float"),
    ({"mass_kg": -1.0}, "mass_kg", "in (0.0, inf]"),
    ({"mass_kg": 0.0}, "mass_kg", "in (0.0, inf]"),
    ({"mass_kg": float("nan")}, "mass_kg", "finite"),
    ({"count": 1.5}, "count", "expected int"),
    ({"enabled": 1}, "enabled", "expected bool"),
    ({"mode": "mpc"}, "mode", "one of"),
    ({"inertia_kg_m2": [1, 2, 3]}, "inertia_kg_m2", "got 3 elements"),
    ({"inertia_kg_m2": [0.02, 0.01, 0, 0, 0.02, 0, 0, 0, 0.04]}, "inertia_kg_m2", "symmetric"),
    ({"inertia_kg_m2": [-0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.04]}, "inertia_kg_m2", "positive definite"),
    ({"thrust_max_n": 12.0}, "thrust_max_n", "thrust-to-weight"),
    ({"control.dt_s": 0.0025}, "control.dt_s", "integer multiple"),
])
def test_bad_values_name_key_value_and_rule(values, key, words):
    with pytest.raises(ConfigError) as info:
        _schema().validate(values, source="vehicle.yaml")
    msg = str(info.value)
    assert info.value.key == key
    assert key in msg and words in msg and msg.startswith("vehicle.yaml:")


@pytest.mark.parametrize("text, words", [
    ("mass_kg: [1,\n", "not valid YAML"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("quad:\n  mass_kg: 1\n", "no 'ros__parameters'"),
])
def test_bad_files(tmp_path, text, words):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=words):
        _schema().load(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        _schema().load(tmp_path / "nope.yaml")
