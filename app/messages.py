"""Message boxes and labels that show text from outside the studio as plain text.

File names, project and block names, error texts of the parser or the bus are untrusted: Qt's
default ``Qt.AutoText`` renders anything that *looks* like HTML (``<b>x</b>.mrp`` shows a bold
"x"), and the static ``QMessageBox.critical`` & co. cannot be told otherwise.  Every studio
window shows such text through this module, which owns the rule: ``Qt.PlainText`` always.

Tests replace :func:`question` (and the others) with ``monkeypatch.setattr(messages, ...)``.
"""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QMessageBox, QWidget

SB = QMessageBox.StandardButton
Icon = QMessageBox.Icon


def plain(label: QLabel) -> QLabel:
    """``label`` set to show its text literally (never as rich text); returns it."""
    label.setTextFormat(Qt.TextFormat.PlainText)
    return label


def plain_label(text: str = "", parent: QWidget | None = None) -> QLabel:
    """A QLabel that shows ``text`` literally."""
    return plain(QLabel(text, parent))


def message_box(parent: QWidget | None, icon: QMessageBox.Icon, title: str, text: str,
                buttons: QMessageBox.StandardButton = SB.Ok,
                default: QMessageBox.StandardButton = SB.NoButton) -> QMessageBox:
    """A modal message box whose text is plain text (not shown yet: ``exec()`` it)."""
    box = QMessageBox(icon, title, text, buttons, parent)
    box.setTextFormat(Qt.TextFormat.PlainText)
    if default != SB.NoButton:
        box.setDefaultButton(default)
    return box


def _run(box: QMessageBox) -> QMessageBox.StandardButton:
    box.exec()
    button = box.clickedButton()
    return box.standardButton(button) if button is not None else SB.Cancel


def critical(parent: QWidget | None, title: str, text: str) -> QMessageBox.StandardButton:
    return _run(message_box(parent, Icon.Critical, title, text))


def warning(parent: QWidget | None, title: str, text: str) -> QMessageBox.StandardButton:
    return _run(message_box(parent, Icon.Warning, title, text))


def information(parent: QWidget | None, title: str, text: str) -> QMessageBox.StandardButton:
    return _run(message_box(parent, Icon.Information, title, text))


def question(parent: QWidget | None, title: str, text: str,
             buttons: QMessageBox.StandardButton = SB.Yes | SB.No,
             default: QMessageBox.StandardButton = SB.NoButton) -> QMessageBox.StandardButton:
    return _run(message_box(parent, Icon.Question, title, text, buttons, default))
