"""``mrs``: the headless command line over the same core as the studio (``docs/spec/cli.md``).

Exit codes: 0 success, 1 the job ran but did not succeed, 2 bad input or usage.  Errors go to
standard error as ``ENTRY:LINE: message``, never as a traceback.

Each group of sub-commands lives in its own module with a ``register(subparsers)`` function that
adds its parsers and sets ``func`` to a ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# modules that register sub-commands, in the order they appear in --help
COMMAND_MODULES = ("core.cli.check", "core.cli.plan", "core.cli.script", "core.cli.drive", "core.cli.bench",
                   "core.cli.importmap", "core.cli.robot")


class UsageError(Exception):
    """Bad input the user can fix; printed as ``mrs: message`` with exit code 2."""


def fail(message: str, code: int = 2) -> int:
    print(message, file=sys.stderr)
    return code


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: exit 2 with a short message
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mrs", description="Mobile Robot Studio on the command line.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.standalone = argv is None  # run as the mrs command (not called from other Python code)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except UsageError as e:
        return fail(f"mrs: {e}")
    except KeyboardInterrupt:
        return fail("mrs: interrupted", 1)
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
