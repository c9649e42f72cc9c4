"""The reliability suite shares the helpers of ``tests/`` (``rosutil``) and writes policies
through ``training/export.py``.

``tests/`` has no ``__init__.py``, so pytest (prepend import mode) puts only this folder on
``sys.path`` for the modules here: add ``tests/`` and ``training/`` too.
"""

from __future__ import annotations

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
for folder in (TESTS, TESTS.parent / "training"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
