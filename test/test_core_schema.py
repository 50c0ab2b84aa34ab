"""The schema layer: unknown keys, strict types, ranges, nesting and one-line errors naming the key."""

from dataclasses import dataclass, field
from typing import Annotated

import pytest
from pydantic import Field

from dmp_recognition import schema


@schema.section
@dataclass
class Inner:
    speed_threshold: Annotated[float, Field(gt=0, le=10)] = 0.05
    axes: tuple[float, float, float] = (0.0, 0.0, 1.0)


@schema.section
@dataclass
class Outer:
    name: str = "x"
    armed: bool = False
    count: Annotated[int, Field(ge=1)] = 3
    inner: Inner = field(default_factory=Inner)
    limit: float | None = None


def test_defaults_and_overrides():
    cfg = schema.validate(Outer, {"inner": {"speed_threshold": 0.1, "axes": [1, 0, 0]}})
    assert cfg.inner.speed_threshold == 0.1
    assert cfg.inner.axes == (1.0, 0.0, 0.0)
    assert cfg.count == 3 and cfg.armed is False
    assert schema.validate(Outer, None) == Outer()


@pytest.mark.parametrize(
    "data, key",
    [
        ({"inner": {"speed_treshold": 0.1}}, "robot.inner.speed_treshold"),
        ({"armed": "no"}, "robot.armed"),
        ({"count": "5"}, "robot.count"),
        ({"count": 0}, "robot.count"),
        ({"inner": {"speed_threshold": float("nan")}}, "robot.inner.speed_threshold"),
        ({"limit": float("inf")}, "robot.limit"),
        ({"inner": {"axes": [1, 2]}}, "robot.inner.axes"),
    ],
)
def test_errors_name_the_key_on_one_line(data, key):
    with pytest.raises(schema.ConfigError) as info:
        schema.validate(Outer, data, where="robot")
    msg = str(info.value)
    assert msg.startswith(key + ":") or msg.startswith(key + "."), msg
    assert "\n" not in msg


def test_non_mapping_is_an_error():
    with pytest.raises(schema.ConfigError, match="must be a mapping"):
        schema.validate(Outer, [1, 2], where="robot")


def test_load_yaml_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(schema.ConfigError, match="not valid YAML at line"):
        schema.load_yaml(bad)
    with pytest.raises(schema.ConfigError, match="no such file"):
        schema.load_yaml(tmp_path / "missing.yaml")
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n")
    with pytest.raises(schema.ConfigError, match="top level must be a mapping"):
        schema.load_yaml(lst)
    (tmp_path / "empty.yaml").write_text("")
    assert schema.load_yaml(tmp_path / "empty.yaml") == {}


def test_merge_is_deep_and_does_not_alias():
    base = {"a": {"b": 1, "c": [1]}, "d": 2}
    out = schema.merge(base, {"a": {"b": 5}})
    assert out == {"a": {"b": 5, "c": [1]}, "d": 2}
    out["a"]["c"].append(2)
    assert base["a"]["c"] == [1]


def test_exit_on_config_error(capsys):
    with pytest.raises(SystemExit) as info, schema.exit_on_config_error("prog"):
        schema.validate(Outer, {"bogus": 1})
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.strip() == "prog: error: bogus: unknown key (a typo? see the documented keys of this section)"
