"""Where a figure comes from: the code's commit, the actor's and the training config's hashes.

An evaluation that names a policy folder alone cannot be traced once the folder changes; these
hashes and the commit can. ROS-free, no dependencies beyond the standard library (git is
asked when the code lives in a checkout).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

SOURCE_ROOT = Path(__file__).resolve().parents[3]  # the checkout, when run from one


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def canonical_sha256(data: Any) -> str:
    """SHA-256 (hex) of the canonical JSON of ``data`` (sorted keys, no spaces): equal
    settings give equal hashes whatever their order or formatting."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def code_state(root: Path = SOURCE_ROOT) -> dict[str, Any]:
    """The commit of the code that runs and whether the checkout has uncommitted changes to
    tracked files; both None outside a git checkout (an installed package)."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                 "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit.stdout.strip(), "dirty": bool(status.stdout.strip())}


def policy_provenance(folder: str | Path, metadata: dict[str, Any]) -> dict[str, Any]:
    """What identifies an exported policy: its actor's hash, and from its ``policy.json`` the
    hash of the training config (``source.config_sha256``, else the hash of the stored config),
    the training seed and the commit it was trained at (None where the export does not say)."""
    source = metadata.get("source") or {}
    config = source.get("config")
    config_sha256 = source.get("config_sha256")  # the training config's own hash
    if config_sha256 is None and config is not None:  # an export that did not record it
        config_sha256 = canonical_sha256(config)
    return {
        "actor_sha256": file_sha256(Path(folder) / "actor.safetensors"),
        "train_config_sha256": config_sha256,
        "train_seed": None if config is None else config.get("seed"),
        "train_commit": source.get("git_commit"),
    }
