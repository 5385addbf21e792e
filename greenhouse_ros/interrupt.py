"""Ctrl-C that survives CasADi: IPOPT swallows an interrupt as a failed solve, so the CLI
remembers it and stops at the next step boundary."""

from __future__ import annotations

import signal
from types import FrameType, TracebackType


class Interruptible:
    """Context manager: SIGINT sets a flag (and raises as usual); check() raises if set."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: object = None

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        raise KeyboardInterrupt

    def __enter__(self) -> Interruptible:
        self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        signal.signal(signal.SIGINT, self._previous)  # type: ignore[arg-type]

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt
