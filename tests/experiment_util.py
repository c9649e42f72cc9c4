"""What the experiment tests share: the specs' paths and ``ctr-experiment`` run as a user
would."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = ROOT / "training" / "experiments"
SMOKE = EXPERIMENTS / "smoke.yaml"
BIN = Path(sys.executable).parent


def experiment(*arguments: str, timeout: float = 600,
               environment: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "ctr-experiment"), *arguments], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=environment)
