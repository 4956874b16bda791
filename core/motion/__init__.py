"""Where the robot may be and how it may move: the pose rule (``collision``:
``ConfigurationChecker``), the exact continuous motion checks (``checker``: ``MotionChecker``),
the convex pieces and tolerances they work on (``pieces``), the one validity rule every user
asks (``validator``: ``MotionValidator``) and the project checks behind ``mrs check``
(``validate``).  Imports ``core.world`` (and ``canopen.clock``) only."""
