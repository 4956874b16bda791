"""The clock seam: every reading of elapsed time in ``core`` and ``canopen`` goes through here.

* :func:`monotonic` -- for deadlines and time-outs (``time.monotonic`` by default);
* :func:`perf_counter` -- for measuring how long something took (``time.perf_counter``);
* :func:`sleep` -- for pauses a loop times on this clock (``time.sleep``).

A test (or a simulation) puts another clock in: ``with clock.use(fake): ...`` (one callable for
both readings, or ``monotonic=``/``perf_counter=``/``sleep=`` separately), or :func:`install`,
which returns what was there so that it can be put back.  The change is process-wide, like the
time it stands for: every thread reads the installed clock.  Nothing patches the ``time``
module.  Calendar time (``time.time``, file modification times) is not elapsed time and does not
go through here; nor do the waits on ``threading`` events and queues, which are real time.

It lives in ``canopen`` (standard library only) because ``core`` imports ``canopen`` and never
the other way round; ``core`` takes it from here.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Callable, Iterator, NamedTuple

Reading = Callable[[], float]


class Clocks(NamedTuple):
    monotonic: Reading
    perf_counter: Reading
    sleep: Callable[[float], None]


REAL = Clocks(time.monotonic, time.perf_counter, time.sleep)
_now = REAL


def monotonic() -> float:
    """The installed monotonic clock's reading (seconds)."""
    return _now.monotonic()


def perf_counter() -> float:
    """The installed performance counter's reading (seconds)."""
    return _now.perf_counter()


def sleep(seconds: float) -> None:
    """Pause ``seconds`` on the installed clock."""
    _now.sleep(seconds)


def current() -> Clocks:
    """The clocks installed now."""
    return _now


def install(clocks: Clocks) -> Clocks:
    """Install ``clocks`` (a :class:`Clocks`; ``REAL`` puts the real clock back); returns the previous ones."""
    global _now
    if not isinstance(clocks, Clocks) or not all(callable(c) for c in clocks):
        raise TypeError("install() takes a Clocks of three callables")
    previous, _now = _now, clocks
    return previous


@contextmanager
def use(reading: Reading | None = None, *, monotonic: Reading | None = None, perf_counter: Reading | None = None,
        sleep: Callable[[float], None] | None = None) -> Iterator[Clocks]:
    """Within the block, ``reading`` (or the ones given by name) stands for the clock; the rest stay."""
    base = _now
    clocks = Clocks(monotonic or reading or base.monotonic, perf_counter or reading or base.perf_counter,
                    sleep or base.sleep)
    previous = install(clocks)
    try:
        yield clocks
    finally:
        install(previous)
