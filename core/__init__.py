"""Mobile Robot Studio without Qt: the packages by subject (``docs/architecture.md``).

``world`` (the model, geometry, angles, project files), ``motion`` (the pose rule, exact motion
checks, the one validity rule), ``planning`` (RRT family, RRPC, SHORTEN), ``drive`` (timing,
drives, playback, sensing, the drive loop), ``session`` (the studio's Qt-free models), ``cli``
(the ``mrs`` command).  Imports ``canopen``, never ``app`` or Qt.
"""
