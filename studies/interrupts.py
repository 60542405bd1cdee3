"""Ctrl-C while a command runs: recorded when it arrives, and raised again at the next progress point.

Python raises KeyboardInterrupt wherever the main thread is when SIGINT arrives; inside a garbage-collection
callback or a ``__del__`` (JAX's buffer collector, for one) it is printed and dropped, and the command would run on.
The command line's SIGINT handler therefore also records the signal here, and every long loop's progress callback
calls :func:`raise_if_interrupted`, so that a dropped interrupt still stops the work within one progress step.
"""

from __future__ import annotations

#: The SIGINTs received while a command runs (the command line's handler appends; :func:`reset` empties it).
RECEIVED: list[int] = []


def record(signum: int) -> None:
    """Note a received SIGINT."""
    RECEIVED.append(signum)


def reset() -> None:
    """Forget the interrupts of an earlier command (the command line calls it before each command)."""
    RECEIVED.clear()


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt when a SIGINT arrived: a progress point's check that no interrupt was dropped."""
    if RECEIVED:
        raise KeyboardInterrupt
