"""Syntax highlighting of CANopen scripts (``docs/spec/canopen-script.md``)."""
from __future__ import annotations

import re

from PySide6.QtCore import QRegularExpression
from PySide6.QtGui import QColor, QFont, QSyntaxHighlighter, QTextCharFormat

from canopen.script import COMMANDS, KEYWORDS, TYPES


def _fmt(color: str, bold: bool = False, italic: bool = False) -> QTextCharFormat:
    f = QTextCharFormat()
    f.setForeground(QColor(color))
    if bold:
        f.setFontWeight(QFont.Weight.Bold)
    if italic:
        f.setFontItalic(True)
    return f


#: token class -> format (exposed for tests and the docs)
FORMATS = {
    "command": _fmt("#1f4fbf", bold=True),
    "number": _fmt("#a0307a"),
    "type": _fmt("#0b7a75", bold=True),
    "keyword": _fmt("#8a5a00", bold=True),
    "comment": _fmt("#6a737d", italic=True),
    "bus": _fmt("#2e7d32"),
}

_WORDS = "|".join(sorted((re.escape(n) for n in COMMANDS), key=len, reverse=True))
# the argument words of the command table (expect, states, modes, options), longest first
_KEYWORDS = "|".join(sorted((re.escape(w) for w in KEYWORDS), key=len, reverse=True))
_RULES = [
    ("command", QRegularExpression(rf"^\s*({_WORDS})\b", QRegularExpression.PatternOption.CaseInsensitiveOption)),
    ("bus", QRegularExpression(r"(?<=\bOpen\s)\s*\S+", QRegularExpression.PatternOption.CaseInsensitiveOption)),
    ("type", QRegularExpression(rf"\b({'|'.join(TYPES)})\b", QRegularExpression.PatternOption.CaseInsensitiveOption)),
    ("keyword", QRegularExpression(rf"(?<![\w-])({_KEYWORDS})(?![\w-])",
                                   QRegularExpression.PatternOption.CaseInsensitiveOption)),
    ("number", QRegularExpression(r"(?<![\w.])[+-]?(0[xX][0-9A-Fa-f]+|0[bB][01]+|\d+(\.\d+)?([eE][+-]?\d+)?[kKmM]?)\b")),
]
_COMMENT = QRegularExpression(r"(#|(?<!:)//).*$")   # as canopen.script_lexer.strip_comment: not ws://


class ScriptHighlighter(QSyntaxHighlighter):
    """Commands, numbers (decimal, 0x hex, 0b binary, bit rates), SDO types, keywords
    (``canopen.script.KEYWORDS``: ``expect``, NMT and CiA 402 states, LSS and CiA 402 modes,
    the CiA 402 options) and comments (``#`` and ``//``)."""

    def highlightBlock(self, text: str) -> None:  # noqa: N802 (Qt name)
        m = _COMMENT.match(text)
        comment_at = m.capturedStart() if m.hasMatch() else len(text)
        for kind, rx in _RULES:
            it = rx.globalMatch(text)
            while it.hasNext():
                mm = it.next()
                group = 1 if kind in ("command", "type", "keyword") else 0
                start, length = mm.capturedStart(group), mm.capturedLength(group)
                if start < comment_at:
                    self.setFormat(start, min(length, comment_at - start), FORMATS[kind])
        if comment_at < len(text):
            self.setFormat(comment_at, len(text) - comment_at, FORMATS["comment"])
