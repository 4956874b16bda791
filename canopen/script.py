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

No Qt here; the Command editor and ``mrs script`` are thin faces over this module.
"""
from __future__ import annotations

import difflib
import math
import re
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

from . import datatypes as dt
from .errors import CanOpenError, CanOpenTimeoutError, NotConnectedError, SdoAbortError, SdoTimeoutError
from .lss import BIT_TIMING_TABLE
from .nmt import NodeState

__all__ = ["CommandParser", "ScriptError", "Command", "StepResult", "ScriptRun", "ScriptEvent",
           "COMMANDS", "TYPES", "strip_comment", "parse_int", "parse_bitrate", "format_bitrate",
           "compile_script"]

#: SDO data types of the language -> canopen.datatypes code
TYPES = {"i8": dt.INTEGER8, "i16": dt.INTEGER16, "i32": dt.INTEGER32, "u8": dt.UNSIGNED8,
         "u16": dt.UNSIGNED16, "u32": dt.UNSIGNED32, "f32": dt.REAL32}
TYPE_LIST = "i8, i16, i32, u8, u16, u32, f32"
#: the bit rates ``Init`` accepts (the CiA 301 bit-timing table)
BITRATES = tuple(sorted(BIT_TIMING_TABLE.values()))
STATES = {"pre-operational": NodeState.PRE_OPERATIONAL, "operational": NodeState.OPERATIONAL,
          "stopped": NodeState.STOPPED}
LSS_MODES = ("configuration", "waiting")
DEFAULT_WAIT_MS = 5000
MAX_MS = 3_600_000  # one hour: longer waits are surely a typo

_INT_RE = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[bB][01]+|[0-9]+)\Z")
_FLOAT_RE = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|inf|nan)\Z",
                       re.IGNORECASE | re.ASCII)
_BITRATE_RE = re.compile(r"(\d+(?:\.\d+)?)([kKmM]?)\Z", re.ASCII)


# ---------------------------------------------------------------------------------------- lexing
#: the largest script compile() reads (characters); a bigger one is one error, not a long wait
MAX_SCRIPT_CHARS = 8 * 1024 * 1024
#: the longest line (characters, comment included)
MAX_LINE_CHARS = 4096
#: the longest number literal (characters): 0x + 64 hex digits, far more than any CANopen type
MAX_NUMBER_CHARS = 80
#: compile() stops after this many errors (one more entry says so)
MAX_ERRORS = 200
#: "did you mean ...?" is computed for the first this many unknown commands only
MAX_SUGGESTIONS = 20

# Characters no script line may hold, not even in a comment: every C0/C1 control character
# but TAB (vertical tab, form feed, NEL and the file/group/record separators end a line for
# str.splitlines(), so a comment could hide a command), the Unicode line and paragraph
# separators and the bidirectional overrides (which can make a comment *look* like code).
_FORBIDDEN_RE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069\ufeff]")
_CHAR_NAMES = {"\x0b": "vertical tab", "\x0c": "form feed", "\r": "carriage return", "\x85": "next line (NEL)",
               "\x1c": "file separator", "\x1d": "group separator", "\x1e": "record separator",
               "\x00": "NUL", "\x1b": "escape", "\x7f": "delete", "\u2028": "line separator",
               "\u2029": "paragraph separator", "\ufeff": "byte order mark"}


def _char_name(ch: str) -> str:
    name = _CHAR_NAMES.get(ch)
    return f"U+{ord(ch):04X}" + (f" ({name})" if name else "")


def _quote(text: str, limit: int = 40) -> str:
    """``repr`` of untrusted text for a message, cut to about ``limit`` characters."""
    if len(text) > limit:
        return repr(text[:limit]) + f"... ({len(text)} characters)"
    return repr(text)


def _cut(text: str, limit: int = 20) -> str:
    """Text already known to be a number literal, cut to about ``limit`` characters."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def split_lines(text: str) -> list[tuple[int, str, str | None]]:
    """The script's lines as ``(number, text, problem)``: lines end at ``\\n`` (a ``\\r`` right
    before it belongs to the line ending) and nowhere else.  ``problem`` is None for a good line,
    else the message for a line that is too long or holds a forbidden character (see
    ``_FORBIDDEN_RE``); such a line is not compiled at all."""
    out = []
    for n, line in enumerate(text.split("\n"), start=1):
        if line.endswith("\r"):
            line = line[:-1]
        problem = None
        if len(line) > MAX_LINE_CHARS:
            problem = f"the line has {len(line)} characters; the limit is {MAX_LINE_CHARS}"
        else:
            m = _FORBIDDEN_RE.search(line)
            if m:
                problem = (f"control character {_char_name(m.group())} in column {m.start() + 1}: "
                           f"lines end at a newline only, and no other control character is allowed")
        out.append((n, line, problem))
    if out and out[-1][1] == "" and out[-1][2] is None and len(out) > 1:
        out.pop()          # the newline at the end of the last line does not start another
    return out


def strip_comment(line: str) -> str:
    """The line without its ``#`` or ``//`` comment (whichever starts first)."""
    cut = len(line)
    for marker in ("#", "//"):
        i = line.find(marker)
        if i >= 0:
            cut = min(cut, i)
    return line[:cut]


def parse_int(text: str) -> int:
    """Decimal ``-12``, hexadecimal ``0x6040`` or binary ``0b1010``; ValueError otherwise
    (also for literals longer than MAX_NUMBER_CHARS)."""
    t = text.strip()
    if len(t) > MAX_NUMBER_CHARS:
        raise ValueError(f"{_quote(text, 20)} is not a number of at most {MAX_NUMBER_CHARS} characters")
    if not _INT_RE.match(t):
        raise ValueError(f"{_quote(text)} is not a number (write decimal 12, hexadecimal 0x0C or binary 0b1100)")
    sign = -1 if t[0] == "-" else 1
    body = t.lstrip("+-")
    low = body.lower()
    if low.startswith("0x"):
        return sign * int(body[2:], 16)
    if low.startswith("0b"):
        return sign * int(body[2:], 2)
    return sign * int(body, 10)


def parse_bitrate(text: str) -> int:
    """``500000``, ``500k`` or ``1M`` -> bit/s; ValueError if it is not a CANopen bit rate."""
    m = _BITRATE_RE.match(text.strip())
    value = None
    if m:
        num, unit = float(m.group(1)), m.group(2).lower()
        value = num * {"": 1, "k": 1000, "m": 1_000_000}[unit]
    elif _INT_RE.match(text.strip()):
        value = parse_int(text)
    if value is None:
        raise ValueError(f"{_quote(text)} is not a bit rate (write e.g. 500000, 500k or 1M)")
    if value not in BITRATES:
        raise ValueError(f"{_cut(text.strip())} is not a CANopen bit rate (use one of "
                         f"{', '.join(format_bitrate(b) for b in BITRATES)})")
    return int(value)


def format_bitrate(bitrate: int) -> str:
    if bitrate % 1_000_000 == 0:
        return f"{bitrate // 1_000_000}M"
    if bitrate % 1000 == 0:
        return f"{bitrate // 1000}k"
    return str(bitrate)


def _hex(value: int, digits: int = 0) -> str:
    return f"0x{value:0{digits}X}" if value >= 0 else f"-0x{-value:0{digits}X}"


# ---------------------------------------------------------------------------------------- errors
class ScriptError(CanOpenError):
    """A script failed to compile or a step failed: ``line`` (1-based) and ``message``."""

    def __init__(self, line: int, message: str):
        self.line = int(line)
        self.message = message
        self.results: list[StepResult] = []   # the steps run before the failure
        super().__init__(f"line {self.line}: {message}")


class _ArgError(Exception):
    """Raised while compiling one line; becomes a ``(line, message)`` entry."""


# ---------------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class CommandSpec:
    """One row of the command table: what the editor shows, and (``run``) the runner's step."""

    name: str          # canonical spelling, e.g. "SdoWrite"
    group: str         # CAN, NMT, SYNC, SDO, PDO, LSS
    syntax: str        # arguments as in the spec, e.g. "NODE INDEX SUB TYPE VALUE"
    help: str

    @property
    def run(self) -> str:
        """The CommandParser method that executes the command (``_x_<name>``)."""
        return "_x_" + self.name.lower()


@dataclass
class Command:
    """One compiled command: ready to run, its arguments checked and converted."""

    line: int
    name: str
    args: tuple
    text: str        # the source text (without comment), stripped

    def __str__(self) -> str:
        return self.text


@dataclass
class StepResult:
    line: int
    text: str
    ok: bool
    message: str
    value: object = None          # SdoRead: the value read
    elapsed: float = 0.0          # seconds
    command: Command | None = None   # the compiled command (no need to parse ``text`` again)


@dataclass
class ScriptEvent:
    """What ``execute(progress=...)`` reports: ``kind`` is ``start`` (before a step),
    ``ok`` / ``error`` (after it) or ``cancelled``."""

    kind: str
    line: int
    index: int            # 0-based index of the command
    count: int            # number of commands
    text: str
    message: str = ""
    value: object = None
    command: Command | None = None   # the compiled command of the step


@dataclass
class ScriptRun:
    results: list[StepResult] = field(default_factory=list)
    completed: bool = False
    cancelled: bool = False
    elapsed: float = 0.0

    def values(self) -> list[tuple[int, object]]:
        """``(line, value)`` of every step that produced a value (SdoRead)."""
        return [(r.line, r.value) for r in self.results if r.value is not None]


# ---------------------------------------------------------------------------------------- argument checks
def _num(name: str, text: str, lo: int, hi: int, *, fmt_hex: bool = False) -> int:
    try:
        v = parse_int(text)
    except ValueError as e:
        raise _ArgError(f"{name} {e}") from None
    if not lo <= v <= hi:
        rng = f"{_hex(lo) if lo else 0} ... {_hex(hi)}" if fmt_hex else f"{lo} ... {hi}"
        raise _ArgError(f"{name} {_cut(text)} is out of range ({rng})")
    return v


def _node(text: str, *, broadcast: bool = False) -> int:
    return _num("NODE", text, 0 if broadcast else 1, 127)


def _ms(name: str, text: str, lo: int = 0) -> int:
    return _num(name, text, lo, MAX_MS)


def _type(text: str) -> int:
    t = TYPES.get(text.lower())
    if t is None:
        raise _ArgError(f"TYPE {_quote(text)} is unknown (use {TYPE_LIST})")
    return t


def _value(tname: str, data_type: int, text: str, what: str = "VALUE"):
    if data_type == dt.REAL32:
        if len(text) > MAX_NUMBER_CHARS:
            raise _ArgError(f"{what} {_quote(text, 20)} is not a number of at most {MAX_NUMBER_CHARS} characters")
        try:
            value = float(parse_int(text)) if _INT_RE.match(text) else None
        except (ValueError, OverflowError):
            raise _ArgError(f"{what} {_cut(text)} does not fit f32") from None
        if value is None:
            if not _FLOAT_RE.match(text):
                raise _ArgError(f"{what} {_quote(text)} is not a number")
            value = float(text)
            if math.isinf(value) and "inf" not in text.lower():
                raise _ArgError(f"{what} {_cut(text)} does not fit f32")
        try:
            dt.encode(data_type, value)
        except CanOpenError as e:
            raise _ArgError(f"{what} {_cut(text)}: {e}") from None
        return value
    try:
        v = parse_int(text)
    except ValueError as e:
        raise _ArgError(f"{what} {e}") from None
    lo, hi = dt.limits(data_type)
    if not lo <= v <= hi:
        raise _ArgError(f"{what} {_cut(text)} does not fit {tname} ({lo} ... {hi})")
    return v


def _bytes(texts: Iterable[str], what: str = "BYTE") -> bytes:
    out = bytearray()
    for t in texts:
        out.append(_num(what, t, 0, 255))
    return bytes(out)


def _usage(spec: CommandSpec) -> str:
    return f"{spec.name} {spec.syntax}".strip()


def _arity(spec: CommandSpec, args: list[str], names: list[str], optional: int = 0) -> None:
    """Exactly len(names) arguments, the last ``optional`` of which may be left out."""
    need = len(names) - optional
    if len(args) < need:
        missing = " ".join(names[len(args):need])
        raise _ArgError(f"{spec.name}: missing {missing} (usage: {_usage(spec)})")
    if len(args) > len(names):
        extra = " ".join(args[len(names):])
        raise _ArgError(f"{spec.name}: too many arguments: {_quote(extra)} (usage: {_usage(spec)})")


# each compile function takes (spec, args) and returns the converted argument tuple
def _c_open(spec, args):
    _arity(spec, args, ["INTERFACE[:CHANNEL]"])
    iface, sep, channel = args[0].partition(":")
    if not iface:
        raise _ArgError(f"{spec.name}: INTERFACE is empty (e.g. Open virtual:robot)")
    try:
        import can.interfaces
        valid = set(can.interfaces.VALID_INTERFACES)
    except Exception:  # pragma: no cover - python-can always provides it
        valid = set()
    if valid and iface.lower() not in valid:
        hint = difflib.get_close_matches(iface.lower(), sorted(valid), n=1) if len(iface) <= 40 else None
        raise _ArgError(f"{spec.name}: unknown CAN interface {_quote(iface)}"
                        + (f" (did you mean {_quote(hint[0])}?)" if hint else
                           f" (python-can interfaces: {', '.join(sorted(valid))})"))
    if sep and not channel:
        raise _ArgError(f"{spec.name}: CHANNEL after ':' is empty")
    return (iface.lower(), channel if sep else None)


def _c_none(spec, args):
    _arity(spec, args, [])
    return ()


def _c_init(spec, args):
    _arity(spec, args, ["BITRATE"])
    try:
        return (parse_bitrate(args[0]),)
    except ValueError as e:
        raise _ArgError(f"{spec.name}: BITRATE {e}") from None


def _c_sleep(spec, args):
    _arity(spec, args, ["MS"])
    try:
        return (_ms("MS", args[0]),)
    except _ArgError as e:
        raise _ArgError(f"{spec.name}: {e}") from None


def _prefixed(fn):
    def wrapper(spec, args):
        try:
            return fn(spec, args)
        except _ArgError as e:
            msg = str(e)
            if not msg.startswith(spec.name + ":"):
                msg = f"{spec.name}: {msg}"
            raise _ArgError(msg) from None
    return wrapper


@_prefixed
def _c_send(spec, args):
    if not args:
        raise _ArgError(f"missing COBID (usage: {_usage(spec)})")
    cob = _num("COBID", args[0], 0, 0x7FF, fmt_hex=True)
    if len(args) - 1 > 8:
        raise _ArgError(f"at most 8 data bytes, got {len(args) - 1}")
    return (cob, _bytes(args[1:]))


@_prefixed
def _c_nmt(spec, args):
    _arity(spec, args, ["NODE"])
    return (_node(args[0], broadcast=True),)


@_prefixed
def _c_wait_bootup(spec, args):
    _arity(spec, args, ["NODE", "MS"], optional=1)
    return (_node(args[0]), _ms("MS", args[1], 1) if len(args) > 1 else DEFAULT_WAIT_MS)


@_prefixed
def _c_wait_state(spec, args):
    _arity(spec, args, ["NODE", "STATE", "MS"], optional=1)
    node = _node(args[0])
    key = args[1].lower()
    if key not in STATES:
        raise _ArgError(f"STATE {_quote(args[1])} is unknown (use pre-operational, operational or stopped)")
    return (node, key, _ms("MS", args[2], 1) if len(args) > 2 else DEFAULT_WAIT_MS)


@_prefixed
def _c_sdo_write(spec, args):
    _arity(spec, args, ["NODE", "INDEX", "SUB", "TYPE", "VALUE"])
    node = _node(args[0])
    index = _num("INDEX", args[1], 0, 0xFFFF, fmt_hex=True)
    sub = _num("SUB", args[2], 0, 255)
    dtype = _type(args[3])
    value = _value(args[3].lower(), dtype, args[4])
    return (node, index, sub, args[3].lower(), value)


@_prefixed
def _c_sdo_read(spec, args):
    if len(args) > 4:
        if args[4].lower() != "expect":
            raise _ArgError(f"expected 'expect VALUE' after TYPE, got {_quote(args[4])} (usage: {_usage(spec)})")
        if len(args) == 5:
            raise _ArgError(f"missing VALUE after expect (usage: {_usage(spec)})")
        if len(args) > 6:
            raise _ArgError(f"too many arguments: {_quote(' '.join(args[6:]))} (usage: {_usage(spec)})")
    else:
        _arity(spec, args, ["NODE", "INDEX", "SUB", "TYPE"])
    node = _node(args[0])
    index = _num("INDEX", args[1], 0, 0xFFFF, fmt_hex=True)
    sub = _num("SUB", args[2], 0, 255)
    dtype = _type(args[3])
    expect = _value(args[3].lower(), dtype, args[5], "expected VALUE") if len(args) == 6 else None
    if expect is not None and dtype == dt.REAL32:
        expect = dt.decode(dtype, dt.encode(dtype, expect))   # compare as the drive stores it
    return (node, index, sub, args[3].lower(), expect)


@_prefixed
def _c_pdo_write(spec, args):
    if len(args) < 3:
        _arity(spec, args, ["NODE", "N", "BYTE"])
    node = _node(args[0])
    n = _num("N", args[1], 1, 4)
    if len(args) - 2 > 8:
        raise _ArgError(f"at most 8 data bytes, got {len(args) - 2}")
    return (node, n, _bytes(args[2:]))


@_prefixed
def _c_lss_switch(spec, args):
    _arity(spec, args, ["configuration|waiting"])
    mode = args[0].lower()
    if mode not in LSS_MODES:
        raise _ArgError(f"MODE {_quote(args[0])} is unknown (use configuration or waiting)")
    return (mode,)


@_prefixed
def _c_lss_node(spec, args):
    _arity(spec, args, ["N"])
    try:
        v = parse_int(args[0])
    except ValueError as e:
        raise _ArgError(f"N {e}") from None
    if not (1 <= v <= 127 or v == 255):
        raise _ArgError(f"N {args[0]} is out of range (1 ... 127, or 255 for unconfigured)")
    return (v,)


@_prefixed
def _c_lss_timing(spec, args):
    _arity(spec, args, ["INDEX"])
    v = _num("INDEX", args[0], 0, 8)
    return (v,)


_SPECS: list[tuple[CommandSpec, Callable]] = [
    (CommandSpec("Open", "CAN", "INTERFACE[:CHANNEL]", "open a python-can bus, e.g. Open virtual:robot"), _c_open),
    (CommandSpec("Init", "CAN", "BITRATE", "set the bit rate (10k ... 1M)"), _c_init),
    (CommandSpec("Close", "CAN", "", "close the bus"), _c_none),
    (CommandSpec("Sleep", "CAN", "MS", "wait MS milliseconds"), _c_sleep),
    (CommandSpec("Send", "CAN", "COBID [BYTE ...]", "send one CAN 2.0A frame"), _c_send),
    (CommandSpec("StartRemoteNode", "NMT", "NODE", "NMT start (0 = all nodes)"), _c_nmt),
    (CommandSpec("StopRemoteNode", "NMT", "NODE", "NMT stop (0 = all nodes)"), _c_nmt),
    (CommandSpec("EnterPreOperational", "NMT", "NODE", "NMT enter pre-operational (0 = all nodes)"), _c_nmt),
    (CommandSpec("ResetNode", "NMT", "NODE", "NMT reset node (0 = all nodes)"), _c_nmt),
    (CommandSpec("ResetCommunication", "NMT", "NODE", "NMT reset communication (0 = all nodes)"), _c_nmt),
    (CommandSpec("WaitBootup", "NMT", "NODE [MS]", "wait for the node's boot-up message"), _c_wait_bootup),
    (CommandSpec("WaitState", "NMT", "NODE STATE [MS]",
                 "wait until the node reports pre-operational, operational or stopped"), _c_wait_state),
    (CommandSpec("Sync", "SYNC", "", "send one SYNC object"), _c_none),
    (CommandSpec("SdoWrite", "SDO", "NODE INDEX SUB TYPE VALUE", "SDO download"), _c_sdo_write),
    (CommandSpec("SdoRead", "SDO", "NODE INDEX SUB TYPE [expect VALUE]", "SDO upload (optionally checked)"),
     _c_sdo_read),
    (CommandSpec("PdoWrite", "PDO", "NODE N BYTE ...", "send RPDO N (1 ... 4) of NODE"), _c_pdo_write),
    (CommandSpec("LssSwitchGlobal", "LSS", "configuration|waiting", "switch all LSS slaves' mode"), _c_lss_switch),
    (CommandSpec("LssSetNodeId", "LSS", "N", "configure the node-ID of the slave in configuration mode"),
     _c_lss_node),
    (CommandSpec("LssSetBitTiming", "LSS", "INDEX", "configure the bit timing (0 = 1M ... 8 = 10k)"), _c_lss_timing),
    (CommandSpec("LssStore", "LSS", "", "store the LSS configuration"), _c_none),
]

#: canonical command name -> CommandSpec (for the editor's highlighter and completion)
COMMANDS: dict[str, CommandSpec] = {spec.name: spec for spec, _ in _SPECS}
_BY_KEY = {spec.name.lower(): (spec, fn) for spec, fn in _SPECS}
#: commands that need an open bus
_NEEDS_BUS = {name for name in COMMANDS} - {"Open", "Init", "Close", "Sleep"}


def compile_line(text: str, line: int = 1, *, suggest: bool = True) -> Command | None:
    """Compile one line (comment already removed or not); None for a blank line.
    Raises ScriptError(line, message) on an error, and nothing else: a line with a forbidden
    character or longer than MAX_LINE_CHARS is an error too.  ``suggest=False`` leaves out the
    "did you mean" hint (compile_script computes it for the first MAX_SUGGESTIONS only)."""
    lines = split_lines(text)
    if len(lines) > 1:
        raise ScriptError(line, "one command only: the text holds a newline")
    if lines and lines[0][2] is not None:
        raise ScriptError(line, lines[0][2])
    return _compile_body(strip_comment(text).strip(), line, suggest)


def _compile_body(body: str, line: int, suggest: bool) -> Command | None:
    if not body:
        return None
    words = body.split()
    key = words[0].lower()
    if key not in _BY_KEY:
        hint = (difflib.get_close_matches(key, list(_BY_KEY), n=1, cutoff=0.6)
                if suggest and len(key) <= 40 else None)
        suggestion = f" (did you mean {_BY_KEY[hint[0]][0].name}?)" if hint else ""
        raise ScriptError(line, f"unknown command {_quote(words[0])}{suggestion}")
    spec, fn = _BY_KEY[key]
    try:
        args = fn(spec, words[1:])
    except _ArgError as e:
        raise ScriptError(line, str(e)) from None
    except Exception as e:  # a bug in a check must not become a traceback for a user's script
        raise ScriptError(line, f"{spec.name}: cannot compile this line ({type(e).__name__})") from None
    return Command(line, spec.name, tuple(args), body)


def compile_script(text: str) -> tuple[list[Command], list[tuple[int, str]]]:
    """All commands and all errors of a script; nothing is sent, nothing raised.

    Bounded: a text over MAX_SCRIPT_CHARS is one error; compile stops after MAX_ERRORS errors
    (one more entry says so); "did you mean" hints only for the first MAX_SUGGESTIONS."""
    commands: list[Command] = []
    errors: list[tuple[int, str]] = []
    if len(text) > MAX_SCRIPT_CHARS:
        return [], [(1, f"the script has {len(text):,} characters; the limit is {MAX_SCRIPT_CHARS:,} "
                        f"(split it into smaller scripts)")]
    unknown = 0
    for n, raw, problem in split_lines(text):
        if problem is not None:
            errors.append((n, problem))
        else:
            try:
                cmd = _compile_body(strip_comment(raw).strip(), n, unknown < MAX_SUGGESTIONS)
            except ScriptError as e:
                errors.append((e.line, e.message))
                unknown += e.message.startswith("unknown command")
            else:
                if cmd is not None:
                    commands.append(cmd)
                continue
        if len(errors) >= MAX_ERRORS:
            errors.append((n, f"too many errors: compilation stopped after {MAX_ERRORS}"))
            break
    return commands, errors


# ---------------------------------------------------------------------------------------- the parser
class _Cancelled(Exception):
    pass


class CommandParser:
    """Compile and run CANopen scripts through ``server`` (a CanOpenServer, or None to only compile).

    ``redirect_open=(interface, channel)`` makes every ``Open`` use that bus instead of the one
    the script names (``mrs script run --simulate-drives`` and the Command editor's
    "simulated robot" use a virtual bus on which simulated drives answer).
    """

    def __init__(self, server=None, *, redirect_open: tuple[str, object] | None = None,
                 bitrate: int | None = None):
        self.server = server
        self.redirect_open = redirect_open
        #: bit rate for ``Open`` when no ``Init`` came before it (None: the interface's default)
        self.bitrate = bitrate
        self.source = ""
        self.lines: list[str] = []          # the source lines without comments
        self.commands: list[Command] = []
        self.errors: list[tuple[int, str]] = []
        self._compiled = False
        self._bitrate: int | None = bitrate  # from Init before Open

    # -- source and compile ------------------------------------------------------------------
    def set_source(self, text: str) -> None:
        """Prepare the source: comments are removed, line numbers kept."""
        self.source = text
        self.lines = ([] if len(text) > MAX_SCRIPT_CHARS
                      else [strip_comment(line) for _, line, _ in split_lines(text)])
        self.commands, self.errors, self._compiled = [], [], False

    def compile(self) -> list[tuple[int, str]]:
        """Check every line; return every error as ``(line, message)`` (empty when the script is
        good).  Nothing is sent."""
        self.commands, self.errors = compile_script(self.source)
        self._compiled = True
        return list(self.errors)

    # -- execute -----------------------------------------------------------------------------
    def execute(self, progress: Callable[[ScriptEvent], None] | None = None,
                cancel: threading.Event | None = None) -> ScriptRun:
        """Run the compiled commands in order.

        ``progress(event)`` is called before (``start``) and after (``ok``/``error``) every step
        from the calling thread.  ``cancel`` (a threading.Event) stops the run between steps and
        inside ``Sleep`` and the waits; the run then returns with ``cancelled=True``.
        A failing step raises :class:`ScriptError` naming its line (``error.results`` holds the
        steps before it).  A script with compile errors raises ScriptError for the first one.
        """
        if not self._compiled:
            self.compile()
        if self.errors:
            line, message = self.errors[0]
            more = f" (and {len(self.errors) - 1} more errors)" if len(self.errors) > 1 else ""
            raise ScriptError(line, message + more)
        cancel = cancel or threading.Event()
        self._bitrate = self.bitrate
        run = ScriptRun()
        t0 = time.monotonic()
        count = len(self.commands)
        for i, cmd in enumerate(self.commands):
            if cancel.is_set():
                run.cancelled = True
                break
            if progress:
                progress(ScriptEvent("start", cmd.line, i, count, cmd.text, command=cmd))
            start = time.monotonic()
            try:
                message, value = self._run(cmd, cancel)
            except _Cancelled:
                run.cancelled = True
                if progress:
                    progress(ScriptEvent("cancelled", cmd.line, i, count, cmd.text, "cancelled", command=cmd))
                break
            except ScriptError as e:
                e.results = run.results
                run.results.append(StepResult(cmd.line, cmd.text, False, e.message, None,
                                              time.monotonic() - start, cmd))
                if progress:
                    progress(ScriptEvent("error", cmd.line, i, count, cmd.text, e.message, command=cmd))
                raise
            result = StepResult(cmd.line, cmd.text, True, message, value, time.monotonic() - start, cmd)
            run.results.append(result)
            if progress:
                progress(ScriptEvent("ok", cmd.line, i, count, cmd.text, message, value, command=cmd))
        else:
            run.completed = True
        run.elapsed = time.monotonic() - t0
        return run

    def do_command(self, text: str, cancel: threading.Event | None = None) -> StepResult:
        """The thesis's *DoCommand*: compile one command and run it at once.
        Raises ScriptError(1, message) if it does not compile or fails."""
        cmd = compile_line(text, 1)
        if cmd is None:
            raise ScriptError(1, "no command given")
        start = time.monotonic()
        try:
            message, value = self._run(cmd, cancel or threading.Event())
        except _Cancelled:
            return StepResult(cmd.line, cmd.text, False, "cancelled", None, time.monotonic() - start, cmd)
        return StepResult(cmd.line, cmd.text, True, message, value, time.monotonic() - start, cmd)

    # -- one step ----------------------------------------------------------------------------
    def _run(self, cmd: Command, cancel: threading.Event) -> tuple[str, object]:
        server = self.server
        if server is None:
            raise ScriptError(cmd.line, "no CAN server to run the script on")
        if cmd.name in _NEEDS_BUS and not server.is_open:
            raise ScriptError(cmd.line, "the CAN bus is not open: use Open INTERFACE:CHANNEL first")
        try:
            return getattr(self, COMMANDS[cmd.name].run)(cmd, cancel, *cmd.args)
        except _Cancelled:
            raise
        except ScriptError:
            raise
        except SdoAbortError as e:
            raise ScriptError(cmd.line, str(e)) from None
        except (SdoTimeoutError, CanOpenTimeoutError) as e:
            msg = str(e)
            raise ScriptError(cmd.line, msg if "time-out" in msg else f"time-out: {msg}") from None
        except NotConnectedError:
            raise ScriptError(cmd.line, "the CAN bus is not open: use Open INTERFACE:CHANNEL first") from None
        except CanOpenError as e:
            raise ScriptError(cmd.line, str(e)) from None
        except Exception as e:  # never a traceback for a user's script
            raise ScriptError(cmd.line, f"{type(e).__name__}: {e}") from None

    def _wait_chunks(self, cancel, total_s: float, step, chunk: float = 0.25):
        """Call ``step(timeout)`` in chunks until it returns without a time-out; cancellable."""
        deadline = time.monotonic() + total_s
        while True:
            if cancel.is_set():
                raise _Cancelled()
            remaining = deadline - time.monotonic()
            try:
                step(max(0.001, min(chunk, remaining)))
                return
            except CanOpenTimeoutError:
                if time.monotonic() >= deadline:
                    raise

    # CAN
    def _x_open(self, cmd, cancel, iface, channel):
        if self.redirect_open is not None:
            r_iface, r_channel = self.redirect_open
            self.server.open(r_iface, r_channel, bitrate=self._bitrate)
            return f"opened {r_iface}:{r_channel} (instead of {iface}" + (f":{channel})" if channel else ")"), None
        self.server.open(iface, channel, bitrate=self._bitrate)
        return f"opened {iface}" + (f":{channel}" if channel is not None else ""), None

    def _x_init(self, cmd, cancel, bitrate):
        self._bitrate = bitrate
        self.server.init(bitrate)
        return f"bit rate {format_bitrate(bitrate)}", None

    def _x_close(self, cmd, cancel):
        self.server.close()
        return "closed", None

    def _x_sleep(self, cmd, cancel, ms):
        if cancel.wait(ms / 1000.0):
            raise _Cancelled()
        return f"slept {ms} ms", None

    def _x_send(self, cmd, cancel, cob, data):
        self.server.send(cob, data)
        return f"sent 0x{cob:03X} [{len(data)}] {data.hex(' ').upper()}".rstrip(), None

    # NMT
    def _x_startremotenode(self, cmd, cancel, node):
        self.server.nmt_start(node)
        return f"NMT start {_who(node)}", None

    def _x_stopremotenode(self, cmd, cancel, node):
        self.server.nmt_stop(node)
        return f"NMT stop {_who(node)}", None

    def _x_enterpreoperational(self, cmd, cancel, node):
        self.server.nmt_pre_operational(node)
        return f"NMT enter pre-operational {_who(node)}", None

    def _x_resetnode(self, cmd, cancel, node):
        self.server.nmt_reset_node(node)
        return f"NMT reset node {_who(node)}", None

    def _x_resetcommunication(self, cmd, cancel, node):
        self.server.nmt_reset_communication(node)
        return f"NMT reset communication {_who(node)}", None

    def _x_waitbootup(self, cmd, cancel, node, ms):
        try:
            self._wait_chunks(cancel, ms / 1000.0, lambda t: self.server.wait_bootup(node, timeout=t))
        except CanOpenTimeoutError:
            raise ScriptError(cmd.line, f"time-out: node {node} sent no boot-up message within {ms} ms") from None
        return f"node {node} booted", None

    def _x_waitstate(self, cmd, cancel, node, state, ms):
        try:
            self._wait_chunks(cancel, ms / 1000.0, lambda t: self.server.wait_state(node, state, timeout=t))
        except CanOpenTimeoutError:
            seen = None
            try:
                seen = self.server.node_state(node)
            except Exception:
                pass
            raise ScriptError(cmd.line, f"time-out: node {node} did not report {state} within {ms} ms"
                              + (f" (last reported: {seen})" if seen is not None else " (no report at all)")) from None
        return f"node {node} is {state}", None

    # SYNC
    def _x_sync(self, cmd, cancel):
        self.server.sync()
        return "SYNC sent", None

    # SDO
    def _x_sdowrite(self, cmd, cancel, node, index, sub, tname, value):
        self.server.sdo_write(node, index, sub, dt.encode(TYPES[tname], value))
        return f"node {node} 0x{index:04X}:{sub} := {_show(tname, value)}", None

    def _x_sdoread(self, cmd, cancel, node, index, sub, tname, expect):
        data = self.server.sdo_read(node, index, sub)
        dtype = TYPES[tname]
        size = dt.size_of(dtype)
        if len(data) != size:
            raise ScriptError(cmd.line, f"node {node} 0x{index:04X}:{sub} returned {len(data)} bytes, "
                              f"but {tname} has {size}")
        value = dt.decode(dtype, data)
        if expect is not None and value != expect:
            raise ScriptError(cmd.line, f"expect failed: node {node} 0x{index:04X}:{sub} is {_show(tname, value)}, "
                              f"expected {_show(tname, expect)}")
        return f"node {node} 0x{index:04X}:{sub} = {_show(tname, value)}" + (" as expected" if expect is not None
                                                                              else ""), value

    # PDO
    def _x_pdowrite(self, cmd, cancel, node, n, data):
        self.server.pdo_write(node, n, data)
        return f"RPDO{n} of node {node}: {data.hex(' ').upper()}", None

    # LSS
    def _x_lssswitchglobal(self, cmd, cancel, mode):
        self.server.lss_switch_global(mode)
        return f"LSS switched to {mode}", None

    def _x_lsssetnodeid(self, cmd, cancel, n):
        self.server.lss_set_node_id(n)
        return f"LSS node-ID {n}", None

    def _x_lsssetbittiming(self, cmd, cancel, index):
        self.server.lss_set_bit_timing(index)
        return f"LSS bit timing {index} ({format_bitrate(BIT_TIMING_TABLE[index])})", None

    def _x_lssstore(self, cmd, cancel):
        self.server.lss_store()
        return "LSS configuration stored", None


def _who(node: int) -> str:
    return "all nodes" if node == 0 else f"node {node}"


def _show(tname: str, value) -> str:
    if tname == "f32":
        return f"{value:g}"
    if tname.startswith("u"):
        digits = {"u8": 2, "u16": 4, "u32": 8}[tname]
        return f"0x{value:0{digits}X} ({value})"
    return str(value)


# ---------------------------------------------------------------------------------------- traces
#: one trace recorder for the whole package (``rec = TraceRecorder("trace.asc");
#: server.add_listener(rec); ...; rec.close()``); re-exported here for the script's users
from .trace import TraceRecorder  # noqa: E402,F401
