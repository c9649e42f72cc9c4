"""The settings that several layers share, each defined once: name, default, unit, bounds and a
one-line doc. The env constructor, the training config loader, the ROS nodes (their parameters
and ``ParameterDescriptor`` ranges) and ``ctr_stack.yaml`` all read them from here, so a
default cannot differ between layers.

| schema             | what it sets                                | read by                    |
|--------------------|---------------------------------------------|----------------------------|
| ``STEP_LIMITS``    | how far a joint command may move the robot  | env, sim node, controllers |
| ``SENSOR_NOISE``   | the simulated sensors' noise (the paper's)  | sim node, ``SensorNoise``  |
| ``ENV``            | the training env (``STEP_LIMITS`` included) | ``CTRReachEnv``, configs   |
| ``JACOBIAN``       | the damped least-squares baseline           | ``JacobianController``     |
| ``POLICY_RUNTIME`` | how a trained actor is run                  | ``PolicyRuntime``, node    |

``python -m ctr_core.settings`` prints them as the Markdown of ``docs/settings.md``.
Units are SI (m, rad, s) throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from ctr_core.curriculum import CurriculumKind
from ctr_core.joints import Representation
from ctr_core.parameters import ParameterError, boolean, choice, integer, real, vector

__all__ = ["Setting", "Schema", "STEP_LIMITS", "SENSOR_NOISE", "ENV", "JACOBIAN",
           "POLICY_RUNTIME", "ParameterError", "markdown"]

KINDS = ("real", "integer", "boolean", "choice", "text", "vector", "optional_real", "noise")


@dataclass(frozen=True)
class Setting:
    """One setting.

    :param name: its name in every layer (keyword argument, config key, ROS parameter)
    :param default: the one default
    :param doc: what it sets, in one line
    :param unit: SI unit, or "" for a pure number
    :param minimum: lower bound (numbers)
    :param maximum: upper bound (numbers)
    :param strict: the minimum itself is excluded
    :param kind: one of :data:`KINDS`; ``optional_real``: a number or None (a ROS parameter
        "" for None); ``noise``: ``None``, ``"paper"`` or a dict of stds (the env's option)
    :param choices: the allowed values of a ``choice``
    :param size: the length of a ``vector``
    """

    name: str
    default: Any
    doc: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    strict: bool = False
    kind: str = "real"
    choices: tuple[str, ...] = ()
    size: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"setting {self.name}: unknown kind {self.kind!r}")
        try:
            self.check(self.default)
        except ParameterError as error:  # a bug here, not a user's
            raise ValueError(f"setting {self.name}: its default is refused: {error}") from None

    def check(self, value: Any) -> Any:
        """The value as the program uses it (a float for ``real``, a str for ``choice``, ...).

        :raises ParameterError: a value of another type or out of bounds, naming the setting
        """
        name = self.name
        if self.kind in ("real", "optional_real"):
            if value is None and self.kind == "optional_real":
                return None
            if isinstance(value, (bool, np.bool_)) or not isinstance(
                    value, (int, float, np.integer, np.floating)):
                raise ParameterError(f"{name} must be a number, got {value!r}")
            return real(name, value, self.minimum, self.strict, self.maximum)
        if self.kind == "integer":
            number = integer(name, value, None if self.minimum is None else int(self.minimum))
            if self.maximum is not None and number > self.maximum:
                raise ParameterError(f"{name} must be <= {self.maximum:g}, got {value!r}")
            return number
        if self.kind == "boolean":
            return boolean(name, bool(value) if isinstance(value, np.bool_) else value)
        if self.kind == "choice":
            return choice(name, value, self.choices)
        if self.kind == "text":
            if not isinstance(value, str):
                raise ParameterError(f"{name} must be text, got {value!r}")
            return value
        if self.kind == "vector":
            return vector(name, value, self.size)
        return _checked_noise(name, value)

    @property
    def description(self) -> str:
        """The doc with its unit and bounds, as a ROS parameter describes it."""
        notes = [note for note in (self.unit, self.bounds_text) if note]
        return self.doc + (f" ({'; '.join(notes)})" if notes else "")

    @property
    def bounds_text(self) -> str:
        """The bounds in words ("> 0", "in [0, 1]", "one of a | b"), or ""."""
        if self.kind == "choice":
            return "one of " + " | ".join(self.choices)
        if self.minimum is None and self.maximum is None:
            return ""
        low = "" if self.minimum is None else f"{self.minimum:g}"
        if self.maximum is None:
            return f"{'>' if self.strict else '>='} {low}"
        if self.minimum is None:
            return f"<= {self.maximum:g}"
        return f"in {'(' if self.strict else '['}{low}, {self.maximum:g}]"


def _checked_noise(name: str, value: Any) -> Any:
    """The env's noise option: None, "none", "paper" or a dict of stds (m, rad), >= 0."""
    if value is None or value in ("none", "paper"):
        return value
    if isinstance(value, dict):
        fields = {"rotation", "extension", "tracking"}
        unknown = sorted(set(value) - fields)
        if unknown:
            raise ParameterError(f"{name}: unknown noise field(s) {unknown}; known: "
                                 f"{sorted(fields)}")
        return {key: SENSOR_NOISE[f"{key}_noise_std"].check(std) for key, std in value.items()}
    from ctr_core.simulation import SensorNoise  # here: ctr_core.simulation imports this

    if isinstance(value, SensorNoise):
        return value
    raise ParameterError(f"{name} must be none, paper or a mapping of stds, got {value!r}")


class Schema:
    """An ordered group of settings, looked up by name.

    :param title: what the group sets
    :param settings: its settings, or other schemas whose settings it includes
    """

    def __init__(self, title: str, *settings: "Setting | Schema") -> None:
        self.title = title
        flat: list[Setting] = []
        for item in settings:
            flat.extend(item if isinstance(item, Schema) else [item])
        self._settings = {setting.name: setting for setting in flat}
        if len(self._settings) != len(flat):
            raise ValueError(f"{title}: a setting named twice")

    def __iter__(self) -> Iterator[Setting]:
        return iter(self._settings.values())

    def __getitem__(self, name: str) -> Setting:
        return self._settings[name]

    def __contains__(self, name: object) -> bool:
        return name in self._settings

    @property
    def names(self) -> list[str]:
        return list(self._settings)

    def defaults(self) -> dict[str, Any]:
        """Every setting's default, by name."""
        return {name: setting.default for name, setting in self._settings.items()}

    def check(self, values: Mapping[str, Any], where: str = "") -> dict[str, Any]:
        """Every setting, checked: the given values over the defaults.

        :param where: what to name in an unknown-key error (e.g. a file and section)
        :raises ParameterError: an unknown name or a bad value
        """
        unknown = sorted(set(values) - set(self._settings))
        if unknown:
            prefix = f"{where}: " if where else ""
            raise ParameterError(f"{prefix}unknown setting(s) {unknown}; known: {self.names}")
        merged = self.defaults()
        merged.update(values)
        return {name: self._settings[name].check(value) for name, value in merged.items()}


STEP_LIMITS = Schema(
    "step limits: how far one joint command may move the robot",
    Setting("max_extension_step", 1e-3, "largest translation increment per substep", "m",
            0.0, strict=True),
    Setting("max_rotation_step", math.radians(5.0), "largest rotation increment per substep",
            "rad", 0.0, strict=True),
    Setting("substeps", 10, "increments per control step, each projected and solved; "
            "the authors' env applied its action 10 times", kind="integer", minimum=1),
)

SENSOR_NOISE = Schema(
    "sensor noise: zero-mean Gaussian, the paper's noise-induced set; 0 disables each",
    Setting("rotation_noise_std", math.radians(1.0), "rotation encoder noise std, 1 deg",
            "rad", 0.0),
    Setting("extension_noise_std", 1e-3 * math.radians(1.0),
            "extension encoder noise std, 1 deg through a gear ratio of 0.001", "m", 0.0),
    Setting("tracking_noise_std", 0.8e-3, "tip tracking noise std per axis, an EM tracker's", "m",
            0.0),
)

ENV = Schema(
    "the training env (CTRReach-v0)",
    Setting("representation", Representation.EGOCENTRIC.value, "joint representation of the "
            "observation", kind="choice", choices=tuple(kind.value for kind in Representation)),
    Setting("curriculum", CurriculumKind.DECAY.value, "goal-tolerance curriculum",
            kind="choice", choices=tuple(kind.value for kind in CurriculumKind)),
    Setting("initial_tolerance", 0.020, "goal tolerance at the start, delta(0)", "m", 0.0,
            strict=True),
    Setting("final_tolerance", 0.001, "goal tolerance after the curriculum, delta(N_ts)", "m",
            0.0, strict=True),
    Setting("curriculum_steps", 200_000, "curriculum length N_ts (env steps)",
            kind="integer", minimum=1),
    Setting("curriculum_step_scale", 1, "curriculum steps per env step: the number of "
            "vectorised envs, so that the schedule follows the total step count",
            kind="integer", minimum=1),
    Setting("noise", None, "sensor noise: none, paper (SENSOR_NOISE's defaults) or a mapping "
            "of rotation, extension, tracking stds", kind="noise"),
    Setting("resample_start", False, "start each episode at sampled joints; false: where "
            "the last one ended", kind="boolean"),
    Setting("reward_on_true_tip", False, "judge the reward on the true tip; the policy still "
            "sees the measured one", kind="boolean"),
    STEP_LIMITS,
)

JACOBIAN = Schema(
    "the damped least-squares baseline (controller:=jacobian)",
    Setting("gain", 0.5, "fraction of the tip error corrected per step", "", 0.0, 1.0,
            strict=True),
    Setting("damping", 1e-3, "damping lambda, in tip motion per normalised step", "m", 0.0,
            strict=True),
    Setting("difference_step", 0.05, "finite-difference step, as a fraction of each joint's "
            "step bound", "", 0.0, 1.0, strict=True),
)

POLICY_RUNTIME = Schema(
    "how a trained actor is run",
    Setting("goal_tolerance", 1e-3, "goal tolerance: success threshold and policy input", "m",
            0.0, strict=True),
    Setting("goal_distance_limit", None, "farthest goal the actor is shown, a nearer sub-goal "
            "on the way to a farther one; 0: no limit; none: the policy's own", "m", 0.0,
            kind="optional_real"),
)


def markdown(schemas: Iterable[Schema] = (STEP_LIMITS, SENSOR_NOISE, ENV, JACOBIAN,
                                          POLICY_RUNTIME)) -> str:
    """A Markdown table per schema: name, default, unit, bounds, doc (``docs/settings.md``)."""
    lines = ["# Settings", "",
             "Generated by `python -m ctr_core.settings` from `ctr_core.settings`, where each",
             "setting is defined once; the env, the training configs, the nodes' parameters and",
             "`ctr_stack.yaml` take these defaults (`tests/test_settings.py` checks it).", ""]
    for schema in schemas:
        lines += [f"## {schema.title[0].upper()}{schema.title[1:]}", "",
                  "| name | default | unit | bounds | what it sets |", "|---|---|---|---|---|"]
        for setting in schema:
            default = setting.default
            shown = f"{default:.10g}" if isinstance(default, float) else repr(default)
            cells = (f"`{setting.name}`", f"`{shown}`", setting.unit, setting.bounds_text,
                     setting.doc)
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(), end="")
