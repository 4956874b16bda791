"""The thesis's *CommandParser*: CANopen scripts (``.cos``, ``docs/spec/canopen-script.md``).

A script is set as source (comments removed, line numbers kept), compiled (every line checked,
*all* errors reported as ``(line, message)``, nothing sent) and executed command by command
through a :class:`~canopen.server.CanOpenServer`::

    parser = CommandParser(server)
    parser.set_source(text)
    errors = parser.compile()            # [(line, message), ...]
    run = parser.execute(progress=print, cancel=threading.Event())
    parser.do_command("SdoRead 1 0x6041 0 u16")   # one command, compiled and run at once

``execute`` raises :class:`ScriptError` (``.line``, ``.message``) on the first failing step:
an SDO abort (with its code and meaning), a time-out, an ``expect`` mismatch, a bus that is
not open.  It can be cancelled (also during ``Sleep`` and the waits) through a
``threading.Event``; a cancelled run returns with ``run.cancelled`` set.

The language lives in three modules; this one is their public face:

- :mod:`canopen.script_lexer`: lines (ending at ``\\n`` only), comments, number literals, limits;
- :mod:`canopen.script_table`: the ONE command table (name, arguments, help, executor) that both
  compile and execute use, and the compiler;
- :mod:`canopen.script_runner`: ``CommandParser``, whose events and results carry the compiled
  command.

Traces are recorded with :class:`canopen.trace.TraceRecorder` (the package's one recorder).
No Qt here; the Command editor and ``mrs script`` are thin faces over this module.
"""
from __future__ import annotations

from .script_lexer import (_FORBIDDEN_RE, BITRATES, MAX_ERRORS, MAX_LINE_CHARS, MAX_NUMBER_CHARS,  # noqa: F401
                           MAX_SCRIPT_CHARS, MAX_SUGGESTIONS, comment_text, format_bitrate, parse_bitrate, parse_int,
                           split_lines, strip_comment)
from .script_runner import CommandParser, ScriptEvent, ScriptRun, StepResult
from .script_table import (COMMANDS, DEFAULT_WAIT_MS, DRIVE_MODES, DRIVE_STATES, KEYWORDS, LSS_MODES,  # noqa: F401
                           MAX_MS, STATES, TABLE, TYPE_LIST, TYPES, Arg, Command, CommandSpec, ScriptError,
                           compile_line, compile_script)

__all__ = ["CommandParser", "ScriptError", "Command", "CommandSpec", "Arg", "StepResult", "ScriptRun",
           "ScriptEvent", "COMMANDS", "TABLE", "KEYWORDS", "TYPES", "STATES", "LSS_MODES", "DRIVE_STATES",
           "DRIVE_MODES", "BITRATES", "strip_comment", "split_lines", "parse_int", "parse_bitrate",
           "format_bitrate", "comment_text", "compile_line", "compile_script"]
