"""The studio's models without Qt, so they are tested headless: the open project
(``engine.MobileRobotEngine``), the World editor's document (``editor_document``), Build RRT's
plan control and its planner process (``plan_control``, ``plan_jobs``) and the benchmark
(``benchmark``).  The windows in ``app/`` wire widgets to these."""
