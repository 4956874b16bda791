"""The command table of CANopen scripts: ONE row per command, used by compile and by execute.

A row (:class:`CommandSpec`) holds the command's name, group, arguments (:class:`Arg`: the
usage name, how a word becomes a value, optional / keyword / flag / repeated), help text and
executor.  ``compile_line`` / ``compile_script`` check the words against the row's arguments
(all errors, with the line, nothing sent); the runner (:mod:`canopen.script_runner`) calls the
row's executor with the converted values.  Adding a command is adding one row to ``TABLE``.

The usage text, the argument-count errors and the editor's words (``KEYWORDS``) are derived from
the arguments, so they cannot disagree with what compile accepts.
"""
from __future__ import annotations

import difflib
import math
import threading
from dataclasses import dataclass, field, replace
from typing import Callable

from . import cia402
from . import datatypes as dt
from .errors import CanOpenError, CanOpenTimeoutError
from .lss import BIT_TIMING_TABLE
from .nmt import NodeState
from .script_lexer import (MAX_ERRORS, MAX_NUMBER_CHARS, MAX_SCRIPT_CHARS, MAX_SUGGESTIONS, cut, format_bitrate,
                           hex_text, is_float_literal, is_int_literal, parse_bitrate, parse_int, quote, split_lines,
                           strip_comment)
from . import clock

#: SDO data types of the language -> canopen.datatypes code
TYPES = {"i8": dt.INTEGER8, "i16": dt.INTEGER16, "i32": dt.INTEGER32, "u8": dt.UNSIGNED8,
         "u16": dt.UNSIGNED16, "u32": dt.UNSIGNED32, "f32": dt.REAL32}
TYPE_LIST = "i8, i16, i32, u8, u16, u32, f32"
#: NMT states of ``WaitState``
STATES = {"pre-operational": NodeState.PRE_OPERATIONAL, "operational": NodeState.OPERATIONAL,
          "stopped": NodeState.STOPPED}
LSS_MODES = ("configuration", "waiting")
#: CiA 402 states as the script writes them (``operation-enabled``) -> canopen.cia402's name
DRIVE_STATES = {s.replace(" ", "-"): s for s in cia402.STATES}
#: CiA 402 modes of operation as the script writes them -> 6060h value
DRIVE_MODES = {"profile-position": cia402.MODE_PROFILE_POSITION, "pp": cia402.MODE_PROFILE_POSITION,
               "profile-velocity": cia402.MODE_PROFILE_VELOCITY, "pv": cia402.MODE_PROFILE_VELOCITY,
               "homing": cia402.MODE_HOMING, "hm": cia402.MODE_HOMING}
DEFAULT_WAIT_MS = 5000
MAX_MS = 3_600_000  # one hour: longer waits are surely a typo
#: the CiA 402 commands poll the statusword this often (seconds)
DRIVE_POLL_S = 0.01


# ---------------------------------------------------------------------------------------- errors
class ScriptError(CanOpenError):
    """A script failed to compile or a step failed: ``line`` (1-based) and ``message``."""

    def __init__(self, line: int, message: str):
        self.line = int(line)
        self.message = message
        self.results: list = []   # the steps run before the failure (StepResult)
        self.stopped: list[int] = []                      # the drives quick-stopped after it
        self.stop_failures: list[tuple[int, str]] = []    # (node, why) of those it could not reach
        super().__init__(f"line {self.line}: {message}")


class ArgError(Exception):
    """Raised while compiling one line; becomes a ``(line, message)`` entry."""


class Cancelled(Exception):
    """Raised inside a step when the run is cancelled."""


# ---------------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class Arg:
    """One argument of a command.

    ``parse(word, values)`` turns the word into the value (``values``: the arguments converted
    before it, by name) or raises ArgError.  A positional argument may be ``optional`` (then
    ``default``; only at the end).  A ``keyword`` argument is an option written ``keyword WORD``
    after the positional ones, in any order (``flag``: the keyword alone, value True).
    ``repeat=N``: the last positional argument takes all remaining words, at most N
    (``noun`` names them in the message), and ``collect`` makes the value of the list.
    ``words``: the words it takes (for the editor's highlighter and completion)."""

    name: str
    parse: Callable[[str, dict], object] | None = None
    optional: bool = False
    default: object = None
    keyword: str | None = None
    flag: bool = False
    repeat: int = 0
    noun: str = ""
    collect: Callable = tuple
    words: tuple[str, ...] = ()
    splat: bool = False           # the value is a tuple spread into Command.args

    @property
    def usage(self) -> str:
        if self.flag:
            return f"[{self.keyword}]"
        if self.keyword:
            return f"[{self.keyword} {self.name}]"
        if self.repeat:
            return f"[{self.name} ...]" if self.optional else f"{self.name} ..."
        return f"[{self.name}]" if self.optional else self.name


@dataclass(frozen=True)
class CommandSpec:
    """One row of the command table: the name, the arguments, the help and the executor
    ``execute(step, *args) -> (message, value)``."""

    name: str          # canonical spelling, e.g. "SdoWrite"
    group: str         # CAN, NMT, SYNC, SDO, PDO, LSS, CiA 402
    args: tuple[Arg, ...]
    help: str
    execute: Callable = field(compare=False)
    needs_bus: bool = True

    def __post_init__(self):
        positional = [a for a in self.args if a.keyword is None]
        options = [a for a in self.args if a.keyword is not None]
        seen_optional = False
        for i, a in enumerate(positional):
            if seen_optional and not a.optional:
                raise ValueError(f"{self.name}: a required argument after an optional one")
            if a.repeat and i != len(positional) - 1:
                raise ValueError(f"{self.name}: only the last positional argument may repeat")
            seen_optional |= a.optional
        if options and (seen_optional or any(a.repeat for a in positional)):
            raise ValueError(f"{self.name}: options after optional or repeated arguments would be ambiguous")
        # what compile_args needs, worked out once per row
        repeat = positional[-1] if positional and positional[-1].repeat else None
        layout = (tuple(positional[:-1] if repeat else positional), repeat, {a.keyword: a for a in options},
                  tuple(a.name for a in positional if not a.optional))
        object.__setattr__(self, "_layout", layout)
        object.__setattr__(self, "_plain", not options and repeat is None
                           and not any(a.splat for a in self.args))

    @property
    def syntax(self) -> str:
        """The arguments as in the spec, e.g. ``NODE INDEX SUB TYPE [expect VALUE]``."""
        return " ".join(a.usage for a in self.args)

    @property
    def usage(self) -> str:
        return f"{self.name} {self.syntax}".strip()

    @property
    def keywords(self) -> tuple[str, ...]:
        out = []
        for a in self.args:
            if a.keyword:
                out.append(a.keyword)
            out.extend(a.words)
        return tuple(out)


@dataclass
class Command:
    """One compiled command: ready to run, its arguments checked and converted."""

    line: int
    name: str
    args: tuple
    text: str        # the source text (without comment), stripped

    @property
    def spec(self) -> CommandSpec:
        """The command's row of the table."""
        return COMMANDS[self.name]

    @property
    def moves_axis(self) -> bool:
        """May the command set NODE's axis moving: a CiA 402 command that enables or moves
        (``MOTION_COMMANDS``), an SDO write of the controlword 6040h, target position 607Ah or
        target velocity 60FFh, or any RPDO (``PdoWrite``: a drive's RPDOs carry its controlword
        and targets).  The runner quick-stops these drives when a run ends early; the Command
        editor shows the live pose for scripts that have one.  ``Send`` of a raw frame is not
        counted (its COB-ID says nothing certain about a drive)."""
        if self.name == "SdoWrite":
            return self.args[1] in AXIS_OBJECTS
        return self.name in MOTION_COMMANDS or self.name == "PdoWrite"

    def __str__(self) -> str:
        return self.text


@dataclass
class Step:
    """What an executor works with: the server, the cancel event, the line, and the runner's
    state (``runner.redirect_open``, ``runner._bitrate``)."""

    runner: object
    server: object
    cancel: threading.Event
    line: int

    def check_link(self) -> None:
        """A lost link (the adapter unplugged, the network down) ends the step at once: waiting
        longer cannot help, and the run must stop (ScriptError naming the receive error)."""
        network = getattr(self.server, "network", None)
        lost = getattr(network, "link_lost", None) if network is not None else None
        if lost:
            raise ScriptError(self.line, f"the CAN bus is lost ({lost})")

    def wait_chunks(self, total_s: float, step, chunk: float = 0.25):
        """Call ``step(timeout)`` in chunks until it returns without a time-out; cancellable."""
        deadline = clock.monotonic() + total_s
        while True:
            if self.cancel.is_set():
                raise Cancelled()
            self.check_link()
            remaining = deadline - clock.monotonic()
            try:
                step(max(0.001, min(chunk, remaining)))
                return
            except CanOpenTimeoutError:
                if clock.monotonic() >= deadline:
                    raise

    def drive(self, node: int, ms: int = DEFAULT_WAIT_MS) -> "_ScriptDrive":
        """canopen.cia402's master for ``node``: every wait is bounded by ``ms`` and cancellable."""
        return _ScriptDrive(self.server, node, self.cancel, ms / 1000.0, self.check_link)


class _ScriptDrive(cia402.Cia402Master):
    """Cia402Master whose waits end (Cancelled) as soon as the run is cancelled."""

    def __init__(self, server, node, cancel: threading.Event, timeout: float, check_link=None):
        super().__init__(server, node, timeout=timeout, poll=DRIVE_POLL_S)
        self._cancel = cancel
        self._check_link = check_link or (lambda: None)

    def _wait(self, condition, what, timeout=None):
        def checked():
            if self._cancel.is_set():
                raise Cancelled()
            self._check_link()
            return condition()
        return super()._wait(checked, what, timeout)

    def wait_target(self) -> None:
        self._wait(self.target_reached, "target reached")


# ---------------------------------------------------------------------------------------- argument kinds
def _num(name: str, text: str, lo: int, hi: int, *, fmt_hex: bool = False) -> int:
    try:
        v = parse_int(text)
    except ValueError as e:
        raise ArgError(f"{name} {e}") from None
    if not lo <= v <= hi:
        rng = f"{hex_text(lo) if lo else 0} ... {hex_text(hi)}" if fmt_hex else f"{lo} ... {hi}"
        raise ArgError(f"{name} {cut(text)} is out of range ({rng})")
    return v


def integer(name: str, lo: int, hi: int, *, fmt_hex: bool = False, **kw) -> Arg:
    """An integer lo ... hi (decimal, 0x hex or 0b binary)."""
    return Arg(name, lambda t, _v: _num(name, t, lo, hi, fmt_hex=fmt_hex), **kw)


def of_type(name: str, tname: str, **kw) -> Arg:
    """An integer that fits the SDO type ``tname`` (i32, u32, ...)."""
    return Arg(name, lambda t, _v: _value(tname, TYPES[tname], t, name), **kw)


def node(*, broadcast: bool = False) -> Arg:
    return integer("NODE", 0 if broadcast else 1, 127)


def ms(name: str = "MS", lo: int = 1, **kw) -> Arg:
    """Milliseconds lo ... MAX_MS; optional waits default to DEFAULT_WAIT_MS."""
    if kw.get("optional") or kw.get("keyword"):
        kw.setdefault("default", DEFAULT_WAIT_MS)
    return integer(name, lo, MAX_MS, **kw)


def choice(name: str, table, what: str, label: str | None = None, **kw) -> Arg:
    """One of the words of ``table`` (a dict word -> value, or a sequence of words)."""
    mapping = table if isinstance(table, dict) else {w: w for w in table}
    label = label or name

    def parse(text, _values):
        key = text.lower()
        if key not in mapping:
            raise ArgError(f"{label} {quote(text)} is unknown (use {what})")
        return mapping[key]
    return Arg(name, parse, words=tuple(mapping), **kw)


def flag(keyword: str) -> Arg:
    return Arg(keyword.upper(), keyword=keyword, flag=True, default=False)


def _type(text: str, _values=None) -> str:
    if text.lower() not in TYPES:
        raise ArgError(f"TYPE {quote(text)} is unknown (use {TYPE_LIST})")
    return text.lower()


def _value(tname: str, data_type: int, text: str, what: str = "VALUE"):
    if data_type == dt.REAL32:
        if len(text) > MAX_NUMBER_CHARS:
            raise ArgError(f"{what} {quote(text, 20)} is not a number of at most {MAX_NUMBER_CHARS} characters")
        try:
            value = float(parse_int(text)) if is_int_literal(text) else None
        except (ValueError, OverflowError):
            raise ArgError(f"{what} {cut(text)} does not fit f32") from None
        if value is None:
            if not is_float_literal(text):
                raise ArgError(f"{what} {quote(text)} is not a number")
            value = float(text)
            if math.isinf(value) and "inf" not in text.lower():
                raise ArgError(f"{what} {cut(text)} does not fit f32")
        try:
            dt.encode(data_type, value)
        except CanOpenError as e:
            raise ArgError(f"{what} {cut(text)}: {e}") from None
        return value
    try:
        v = parse_int(text)
    except ValueError as e:
        raise ArgError(f"{what} {e}") from None
    lo, hi = dt.limits(data_type)
    if not lo <= v <= hi:
        raise ArgError(f"{what} {cut(text)} does not fit {tname} ({lo} ... {hi})")
    return v


def _sdo_value(text, values):
    return _value(values["TYPE"], TYPES[values["TYPE"]], text)


def _expected_value(text, values):
    tname = values["TYPE"]
    value = _value(tname, TYPES[tname], text, "expected VALUE")
    if TYPES[tname] == dt.REAL32:
        value = dt.decode(dt.REAL32, dt.encode(dt.REAL32, value))   # compare as the drive stores it
    return value


_BYTE = Arg("BYTE", lambda t, _v: _num("BYTE", t, 0, 255), repeat=8, noun="data bytes", collect=bytes)


def _interface(text, _values):
    iface, sep, channel = text.partition(":")
    if not iface:
        raise ArgError("INTERFACE is empty (e.g. Open virtual:robot)")
    try:
        import can.interfaces
        valid = set(can.interfaces.VALID_INTERFACES)
    except Exception:  # pragma: no cover - python-can always provides it
        valid = set()
    if valid and iface.lower() not in valid:
        hint = difflib.get_close_matches(iface.lower(), sorted(valid), n=1) if len(iface) <= 40 else None
        raise ArgError(f"unknown CAN interface {quote(iface)}"
                       + (f" (did you mean {quote(hint[0])}?)" if hint else
                          f" (python-can interfaces: {', '.join(sorted(valid))})"))
    if sep and not channel:
        raise ArgError("CHANNEL after ':' is empty")
    return (iface.lower(), channel if sep else None)


def parse_bus(text: str) -> tuple[str, str | None]:
    """``INTERFACE[:CHANNEL]`` as ``Open`` takes it (the interface checked against python-can's
    list); ValueError with the reason (``mrs script run --bus``, the studio's bus box)."""
    try:
        return _interface(text, {})
    except ArgError as e:
        raise ValueError(str(e)) from None


def _bitrate(text, _values):
    try:
        return parse_bitrate(text)
    except ValueError as e:
        raise ArgError(f"BITRATE {e}") from None


def _lss_node_id(text, _values):
    try:
        v = parse_int(text)
    except ValueError as e:
        raise ArgError(f"N {e}") from None
    if not (1 <= v <= 127 or v == 255):
        raise ArgError(f"N {cut(text)} is out of range (1 ... 127, or 255 for unconfigured)")
    return v


def _drive_mode(text, _values):
    key = text.lower()
    if key in DRIVE_MODES:
        return DRIVE_MODES[key]
    if is_int_literal(text.strip()):
        return _num("MODE", text, -128, 127)
    raise ArgError(f"MODE {quote(text)} is unknown (use profile-position, profile-velocity, homing, "
                   f"pp, pv, hm or a number -128 ... 127)")


# ---------------------------------------------------------------------------------------- compile
def compile_args(spec: CommandSpec, words: list[str]) -> tuple:
    """The converted argument tuple of ``spec`` from the words after the command name, or
    ArgError naming the argument."""
    fixed, repeat, options, required = spec._layout
    n = len(words)
    have = min(n, len(fixed) + (1 if repeat else 0))
    if have < len(required):
        raise ArgError(f"missing {' '.join(required[have:])} (usage: {spec.usage})")
    if spec._plain:                      # positional arguments only: the common case, kept quick
        if n > len(fixed):
            raise ArgError(f"too many arguments: {quote(' '.join(words[len(fixed):]))} (usage: {spec.usage})")
        values: dict[str, object] = {}
        out = []
        for a, w in zip(fixed, words):
            v = values[a.name] = a.parse(w, values)
            out.append(v)
        out.extend(a.default for a in fixed[n:])
        return tuple(out)

    tail = [] if repeat else words[len(fixed):]
    if tail and not options:
        raise ArgError(f"too many arguments: {quote(' '.join(tail))} (usage: {spec.usage})")
    if repeat and n - len(fixed) > repeat.repeat:
        raise ArgError(f"at most {repeat.repeat} {repeat.noun}, got {n - len(fixed)}")

    values = {}
    for a, w in zip(fixed, words):
        values[a.name] = a.parse(w, values)
    for a in fixed[n:]:
        values[a.name] = a.default
    if repeat:
        values[repeat.name] = repeat.collect(repeat.parse(w, values) for w in words[len(fixed):])

    given: set[str] = set()
    i, previous = 0, (fixed[-1].name if fixed else spec.name)
    while i < len(tail):
        key = tail[i].lower()
        a = options.get(key)
        if a is None or key in given:
            if key in given:
                raise ArgError(f"{quote(tail[i])} is given twice (usage: {spec.usage})")
            left = [o for k, o in options.items() if k not in given]
            if not left:
                raise ArgError(f"too many arguments: {quote(' '.join(tail[i:]))} (usage: {spec.usage})")
            alts = [repr(o.usage.strip("[]")) for o in left]
            alts = alts[0] if len(alts) == 1 else ", ".join(alts[:-1]) + " or " + alts[-1]
            raise ArgError(f"expected {alts} after {previous}, got {quote(tail[i])} (usage: {spec.usage})")
        given.add(key)
        if a.flag:
            values[a.name] = True
            i += 1
        else:
            if i + 1 >= len(tail):
                raise ArgError(f"missing {a.name} after {a.keyword} (usage: {spec.usage})")
            values[a.name] = a.parse(tail[i + 1], values)
            i += 2
        previous = a.keyword
    for a in options.values():
        if a.keyword not in given:
            values[a.name] = a.default

    out = []
    for a in spec.args:
        v = values[a.name]
        out.extend(v) if a.splat else out.append(v)
    return tuple(out)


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
    return compile_body(strip_comment(text).strip(), line, suggest)


def compile_body(body: str, line: int, suggest: bool) -> Command | None:
    """Compile the text of one line without its comment (a lexed line)."""
    if not body:
        return None
    parts = body.split()
    key = parts[0].lower()
    spec = _BY_KEY.get(key)
    if spec is None:
        hint = (difflib.get_close_matches(key, list(_BY_KEY), n=1, cutoff=0.6)
                if suggest and len(key) <= 40 else None)
        suggestion = f" (did you mean {_BY_KEY[hint[0]].name}?)" if hint else ""
        raise ScriptError(line, f"unknown command {quote(parts[0])}{suggestion}")
    try:
        args = compile_args(spec, parts[1:])
    except ArgError as e:
        msg = str(e)
        raise ScriptError(line, msg if msg.startswith(spec.name + ":") else f"{spec.name}: {msg}") from None
    except Exception as e:  # a bug in a check must not become a traceback for a user's script
        raise ScriptError(line, f"{spec.name}: cannot compile this line ({type(e).__name__})") from None
    return Command(line, spec.name, args, body)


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
                cmd = compile_body(strip_comment(raw).strip(), n, unknown < MAX_SUGGESTIONS)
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


# ---------------------------------------------------------------------------------------- executors
def _who(n: int) -> str:
    return "all nodes" if n == 0 else f"node {n}"


def show_value(tname: str, value) -> str:
    if tname == "f32":
        return f"{value:g}"
    if tname.startswith("u"):
        digits = {"u8": 2, "u16": 4, "u32": 8}[tname]
        return f"0x{value:0{digits}X} ({value})"
    return str(value)


# CAN
def _x_open(step, iface, channel):
    runner = step.runner
    if runner.redirect_open is not None:
        r_iface, r_channel = runner.redirect_open
        step.server.open(r_iface, r_channel, bitrate=runner._bitrate)
        return f"opened {r_iface}:{r_channel} (instead of {iface}" + (f":{channel})" if channel else ")"), None
    step.server.open(iface, channel, bitrate=runner._bitrate)
    return f"opened {iface}" + (f":{channel}" if channel is not None else ""), None


def _x_init(step, bitrate):
    step.runner._bitrate = bitrate
    step.server.init(bitrate)
    return f"bit rate {format_bitrate(bitrate)}", None


def _x_close(step):
    step.server.close()
    return "closed", None


def _x_sleep(step, ms_):
    deadline = clock.monotonic() + ms_ / 1000.0
    while True:                          # in slices: a lost link ends the sleep (and the run)
        step.check_link()
        left = deadline - clock.monotonic()
        if left <= 0:
            break
        if step.cancel.wait(min(left, 0.1)):
            raise Cancelled()
    return f"slept {ms_} ms", None


def _x_send(step, cob, data):
    step.server.send(cob, data)
    return f"sent 0x{cob:03X} [{len(data)}] {data.hex(' ').upper()}".rstrip(), None


# NMT
def _nmt(method: str, what: str):
    def run(step, n):
        getattr(step.server, method)(n)
        return f"NMT {what} {_who(n)}", None
    return run


def _x_waitbootup(step, n, ms_):
    try:
        step.wait_chunks(ms_ / 1000.0, lambda t: step.server.wait_bootup(n, timeout=t))
    except CanOpenTimeoutError:
        raise ScriptError(step.line, f"time-out: node {n} sent no boot-up message within {ms_} ms") from None
    return f"node {n} booted", None


def _x_waitstate(step, n, state, ms_):
    try:
        step.wait_chunks(ms_ / 1000.0, lambda t: step.server.wait_state(n, state, timeout=t))
    except CanOpenTimeoutError:
        seen = None
        try:
            seen = step.server.node_state(n)
        except Exception:
            pass
        raise ScriptError(step.line, f"time-out: node {n} did not report {state} within {ms_} ms"
                          + (f" (last reported: {seen})" if seen is not None else " (no report at all)")) from None
    return f"node {n} is {state}", None


# SYNC
def _x_sync(step):
    step.server.sync()
    return "SYNC sent", None


# SDO
def _x_sdowrite(step, n, index, sub, tname, value):
    step.server.sdo_write(n, index, sub, dt.encode(TYPES[tname], value))
    return f"node {n} 0x{index:04X}:{sub} := {show_value(tname, value)}", None


def _x_sdoread(step, n, index, sub, tname, expect, within):
    if within is not None and (expect is None or tname == "f32"):
        raise ScriptError(step.line, "within WINDOW needs expect VALUE of an integer type "
                          "(e.g. SdoRead 1 0x6064 0 i32 expect 1000 within 20)")
    data = step.server.sdo_read(n, index, sub)
    dtype = TYPES[tname]
    size = dt.size_of(dtype)
    if len(data) != size:
        raise ScriptError(step.line, f"node {n} 0x{index:04X}:{sub} returned {len(data)} bytes, "
                          f"but {tname} has {size}")
    value = dt.decode(dtype, data)
    if expect is not None and abs(value - expect) > (within or 0):
        raise ScriptError(step.line, f"expect failed: node {n} 0x{index:04X}:{sub} is {show_value(tname, value)}, "
                          f"expected {show_value(tname, expect)}" + (f" within {within}" if within else ""))
    return (f"node {n} 0x{index:04X}:{sub} = {show_value(tname, value)}"
            + ((f" within {within} of {expect}" if within else " as expected") if expect is not None else "")), value


# PDO
def _x_pdowrite(step, n, k, data):
    step.server.pdo_write(n, k, data)
    return f"RPDO{k} of node {n}: {data.hex(' ').upper()}", None


# LSS
def _x_lssswitchglobal(step, mode):
    step.server.lss_switch_global(mode)
    return f"LSS switched to {mode}", None


def _x_lsssetnodeid(step, n):
    step.server.lss_set_node_id(n)
    return f"LSS node-ID {n}", None


def _x_lsssetbittiming(step, index):
    step.server.lss_set_bit_timing(index)
    return f"LSS bit timing {index} ({format_bitrate(BIT_TIMING_TABLE[index])})", None


def _x_lssstore(step):
    step.server.lss_store()
    return "LSS configuration stored", None


# CiA 402 (canopen.cia402.Cia402Master)
def _x_driveenable(step, n, ms_):
    step.drive(n, ms_).enable()
    return f"drive {n}: {cia402.OPERATION_ENABLED}", None


def _x_drivedisable(step, n, ms_):
    step.drive(n, ms_).disable()
    return f"drive {n}: {cia402.READY_TO_SWITCH_ON}", None


def _x_drivefaultreset(step, n, ms_):
    step.drive(n, ms_).fault_reset()
    return f"drive {n}: fault reset, {cia402.SWITCH_ON_DISABLED}", None


def _x_drivequickstop(step, n):
    step.drive(n).quick_stop()
    return f"drive {n}: quick stop", None


def _mode_name(mode: int) -> str:
    return cia402.MODE_NAMES.get(mode, f"mode {mode}")


def _x_drivemode(step, n, mode, ms_):
    step.drive(n, ms_).op_mode = mode
    return f"drive {n}: {_mode_name(mode)}", None


def _x_drivemove(step, n, position, velocity, acceleration, deceleration, relative, queued, nowait, ms_):
    d = step.drive(n, ms_)
    d.move_to(position, velocity, acceleration, deceleration, relative=relative, immediate=not queued,
              wait=not nowait)
    what = f"by {position}" if relative else f"to {position}"
    if nowait:
        return f"drive {n}: moving {what}", None
    actual = d.position
    return f"drive {n}: moved {what}, at {actual}", actual


def _x_drivevelocity(step, n, velocity):
    step.drive(n).set_velocity(velocity)
    return f"drive {n}: {_mode_name(cia402.MODE_PROFILE_VELOCITY)} at {velocity}", None


def _x_drivehoming(step, n, method, ms_):
    d = step.drive(n, ms_)
    d.homing(method)
    actual = d.position
    return f"drive {n}: homing attained" + (f" (method {method})" if method is not None else "") + \
        f", at {actual}", actual


def _x_drivewaittarget(step, n, ms_):
    d = step.drive(n, ms_)
    d.wait_target()
    return f"drive {n}: target reached", None


def _x_drivewaitstate(step, n, state, ms_):
    step.drive(n, ms_).wait_for_state(state)
    return f"drive {n}: {state}", None


def _x_drivestate(step, n, expect):
    state = step.drive(n).state
    if expect is not None and state != expect:
        raise ScriptError(step.line, f"expect failed: drive {n} is {state.replace(' ', '-')}, "
                          f"expected {expect.replace(' ', '-')}")
    return f"drive {n}: {state}" + (" as expected" if expect is not None else ""), state


# ---------------------------------------------------------------------------------------- the table
_TYPE = Arg("TYPE", _type, words=tuple(TYPES))
_INDEX = integer("INDEX", 0, 0xFFFF, fmt_hex=True)
_SUB = integer("SUB", 0, 255)
_NMT_STATE = choice("STATE", tuple(STATES), "pre-operational, operational or stopped")
_DRIVE_STATE = choice("STATE", DRIVE_STATES, ", ".join(DRIVE_STATES))

TABLE: tuple[CommandSpec, ...] = (
    # CAN
    CommandSpec("Open", "CAN", (Arg("INTERFACE[:CHANNEL]", _interface, splat=True),),
                "open a python-can bus, e.g. Open virtual:robot", _x_open, needs_bus=False),
    CommandSpec("Init", "CAN", (Arg("BITRATE", _bitrate),), "set the bit rate (10k ... 1M)", _x_init,
                needs_bus=False),
    CommandSpec("Close", "CAN", (), "close the bus", _x_close, needs_bus=False),
    CommandSpec("Sleep", "CAN", (ms(lo=0),), "wait MS milliseconds", _x_sleep, needs_bus=False),
    CommandSpec("Send", "CAN", (integer("COBID", 0, 0x7FF, fmt_hex=True), replace(_BYTE, optional=True)),
                "send one CAN 2.0A frame", _x_send),
    # NMT
    CommandSpec("StartRemoteNode", "NMT", (node(broadcast=True),), "NMT start (0 = all nodes)",
                _nmt("nmt_start", "start")),
    CommandSpec("StopRemoteNode", "NMT", (node(broadcast=True),), "NMT stop (0 = all nodes)",
                _nmt("nmt_stop", "stop")),
    CommandSpec("EnterPreOperational", "NMT", (node(broadcast=True),), "NMT enter pre-operational (0 = all nodes)",
                _nmt("nmt_pre_operational", "enter pre-operational")),
    CommandSpec("ResetNode", "NMT", (node(broadcast=True),), "NMT reset node (0 = all nodes)",
                _nmt("nmt_reset_node", "reset node")),
    CommandSpec("ResetCommunication", "NMT", (node(broadcast=True),), "NMT reset communication (0 = all nodes)",
                _nmt("nmt_reset_communication", "reset communication")),
    CommandSpec("WaitBootup", "NMT", (node(), ms(optional=True)), "wait for the node's boot-up message",
                _x_waitbootup),
    CommandSpec("WaitState", "NMT", (node(), _NMT_STATE, ms(optional=True)),
                "wait until the node reports pre-operational, operational or stopped", _x_waitstate),
    # SYNC
    CommandSpec("Sync", "SYNC", (), "send one SYNC object", _x_sync),
    # SDO
    CommandSpec("SdoWrite", "SDO", (node(), _INDEX, _SUB, _TYPE, Arg("VALUE", _sdo_value)), "SDO download",
                _x_sdowrite),
    CommandSpec("SdoRead", "SDO", (node(), _INDEX, _SUB, _TYPE, Arg("VALUE", _expected_value, keyword="expect"),
                                   integer("WINDOW", 0, 0xFFFFFFFF, keyword="within")),
                "SDO upload (optionally checked, exactly or within WINDOW)", _x_sdoread),
    # PDO
    CommandSpec("PdoWrite", "PDO", (node(), integer("N", 1, 4), _BYTE), "send RPDO N (1 ... 4) of NODE",
                _x_pdowrite),
    # LSS
    CommandSpec("LssSwitchGlobal", "LSS", (choice("configuration|waiting", LSS_MODES, "configuration or waiting",
                                                  label="MODE"),),
                "switch all LSS slaves' mode", _x_lssswitchglobal),
    CommandSpec("LssSetNodeId", "LSS", (Arg("N", _lss_node_id),),
                "configure the node-ID of the slave in configuration mode", _x_lsssetnodeid),
    CommandSpec("LssSetBitTiming", "LSS", (integer("INDEX", 0, 8),), "configure the bit timing (0 = 1M ... 8 = 10k)",
                _x_lsssetbittiming),
    CommandSpec("LssStore", "LSS", (), "store the LSS configuration", _x_lssstore),
    # CiA 402 drives (canopen.cia402.Cia402Master, over SDO; every wait polls the statusword)
    CommandSpec("DriveEnable", "CiA 402", (node(), ms(optional=True)),
                "to Operation enabled from any state (a fault is reset first)", _x_driveenable),
    CommandSpec("DriveDisable", "CiA 402", (node(), ms(optional=True)),
                "shutdown: to Ready to switch on (power stage off)", _x_drivedisable),
    CommandSpec("DriveQuickStop", "CiA 402", (node(),), "quick stop (controlword 0x02)", _x_drivequickstop),
    CommandSpec("DriveFaultReset", "CiA 402", (node(), ms(optional=True)),
                "reset a fault: to Switch on disabled", _x_drivefaultreset),
    CommandSpec("DriveMode", "CiA 402", (node(), Arg("MODE", _drive_mode, words=tuple(DRIVE_MODES)),
                                         ms(optional=True)),
                "set the mode of operation (6060h) and wait until 6061h shows it", _x_drivemode),
    CommandSpec("DriveMove", "CiA 402", (node(), of_type("POSITION", "i32"),
                                         of_type("V", "u32", keyword="velocity"),
                                         of_type("A", "u32", keyword="acceleration"),
                                         of_type("D", "u32", keyword="deceleration"),
                                         flag("relative"), flag("queued"), flag("nowait"),
                                         ms(keyword="timeout")),
                "profile position move; waits for target reached unless nowait", _x_drivemove),
    CommandSpec("DriveVelocity", "CiA 402", (node(), of_type("VELOCITY", "i32")),
                "profile velocity mode with this target velocity (60FFh)", _x_drivevelocity),
    CommandSpec("DriveHoming", "CiA 402", (node(), integer("M", -128, 127, keyword="method"),
                                           ms(keyword="timeout")),
                "homing mode; waits for homing attained", _x_drivehoming),
    CommandSpec("DriveWaitTarget", "CiA 402", (node(), ms(optional=True)),
                "wait for target reached (statusword bit 10)", _x_drivewaittarget),
    CommandSpec("DriveWaitState", "CiA 402", (node(), _DRIVE_STATE, ms(optional=True)),
                "wait until the drive is in STATE", _x_drivewaitstate),
    CommandSpec("DriveState", "CiA 402", (node(), Arg("STATE", _DRIVE_STATE.parse, keyword="expect",
                                                      words=_DRIVE_STATE.words)),
                "read the CiA 402 state (optionally checked)", _x_drivestate),
)

#: the CiA 402 commands that may set an axis moving (Command.moves_axis); DriveEnable too: in
#: profile velocity mode it starts the axis towards the target velocity
MOTION_COMMANDS = frozenset({"DriveEnable", "DriveMove", "DriveVelocity", "DriveHoming"})
#: the objects whose SDO write may set an axis moving: controlword, target position, target velocity
AXIS_OBJECTS = frozenset({0x6040, 0x607A, 0x60FF})
#: canonical command name -> CommandSpec (for the runner, the editor's highlighter and completion)
COMMANDS: dict[str, CommandSpec] = {spec.name: spec for spec in TABLE}
_BY_KEY: dict[str, CommandSpec] = {spec.name.lower(): spec for spec in TABLE}
#: every argument word of the language (``expect``, NMT states, LSS modes, CiA 402 states,
#: modes and options) but the SDO types, for the editor
KEYWORDS: tuple[str, ...] = tuple(dict.fromkeys(w for spec in TABLE for w in spec.keywords if w not in TYPES))
