"""Child processes that do not outlive their parent (Linux ``PR_SET_PDEATHSIG``)."""

from __future__ import annotations

import ctypes
import signal

try:  # loaded at import, not in a forked child (nothing to load between fork and exec)
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:
    _LIBC = None
PR_SET_PDEATHSIG = 1


def die_with_parent(signum: int = signal.SIGTERM) -> None:
    """Have the kernel send ``signum`` to this process when the thread that started it exits,
    even by SIGKILL. Safe between fork and exec (no import, no allocation); a no-op where
    ``prctl`` is missing.

    :param signum: the signal to receive
    """
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, int(signum))
