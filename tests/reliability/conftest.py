"""The reliability suite shares the helpers of ``tests/`` (``rosutil``) and writes policies
through ``ctr_training.export``.

``tests/`` has no ``__init__.py``, so pytest (prepend import mode) puts only this folder on
``sys.path`` for the modules here: add ``tests/`` too.
"""

from __future__ import annotations

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))
