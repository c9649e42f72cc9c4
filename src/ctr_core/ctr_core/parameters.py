"""Checks of user-supplied settings (ROS node parameters, CLI options) that name the setting in
the error, so that a node can exit with one clear line. ROS-free: callers pass plain values."""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable

import numpy as np


class ParameterError(ValueError):
    """A setting has a value the program cannot run with; the message names it."""


def real(name: str, value: Any, minimum: float | None = None, strict: bool = False,
         maximum: float | None = None) -> float:
    """A finite number, >= ``minimum`` (> when ``strict``) and <= ``maximum``.

    :raises ParameterError: not a finite number, or out of range
    """
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (number < minimum or (strict and number == minimum)):
        relation = ">" if strict else ">="
        raise ParameterError(f"{name} must be {relation} {minimum:g}, got {value!r}")
    if maximum is not None and number > maximum:
        raise ParameterError(f"{name} must be <= {maximum:g}, got {value!r}")
    return number


def real_option(name: str, minimum: float | None = None,
                strict: bool = False) -> Callable[[str], float]:
    """An ``argparse`` ``type`` that checks a command-line number as :func:`real` does and
    turns its error into a usage error."""

    def parse(text: str) -> float:
        try:
            return real(name, text, minimum, strict)
        except ParameterError as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    return parse


def integer(name: str, value: Any, minimum: int | None = None) -> int:
    """An integer, >= ``minimum``.

    :raises ParameterError: not an integer, or below ``minimum``
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ParameterError(f"{name} must be >= {minimum}, got {value!r}")
    return int(value)


def boolean(name: str, value: Any) -> bool:
    """True or false (a ROS boolean, not a string or a number).

    :raises ParameterError: anything else
    """
    if not isinstance(value, bool):
        raise ParameterError(f"{name} must be true or false, got {value!r}")
    return value


def vector(name: str, value: Any, size: int) -> np.ndarray:
    """``size`` finite numbers.

    :raises ParameterError: another length, or a value that is not a finite number
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} must be {size} finite numbers, got {value!r}")
    return array


def choice(name: str, value: Any, options: tuple[str, ...] | list[str]) -> str:
    """One of ``options``.

    :raises ParameterError: anything else
    """
    if value not in options:
        raise ParameterError(f"{name} must be one of {', '.join(options)}; got {value!r}")
    return str(value)
