"""From a path to moving wheels: the simulation timeline (``simulation``), time-parametrised
playback (``playback``), drive set-points and exported CANopen scripts (``drives``), range sensing
and the seen map (``sensing``, ``seen_map``), the sense–plan drive loop (``loop``) and the live
pose from the drives' positions (``live_pose``).  Imports ``core.world``, ``core.motion``,
``core.planning`` and ``canopen``."""
