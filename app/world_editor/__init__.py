"""The World editor (the thesis's figure 29): edit the wall, blocks, robot footprint, start and goal.

``WorldEditor(engine, parent=None)`` is a QMainWindow over a :class:`core.session.engine.MobileRobotEngine`.
"""
from .window import WorldEditor

__all__ = ["WorldEditor"]
