"""``mobile-robot-studio [PROJECT]``: open the desktop studio."""
from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from .studio import run

    return run(sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
