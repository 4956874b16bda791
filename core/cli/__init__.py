"""``mrs``: the headless command line over the same core as the studio (``docs/spec/cli.md``).

Exit codes: 0 success, 1 the job ran but did not succeed, 2 bad input or usage.  Errors go to
standard error as ``ENTRY:LINE: message``, never as a traceback.  With ``--json`` standard
output holds exactly one JSON object on every exit: the command's own, or, when it failed
without one (bad options, an unreadable project ...), ``{"error": "...", "exit_code": N}``
with the messages of standard error.

Each group of sub-commands lives in its own module with a ``register(subparsers)`` function that
adds its parsers and sets ``func`` to a ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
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


class _Tee:
    """A stream that also keeps what is written (stderr under --json) or notes that something
    was (stdout under --json)."""

    def __init__(self, stream, keep: bool):
        self.stream, self.keep, self.parts, self.written = stream, keep, [], False

    def write(self, text: str) -> int:
        if text:
            self.written = True
            if self.keep:
                self.parts.append(text)
        return self.stream.write(text)

    def __getattr__(self, name):
        return getattr(self.stream, name)


def main(argv: list[str] | None = None) -> int:
    args_list = sys.argv[1:] if argv is None else list(argv)
    if "--json" not in args_list:
        return _main(argv)
    out, err = _Tee(sys.stdout, keep=False), _Tee(sys.stderr, keep=True)
    sys.stdout, sys.stderr = out, err
    try:
        try:
            code = _main(argv)
        except SystemExit as e:  # argparse: bad options, --help
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    finally:
        sys.stdout, sys.stderr = out.stream, err.stream
    if not out.written:  # failed before printing its object: the messages as one
        from core.world.text import clean

        lines = [clean(line) for line in "".join(err.parts).splitlines()
                 if line.strip() and not line.startswith(("usage:", " "))]  # the message, not the usage
        print(json.dumps({"error": "\n".join(lines) or f"mrs: failed (exit code {code})", "exit_code": code}))
    return code


def _main(argv: list[str] | None = None) -> int:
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
    except Exception as e:  # a bug: one clean line, not a traceback (MRS_DEBUG=1 shows it)
        if os.environ.get("MRS_DEBUG"):
            raise
        from core.world.text import clean

        return fail(f"mrs {getattr(args, 'command', '')}: internal error: {type(e).__name__}: {clean(e, 300)} "
                    "(run with MRS_DEBUG=1 for the traceback)", 1)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
