"""Robot description: the shipped Table I robot, derived stiffness, validation messages."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from ctr_core import RobotDescriptionError, load_description, load_robot
from ctr_core.description import description_from_mapping

TABLE_I = {
    # precurvature 1/m, ID mm, OD mm, straight mm, curved mm, E GPa, G GPa
    "tube_1": (21.3, 0.7, 1.1, 431, 103, 6.4, 2.5),
    "tube_2": (13.1, 1.4, 1.8, 332, 113, 5.3, 2.2),
    "tube_3": (0.1, 2.0, 2.2, 10, 5, 4.7, 3.0),
}


def shipped_mapping() -> dict:
    text = (Path(__import__("ctr_core").__file__).parent / "robots" / "table1.yaml").read_text()
    return yaml.safe_load(text)


def test_default_robot_is_table_i() -> None:
    description = load_description()
    assert [tube.name for tube in description.tubes] == ["tube_1", "tube_2", "tube_3"]
    for tube in description.tubes:
        kappa, inner, outer, straight, curved, young, shear = TABLE_I[tube.name]
        assert tube.precurvature == kappa
        assert tube.inner_diameter == pytest.approx(inner * 1e-3)
        assert tube.outer_diameter == pytest.approx(outer * 1e-3)
        assert tube.straight_length == pytest.approx(straight * 1e-3)
        assert tube.curved_length == pytest.approx(curved * 1e-3)
        assert tube.youngs_modulus == pytest.approx(young * 1e9)
        assert tube.shear_modulus == pytest.approx(shear * 1e9)
        second_moment = math.pi * ((outer * 1e-3) ** 4 - (inner * 1e-3) ** 4) / 64
        assert tube.second_moment == pytest.approx(second_moment)
        assert tube.polar_moment == pytest.approx(2 * second_moment)
        assert tube.bending_stiffness == pytest.approx(young * 1e9 * second_moment)
        assert tube.torsional_stiffness == pytest.approx(shear * 1e9 * 2 * second_moment)


def test_load_robot_from_path_matches_default(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(shipped_mapping()))
    assert load_robot(path).description.tubes == load_robot().description.tubes
    assert load_description(path).digest() == load_description().digest()


def test_digest_changes_with_any_field() -> None:
    data = shipped_mapping()
    data["tubes"][1]["shear_modulus"] = 2.3e9
    assert description_from_mapping(data).digest() != load_description().digest()


@pytest.mark.parametrize("tube, field, value, message", [
    (0, "outer_diameter", 0.6e-3, "tube 1: field 'inner_diameter'"),
    (1, "youngs_modulus", -5.0e9, "tube 2: field 'youngs_modulus' must be positive"),
    (2, "shear_modulus", 0.0, "tube 3: field 'shear_modulus' must be positive"),
    (0, "straight_length", -0.1, "tube 1: field 'straight_length' must be >= 0"),
    (1, "curved_length", "long", "tube 2: field 'curved_length': expected a number"),
    (2, "precurvature", float("nan"), "tube 3: field 'precurvature': expected a finite"),
    (1, "inner_diameter", 1.0e-3, "tube_2: field 'inner_diameter' .* tubes are not nested"),
])
def test_invalid_field_names_tube_and_field(tube: int, field: str, value: object,
                                            message: str) -> None:
    data = copy.deepcopy(shipped_mapping())
    data["tubes"][tube][field] = value
    with pytest.raises(RobotDescriptionError, match=message):
        description_from_mapping(data)


def test_missing_and_unknown_fields() -> None:
    data = shipped_mapping()
    del data["tubes"][2]["curved_length"]
    with pytest.raises(RobotDescriptionError, match="tube 3: missing field 'curved_length'"):
        description_from_mapping(data)
    data = shipped_mapping()
    data["tubes"][0]["colour"] = "blue"
    with pytest.raises(RobotDescriptionError, match=r"tube 1: unknown field\(s\) \['colour'\]"):
        description_from_mapping(data)
    with pytest.raises(RobotDescriptionError, match="exactly 3 tubes"):
        description_from_mapping({"tubes": shipped_mapping()["tubes"][:2]})


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(RobotDescriptionError, match="cannot read"):
        load_description(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("tubes: [\n")
    with pytest.raises(RobotDescriptionError, match="not valid YAML"):
        load_description(broken)
    # The safe loader refuses arbitrary Python objects.
    evil = tmp_path / "evil.yaml"
    evil.write_text("!!python/object/apply:os.system ['echo unsafe']\n")
    with pytest.raises(RobotDescriptionError, match="not valid YAML"):
        load_description(evil)


def test_lengths_must_not_grow_outward() -> None:
    data = shipped_mapping()
    data["tubes"][2]["straight_length"] = 0.5
    with pytest.raises(RobotDescriptionError, match="tube_3: .* must not exceed the length"):
        description_from_mapping(data)
