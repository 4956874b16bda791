"""The lexer of CANopen scripts (``.cos``, ``docs/spec/canopen-script.md``): lines, comments,
words and number literals, all bounded.

Lines end at ``\\n`` (a ``\\r`` right before it belongs to the line ending) and nowhere else;
any other control character, the Unicode line separators and the bidirectional overrides are an
error naming the line and column, even in a comment (issue 15: ``str.splitlines()`` would end
a line there, so a comment could hide a command that moves a motor).
"""
from __future__ import annotations

import re

from .lss import BIT_TIMING_TABLE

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

#: the bit rates ``Init`` accepts (the CiA 301 bit-timing table)
BITRATES = tuple(sorted(BIT_TIMING_TABLE.values()))

_INT_RE = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[bB][01]+|[0-9]+)\Z")
_FLOAT_RE = re.compile(r"[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|inf|nan)\Z",
                       re.IGNORECASE | re.ASCII)
_BITRATE_RE = re.compile(r"(\d+(?:\.\d+)?)([kKmM]?)\Z", re.ASCII)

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


def quote(text: str, limit: int = 40) -> str:
    """``repr`` of untrusted text for a message, cut to about ``limit`` characters."""
    if len(text) > limit:
        return repr(text[:limit]) + f"... ({len(text)} characters)"
    return repr(text)


def cut(text: str, limit: int = 20) -> str:
    """Text already known to be a number literal, cut to about ``limit`` characters."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def hex_text(value: int, digits: int = 0) -> str:
    return f"0x{value:0{digits}X}" if value >= 0 else f"-0x{-value:0{digits}X}"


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


def comment_text(text: str) -> str:
    """``text`` made safe to put in a comment: every character a line may not hold (a newline
    among them, which would end the comment and start a command) becomes a visible ``\\uXXXX``.
    Generated scripts (``core.drive.drives.export_script``) put names from project files through it."""
    return _FORBIDDEN_RE.sub(lambda m: f"\\u{ord(m.group()):04x}", str(text))


def strip_comment(line: str) -> str:
    """The line without its ``#`` or ``//`` comment (whichever starts first).  A ``//`` right
    after ``:`` is a URL's (``Open remote:ws://host:54701/``), not a comment."""
    m = _COMMENT_RE.search(line)
    return line[:m.start()] if m else line


#: where a comment starts: ``#``, or ``//`` not right after ``:`` (the highlighter has the same rule)
_COMMENT_RE = re.compile(r"#|(?<!:)//")


def is_int_literal(text: str) -> bool:
    return bool(_INT_RE.match(text))


def is_float_literal(text: str) -> bool:
    return bool(_FLOAT_RE.match(text))


def parse_int(text: str) -> int:
    """Decimal ``-12``, hexadecimal ``0x6040`` or binary ``0b1010``; ValueError otherwise
    (also for literals longer than MAX_NUMBER_CHARS)."""
    t = text.strip()
    if len(t) > MAX_NUMBER_CHARS:
        raise ValueError(f"{quote(text, 20)} is not a number of at most {MAX_NUMBER_CHARS} characters")
    if not _INT_RE.match(t):
        raise ValueError(f"{quote(text)} is not a number (write decimal 12, hexadecimal 0x0C or binary 0b1100)")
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
        raise ValueError(f"{quote(text)} is not a bit rate (write e.g. 500000, 500k or 1M)")
    if value not in BITRATES:
        raise ValueError(f"{cut(text.strip())} is not a CANopen bit rate (use one of "
                         f"{', '.join(format_bitrate(b) for b in BITRATES)})")
    return int(value)


def format_bitrate(bitrate: int) -> str:
    if bitrate % 1_000_000 == 0:
        return f"{bitrate // 1_000_000}M"
    if bitrate % 1000 == 0:
        return f"{bitrate // 1000}k"
    return str(bitrate)
