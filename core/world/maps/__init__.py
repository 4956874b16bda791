"""Worlds from the maps robots already have, and maps out of worlds (``docs/maps.md``).

* :mod:`core.world.maps.rosmap` reads a ROS ``map_server`` occupancy map (a YAML beside a PGM or
  PNG image, what nav2, slam_toolbox and gmapping write);
* :mod:`core.world.maps.dxf` reads a DXF floor plan (ezdxf);
* :mod:`core.world.maps.grid` traces an occupancy grid into simplified polygons (contourpy);
* :mod:`core.world.maps.build` turns polygons into a world and a project;
* :mod:`core.world.maps.export` writes a world as a ROS map (PGM + YAML).

Every failure on bad input is a :class:`MapError` naming the file and the field.
"""
from core.world.maps.files import MapError

__all__ = ["MapError"]
