"""The robot link: the studio or ``mrs robot`` sends a planned job to the robot's control unit and
watches it run (``protocol``: messages and authentication, ``client``: the sending side,
``server``: the control unit on the drives).  Imports ``core.world`` and ``canopen``."""
