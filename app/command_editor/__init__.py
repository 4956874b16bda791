"""The Command editor: CANopen scripts with highlighting, compile errors, run and a bus monitor."""
from .window import CommandEditor

__all__ = ["CommandEditor"]
