"""Robot description: the tubes of a concentric tube robot, loaded from YAML and validated.

The description is pure data (SI units). :class:`ctr_core.robot.Robot` adds kinematics on top.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

TUBE_FIELDS = (
    "precurvature",
    "inner_diameter",
    "outer_diameter",
    "straight_length",
    "curved_length",
    "youngs_modulus",
    "shear_modulus",
)
NON_NEGATIVE_FIELDS = ("inner_diameter", "straight_length", "curved_length")
POSITIVE_FIELDS = ("outer_diameter", "youngs_modulus", "shear_modulus")
DEFAULT_ROBOT_FILE = "table1.yaml"


class RobotDescriptionError(ValueError):
    """A robot description file or mapping is malformed; the message names tube and field."""


@dataclass(frozen=True)
class Tube:
    """One pre-curved tube: a straight proximal section followed by a circular distal arc.

    :param name: label used in messages and joint names
    :param precurvature: curvature of the curved section (1/m), in the tube's material x-z plane
    :param inner_diameter: inner diameter (m)
    :param outer_diameter: outer diameter (m)
    :param straight_length: length of the straight section (m)
    :param curved_length: length of the curved distal section (m)
    :param youngs_modulus: Young's modulus E (Pa)
    :param shear_modulus: shear modulus G (Pa)
    """

    name: str
    precurvature: float
    inner_diameter: float
    outer_diameter: float
    straight_length: float
    curved_length: float
    youngs_modulus: float
    shear_modulus: float

    @property
    def length(self) -> float:
        """Overall tube length (m)."""
        return self.straight_length + self.curved_length

    @property
    def second_moment(self) -> float:
        """Area moment of inertia I = pi (OD^4 - ID^4) / 64 (m^4)."""
        return math.pi * (self.outer_diameter**4 - self.inner_diameter**4) / 64.0

    @property
    def polar_moment(self) -> float:
        """Polar moment J = 2 I (m^4)."""
        return 2.0 * self.second_moment

    @property
    def bending_stiffness(self) -> float:
        """E I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    @property
    def torsional_stiffness(self) -> float:
        """G J (N m^2)."""
        return self.shear_modulus * self.polar_moment


@dataclass(frozen=True)
class RobotDescription:
    """An ordered set of tubes, innermost (tube 1) first.

    :param name: robot label
    :param tubes: the tubes, innermost first
    """

    name: str
    tubes: tuple[Tube, ...]

    @property
    def n_tubes(self) -> int:
        return len(self.tubes)

    def array(self, field: str) -> np.ndarray:
        """One tube attribute (field or derived property) for every tube, as a float array."""
        return np.array([getattr(tube, field) for tube in self.tubes], dtype=float)

    def digest(self) -> str:
        """SHA-256 of the canonical description, to tie exported policies to this robot."""
        canonical = json.dumps(
            {"name": self.name, "tubes": [asdict(tube) for tube in self.tubes]}, sort_keys=True
        )
        return hashlib.sha256(canonical.encode()).hexdigest()


def _number(value: Any, where: str) -> float:
    # YAML 1.1 reads "6.4e9" (no exponent sign) as a string: accept numeric strings too.
    if isinstance(value, bool):
        raise RobotDescriptionError(f"{where}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RobotDescriptionError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise RobotDescriptionError(f"{where}: expected a finite number, got {value!r}")
    return number


def description_from_mapping(data: Any, source: str = "<mapping>") -> RobotDescription:
    """Build and validate a description from a parsed YAML mapping.

    :param data: mapping with ``name`` and a ``tubes`` list (innermost first)
    :param source: where the data came from, for error messages
    :return: the validated description
    :raises RobotDescriptionError: naming the offending tube and field
    """
    if not isinstance(data, dict):
        raise RobotDescriptionError(f"{source}: expected a mapping with 'tubes', got {data!r}")
    tubes_data = data.get("tubes")
    if not isinstance(tubes_data, list) or len(tubes_data) != 3:
        raise RobotDescriptionError(
            f"{source}: 'tubes' must be a list of exactly 3 tubes (innermost first)"
        )
    tubes = [_tube(tube_data, index, source) for index, tube_data in enumerate(tubes_data)]
    _check_nesting(tubes, source)
    return RobotDescription(name=str(data.get("name", Path(source).stem)), tubes=tuple(tubes))


def _tube(tube_data: Any, index: int, source: str) -> Tube:
    """One tube of a description, its fields checked one by one."""
    where = f"{source}: tube {index + 1}"
    if not isinstance(tube_data, dict):
        raise RobotDescriptionError(f"{where}: expected a mapping")
    unknown = sorted(set(tube_data) - set(TUBE_FIELDS) - {"name"})
    if unknown:
        raise RobotDescriptionError(f"{where}: unknown field(s) {unknown}")
    values = {}
    for field in TUBE_FIELDS:
        if field not in tube_data:
            raise RobotDescriptionError(f"{where}: missing field '{field}'")
        values[field] = _number(tube_data[field], f"{where}: field '{field}'")
    for field in NON_NEGATIVE_FIELDS + POSITIVE_FIELDS:
        # Zero is allowed where it is meaningful (a solid rod, a straight tube).
        if field in NON_NEGATIVE_FIELDS and values[field] < 0.0:
            raise RobotDescriptionError(
                f"{where}: field '{field}' must be >= 0, got {values[field]}")
        if field in POSITIVE_FIELDS and values[field] <= 0.0:
            raise RobotDescriptionError(
                f"{where}: field '{field}' must be positive, got {values[field]}")
    if values["straight_length"] + values["curved_length"] <= 0.0:
        raise RobotDescriptionError(
            f"{where}: field 'straight_length' + 'curved_length' must be positive")
    if values["precurvature"] < 0.0:
        raise RobotDescriptionError(
            f"{where}: field 'precurvature' must be >= 0 (the bending direction is the material"
            f" x axis), got {values['precurvature']}")
    if values["inner_diameter"] >= values["outer_diameter"]:
        raise RobotDescriptionError(
            f"{where}: field 'inner_diameter' ({values['inner_diameter']}) must be below "
            f"'outer_diameter' ({values['outer_diameter']})")
    return Tube(name=str(tube_data.get("name", f"tube_{index + 1}")), **values)


def _check_nesting(tubes: list[Tube], source: str) -> None:
    """Each tube fits inside the next and is no shorter than it."""
    for inner, outer in zip(tubes, tubes[1:]):
        if inner.outer_diameter >= outer.inner_diameter:
            raise RobotDescriptionError(
                f"{source}: {outer.name}: field 'inner_diameter' ({outer.inner_diameter}) must"
                f" exceed the outer_diameter of {inner.name} ({inner.outer_diameter}):"
                " tubes are not nested"
            )
        if outer.length > inner.length:
            # Eq. 4 (L_3 + beta_3 <= L_2 + beta_2 <= L_1 + beta_1 with beta_i <= 0 ordered)
            # has no solution at full extension otherwise.
            raise RobotDescriptionError(
                f"{source}: {outer.name}: field 'straight_length' + 'curved_length'"
                f" ({outer.length}) must not exceed the length of {inner.name} ({inner.length})"
            )


def load_description(path: str | Path | None = None) -> RobotDescription:
    """Read a robot description YAML (safe loader); ``None`` gives the shipped Table I robot.

    :param path: YAML file, or None for the default robot
    :return: the validated description
    :raises RobotDescriptionError: unreadable file or invalid field
    """
    if path is None:
        text = resources.files("ctr_core.robots").joinpath(DEFAULT_ROBOT_FILE).read_text()
        source = DEFAULT_ROBOT_FILE
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as error:  # unreadable, or not text
            raise RobotDescriptionError(f"{source}: cannot read robot file: {error}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise RobotDescriptionError(f"{source}: not valid YAML: {error}") from None
    return description_from_mapping(data, source)
