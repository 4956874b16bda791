"""The world and its files: the model (world, robot, path, project), plane geometry, reading and
writing ``.mrp`` projects (``project``), the hardened XML parser (``safexml``) and the cleaning of
untrusted text for messages (``text``).  Imports nothing of the other ``core`` packages."""
