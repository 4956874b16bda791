"""Drive telemetry: demanded and actual position and velocity over time, and the following
error, per drive (CiA 402: 6062h/6064h position demand/actual, 606Bh/606Ch velocity
demand/actual, 60F4h following error).

:class:`DriveTelemetry` keeps bounded series per node and writes them as CSV; samples come
from wherever the caller reads them (a simulated drive's :meth:`~canopen.devices.SimulatedDrive.telemetry`,
or the actual positions of a live feed, where the demand is unknown and left empty)::

    tel = DriveTelemetry([1, 2, 3])
    tel.add(0.025, 1, demand_position=120, actual_position=118, demand_velocity=4000, actual_velocity=3900)
    tel.add_positions(0.050, {1: 240, 2: -35, 3: 0})          # actual positions only
    tel.write_csv("trace-telemetry.csv")
"""
from __future__ import annotations

import collections
import csv
import io
import math
import os
import threading

from . import clock, files
from .errors import CanOpenError
from .script_lexer import quote

#: the CSV's columns
FIELDS = ("time_s", "node", "demand_position", "actual_position", "demand_velocity", "actual_velocity",
          "following_error")
_SERIES = FIELDS[2:]


class DriveTelemetry:
    """Series per node: ``time_s`` and the FIELDS after ``node`` (None where unknown).  At most
    ``maxlen`` samples per node are kept (the oldest go first)."""

    def __init__(self, nodes=(), maxlen: int = 100_000):
        self.maxlen = int(maxlen)
        self._lock = threading.Lock()          # a sampler thread adds while the GUI reads
        self._data: dict[int, dict[str, collections.deque]] = {}
        self._last: dict[int, tuple[float, float]] = {}
        for n in nodes:
            self._series(n)

    def _series(self, node: int) -> dict[str, collections.deque]:
        s = self._data.get(node)
        if s is None:
            s = self._data[node] = {k: collections.deque(maxlen=self.maxlen) for k in ("time_s",) + _SERIES}
        return s

    @property
    def nodes(self) -> list[int]:
        return sorted(self._data)

    def __len__(self) -> int:
        with self._lock:
            return sum(len(s["time_s"]) for s in self._data.values())

    def clear(self) -> None:
        for s in self._data.values():
            for d in s.values():
                d.clear()
        self._last.clear()

    def add(self, t: float, node: int, *, demand_position=None, actual_position=None, demand_velocity=None,
            actual_velocity=None, following_error=None) -> None:
        """One sample of ``node`` at ``t`` seconds; the following error defaults to demand - actual."""
        if following_error is None and demand_position is not None and actual_position is not None:
            following_error = demand_position - actual_position
        with self._lock:
            s = self._series(node)
            s["time_s"].append(float(t))
            for key, value in zip(_SERIES, (demand_position, actual_position, demand_velocity, actual_velocity,
                                            following_error)):
                s[key].append(None if value is None else float(value))

    def add_positions(self, t: float, positions: dict[int, float]) -> None:
        """Actual positions only (a live feed): the actual velocity from the previous sample."""
        for node, pos in positions.items():
            last = self._last.get(node)
            vel = (pos - last[1]) / (t - last[0]) if last is not None and t > last[0] else None
            self._last[node] = (t, pos)
            self.add(t, node, actual_position=pos, actual_velocity=vel)

    def series(self, node: int, key: str) -> tuple[list[float], list[float]]:
        """``(times, values)`` of one series, the unknown values left out."""
        with self._lock:
            s = self._data.get(node)
            if s is None:
                return [], []
            pairs = [(t, v) for t, v in zip(s["time_s"], s[key]) if v is not None]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    def max_following_error(self, node: int) -> float | None:
        _, values = self.series(node, "following_error")
        return max((abs(v) for v in values), default=None)

    def rows(self):
        """Every sample as a row of FIELDS, by time, then node."""
        out = []
        with self._lock:
            for node, s in self._data.items():
                for i, t in enumerate(s["time_s"]):
                    out.append((t, node) + tuple(s[k][i] for k in _SERIES))
        out.sort(key=lambda r: (r[0], r[1]))
        return out

    def csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(FIELDS)
        for r in self.rows():
            w.writerow([f"{r[0]:.4f}", r[1]] + ["" if v is None or (isinstance(v, float) and math.isnan(v))
                                               else f"{v:.6g}" for v in r[2:]])
        return buf.getvalue()

    def write_csv(self, path) -> str:
        """Write the CSV to ``path`` (a new file, or one the user chose to replace) by the one
        output rule (``canopen.files``): atomically (a failure leaves the old file), a symbolic
        link's target written (the link stays), a device, FIFO, socket or folder refused.  Any
        refusal or failure is a CanOpenError naming the path; returns the path written."""
        path = os.fspath(path)
        try:
            real = files.atomic_write(path, self.csv_text().encode("utf-8"), what="telemetry file")
        except OSError as exc:
            raise CanOpenError(f"cannot write telemetry to {quote(path, 200)}: {exc.strerror or exc}") from None
        return str(real)


class TelemetrySampler:
    """Every ``period`` seconds (a thread), ``read()`` -> ``{node: (demand position, actual
    position, demand velocity, actual velocity)}`` into ``telemetry``, timed from the start."""

    def __init__(self, read, telemetry: DriveTelemetry, period: float = 0.01):
        self.read, self.telemetry, self.period = read, telemetry, float(period)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="drive-telemetry", daemon=True)

    def start(self) -> "TelemetrySampler":
        self._t0 = clock.monotonic()
        self._thread.start()
        return self

    def _loop(self) -> None:
        while True:
            stopping = self._stop.wait(self.period)     # stopping: one last reading, the end of the run
            try:
                values = self.read()
            except Exception:  # noqa: BLE001 - the drives went away under us: the run is over
                return
            t = clock.monotonic() - self._t0
            for n, (dp, ap, dv, av) in values.items():
                self.telemetry.add(t, n, demand_position=dp, actual_position=ap, demand_velocity=dv,
                                   actual_velocity=av)
            if stopping:
                return

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)


def default_csv_path(trace: str | None, directory: str | None = None) -> str:
    """Beside the trace: ``run.asc`` -> ``run-telemetry.csv``; without one ``telemetry.csv`` in
    ``directory`` (default: the current one)."""
    if trace:
        stem, _ = os.path.splitext(trace)
        return stem + "-telemetry.csv"
    return os.path.join(directory or os.getcwd(), "telemetry.csv")
