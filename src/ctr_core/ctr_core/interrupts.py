"""Ctrl-C while compiled code runs: numba's dispatcher reports a KeyboardInterrupt raised
inside a compiled call (the signal handler runs in the first Python frame the call enters) as
a ``SystemError`` caused by it. The nodes treat that as the Ctrl-C it is."""

from __future__ import annotations


def interrupted(error: BaseException | None) -> bool:
    """Whether ``error`` is, or was caused by, a ``KeyboardInterrupt``.

    :param error: an exception (its ``__cause__`` / ``__context__`` chain is followed)
    :return: True if a KeyboardInterrupt is in the chain
    """
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False
