"""Where the robot may be and how it may move: configuration checks (``collision``), the exact
continuous motion checks (``checker``), the one validity rule every user asks (``validator``:
``MotionValidator``) and the project checks behind ``mrs check`` (``validate``).  Imports
``core.world`` only."""
