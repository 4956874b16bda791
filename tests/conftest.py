"""Test-wide settings and checks.

Qt widgets are tested on a real X server started by pytest-xvfb (the OpenGL view needs one:
the ``offscreen`` platform cannot create a QOpenGLWidget).  Tests of ``core`` and ``canopen``
never import Qt.

Every package the project requires (``[project] dependencies`` and the ``test`` extra of
pyproject.toml) is imported normally by the tests: a missing one is a failure, never a skip.
``pytest.importorskip`` of a required package fails, and so does a test module that skips as a
whole because something could not be imported.

``fake_clock`` puts a clock that advances a fixed tick per reading into the clock seam
(``canopen.clock``: ``monotonic()`` and ``perf_counter()`` of every module of ``core`` and
``canopen``): time limits become deterministic (a number of readings), so a test of a time limit
does not depend on the machine's speed or load.  The ``time`` module itself is not patched.
"""
from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ.setdefault("PYQTGRAPH_QT_LIB", "PySide6")

ROOT = Path(__file__).resolve().parents[1]
_real_monotonic = time.monotonic  # for wait_until, whatever fake_clock does

# distribution name -> import name, where they differ (the rest: lower case, "-" -> "_")
_IMPORT_NAMES = {"pyside6-essentials": "PySide6", "pyside6": "PySide6", "pyopengl": "OpenGL",
                 "python-can": "can", "pytest-qt": "pytestqt"}


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def required_modules() -> set[str]:
    """Top-level import names of every package pyproject.toml requires for running and testing."""
    import tomllib
    from importlib import metadata

    data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    project = data.get("project", {})
    specs = list(project.get("dependencies", [])) + list(project.get("optional-dependencies", {}).get("test", []))
    dists = {_canonical(re.match(r"[A-Za-z0-9._-]+", s).group(0)) for s in specs}
    modules = {_IMPORT_NAMES.get(d, d.replace("-", "_")) for d in dists}
    for module, owners in metadata.packages_distributions().items():
        if any(_canonical(o) in dists for o in owners):
            modules.add(module)
    return modules


REQUIRED_MODULES = required_modules()
_importorskip = pytest.importorskip


def _no_skip_for_required(modname: str, *args, **kwargs):
    if modname.split(".")[0] in REQUIRED_MODULES:
        try:
            return __import__(modname, fromlist=["_"])
        except ImportError as e:
            pytest.fail(f"required package {modname!r} cannot be imported ({e}); install it (scripts/bootstrap)",
                        pytrace=False)
    return _importorskip(modname, *args, **kwargs)


pytest.importorskip = _no_skip_for_required


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """A test module that skips itself because a required package could not be imported fails."""
    outcome = yield
    report = outcome.get_result()
    if isinstance(collector, pytest.Module) and report.skipped:
        reason = str(report.longrepr[-1]) if isinstance(report.longrepr, tuple) else str(report.longrepr)
        missing = re.search(r"(?:could not import|No module named) '([\w.]+)'", reason)
        if missing and missing.group(1).split(".")[0] in REQUIRED_MODULES:
            report.outcome = "failed"
            report.longrepr = f"{collector.nodeid}: skipped at import ({reason}); a required package is missing"


class FakeClock:
    """``clock.perf_counter``/``clock.monotonic`` stand-in: every reading advances ``tick`` seconds."""

    def __init__(self, tick: float):
        self.tick = float(tick)
        self.now = 1000.0
        self.readings = 0

    def __call__(self) -> float:
        self.readings += 1
        self.now += self.tick
        return self.now


@pytest.fixture
def fake_clock():
    """Install a :class:`FakeClock` (tick 1 ms; set ``.tick`` to change it) in the clock seam for the test."""
    from canopen import clock as clock_seam

    clock = FakeClock(0.001)
    with clock_seam.use(clock):
        yield clock


def wait_until(predicate, timeout: float = 60.0, interval: float = 0.005) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` seconds pass (False).

    For threads outside Qt (in Qt tests use ``qtbot.waitUntil``).  The time-out is a generous
    bound on a wait for a condition, never the thing a test measures."""
    import threading

    pause = threading.Event()
    deadline = _real_monotonic() + timeout
    while not predicate():
        if _real_monotonic() >= deadline:
            return bool(predicate())
        pause.wait(interval)
    return True


@pytest.fixture(name="wait_until")
def wait_until_fixture():
    """:func:`wait_until` (poll a condition with a generous time-out)."""
    return wait_until
