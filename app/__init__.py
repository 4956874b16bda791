"""Mobile Robot Studio: the Qt desktop studio (the only package that imports Qt)."""
from .qt_workarounds import apply as _apply_qt_workarounds

_apply_qt_workarounds()
