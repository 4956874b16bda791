"""Untrusted text in messages: the one place that makes it safe to print.

Names, member names, attribute values and hrefs come from project files that anyone may have
written.  Printed raw, a newline in a block name forges a second ``robot.xml:99: ...`` line and
an ANSI escape sequence in a member name drives the terminal.  :func:`clean` replaces every
control character (C0, DEL, C1, line and paragraph separators, bidirectional overrides) by a
visible escape such as ``\\n`` or ``\\x1b``; :func:`quote` also puts the text in double quotes
(escaping ``"`` and ``\\``) for names inside a message.  :class:`core.world.project.ProjectIssue`
cleans every message it prints, so a message stays one line even when a caller forgets.
"""
from __future__ import annotations

import unicodedata

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
_BIDI = set("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")
#: longest untrusted text shown in one message (the rest is elided)
MAX_SHOWN = 200


def _unsafe(ch: str) -> bool:
    if ch in _BIDI:
        return True
    cat = unicodedata.category(ch)
    return cat in ("Cc", "Zl", "Zp", "Cs")


def _escape(ch: str) -> str:
    if ch in _NAMED:
        return _NAMED[ch]
    o = ord(ch)
    return f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}"


def clean(text: object, limit: int | None = None) -> str:
    """``text`` with every control character replaced by a visible escape (one printable line)."""
    s = str(text)
    if limit is not None and len(s) > limit:
        s = s[:limit] + "..."
    if s.isprintable() and not any(ch in _BIDI for ch in s):
        return s
    return "".join(_escape(ch) if _unsafe(ch) else ch for ch in s)


def quote(text: object) -> str:
    """``text`` in double quotes, escaped: for a name inside a message."""
    s = str(text)
    if len(s) > MAX_SHOWN:
        s = s[:MAX_SHOWN] + "..."
    return '"' + clean(s.replace("\\", "\\\\").replace('"', '\\"')) + '"'
