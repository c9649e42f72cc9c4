"""Linter (as ROS packages do): flake8 with the ROS line length of 99."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_flake8_clean() -> None:
    paths = [str(ROOT / name) for name in ("src", "training", "tests", "benchmarks", "tools")]
    result = subprocess.run([sys.executable, "-m", "flake8", "--max-line-length", "99",
                             "--exclude", "__pycache__", *paths],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
