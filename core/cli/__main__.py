"""``python -m core.cli``: the ``mrs`` command (``core.cli.main``)."""
import sys

from core.cli import main

sys.exit(main())
