"""A lower bound of a path's length: the shortest path of the robot's inscribed disc (centred at
the reference point), by a visibility graph -- ``core.planning.disc.disc_shortest_path`` (moved
into core, where ``mrs plan`` also proves worlds unsolvable on the same free space; see its
docstring for why the bound is one)."""
from __future__ import annotations

from core.planning.disc import MAX_VERTICES, disc_shortest_path  # noqa: F401

__all__ = ["disc_shortest_path", "MAX_VERTICES"]
