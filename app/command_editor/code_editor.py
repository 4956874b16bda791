"""A QPlainTextEdit with a line-number gutter (the Qt "Code Editor" example), error marks,
a highlighted "running" line and completion of command names."""
from __future__ import annotations

from PySide6.QtCore import QPoint, QRect, QSize, Qt, QStringListModel, Signal
from PySide6.QtGui import QColor, QFontDatabase, QPainter, QTextCursor, QTextFormat
from PySide6.QtWidgets import QCompleter, QPlainTextEdit, QTextEdit, QToolTip, QWidget

from canopen.script import COMMANDS, KEYWORDS, TYPES

from .highlighter import ScriptHighlighter

ERROR_BG = QColor("#fde2e1")
ERROR_MARK = QColor("#d73a49")
RUN_BG = QColor("#fff3b0")
CURRENT_BG = QColor("#eef3fb")


class LineNumberArea(QWidget):
    def __init__(self, editor: "CodeEditor"):
        super().__init__(editor)
        self.editor = editor
        self.setMouseTracking(True)

    def sizeHint(self) -> QSize:  # noqa: N802
        return QSize(self.editor.line_number_area_width(), 0)

    def paintEvent(self, event) -> None:  # noqa: N802
        self.editor.paint_line_numbers(event)

    def mouseMoveEvent(self, event) -> None:  # noqa: N802
        line = self.editor.line_at(event.position().y())
        msg = self.editor.error_lines().get(line)
        if msg:
            QToolTip.showText(event.globalPosition().toPoint(), f"line {line}: {msg}", self)
        else:
            QToolTip.hideText()

    def mousePressEvent(self, event) -> None:  # noqa: N802
        line = self.editor.line_at(event.position().y())
        if line:
            self.editor.go_to_line(line)


class CodeEditor(QPlainTextEdit):
    """The script text.  ``set_errors({line: message})`` marks lines in the gutter;
    ``set_running_line(n)`` highlights the step being run."""

    errorsChanged = Signal()

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        font = QFontDatabase.systemFont(QFontDatabase.SystemFont.FixedFont)
        font.setPointSize(max(font.pointSize(), 10))
        self.setFont(font)
        self.setLineWrapMode(QPlainTextEdit.LineWrapMode.NoWrap)
        self.setTabStopDistance(4 * self.fontMetrics().horizontalAdvance(" "))
        self._errors: dict[int, str] = {}
        self._running: int | None = None
        self._failed: int | None = None
        self.highlighter = ScriptHighlighter(self.document())
        self.gutter = LineNumberArea(self)
        self.blockCountChanged.connect(self._update_gutter_width)
        self.updateRequest.connect(self._update_gutter)
        self.cursorPositionChanged.connect(self._update_selections)
        self._update_gutter_width()
        self._update_selections()
        # completion of command names (and of types / keywords after the first word)
        words = sorted(COMMANDS) + sorted(TYPES) + sorted(KEYWORDS)
        self.completer = QCompleter(self)
        self.completer.setModel(QStringListModel(words, self.completer))
        self.completer.setCaseSensitivity(Qt.CaseSensitivity.CaseInsensitive)
        self.completer.setCompletionMode(QCompleter.CompletionMode.PopupCompletion)
        self.completer.setWidget(self)
        self.completer.activated.connect(self.insert_completion)

    # ------------------------------------------------------------------ gutter
    def line_number_area_width(self) -> int:
        digits = len(str(max(1, self.blockCount())))
        return 18 + self.fontMetrics().horizontalAdvance("9") * max(3, digits)

    def _update_gutter_width(self, *_):
        self.setViewportMargins(self.line_number_area_width(), 0, 0, 0)

    def _update_gutter(self, rect, dy):
        if dy:
            self.gutter.scroll(0, dy)
        else:
            self.gutter.update(0, rect.y(), self.gutter.width(), rect.height())
        if rect.contains(self.viewport().rect()):
            self._update_gutter_width()

    def resizeEvent(self, event) -> None:  # noqa: N802
        super().resizeEvent(event)
        cr = self.contentsRect()
        self.gutter.setGeometry(QRect(cr.left(), cr.top(), self.line_number_area_width(), cr.height()))

    def paint_line_numbers(self, event) -> None:
        painter = QPainter(self.gutter)
        painter.fillRect(event.rect(), QColor("#f3f4f6"))
        block = self.firstVisibleBlock()
        number = block.blockNumber() + 1
        top = round(self.blockBoundingGeometry(block).translated(self.contentOffset()).top())
        bottom = top + round(self.blockBoundingRect(block).height())
        h = self.fontMetrics().height()
        w = self.gutter.width()
        while block.isValid() and top <= event.rect().bottom():
            if block.isVisible() and bottom >= event.rect().top():
                if number in self._errors:
                    painter.setBrush(ERROR_MARK)
                    painter.setPen(Qt.PenStyle.NoPen)
                    d = min(h - 4, 10)
                    painter.drawEllipse(4, top + (h - d) // 2, d, d)
                    painter.setPen(ERROR_MARK)
                elif number == self._running:
                    painter.setBrush(QColor("#e0a800"))
                    painter.setPen(Qt.PenStyle.NoPen)
                    d = min(h - 4, 10)
                    painter.drawPolygon([_pt(4, top + 2), _pt(4 + d, top + h // 2), _pt(4, top + h - 2)])
                    painter.setPen(QColor("#6b5000"))
                else:
                    painter.setPen(QColor("#8a8f98"))
                painter.drawText(0, top, w - 4, h, Qt.AlignmentFlag.AlignRight, str(number))
            block = block.next()
            top = bottom
            bottom = top + round(self.blockBoundingRect(block).height())
            number += 1
        painter.end()

    def line_at(self, y: float) -> int:
        """1-based line at gutter/viewport y, or 0."""
        block = self.firstVisibleBlock()
        while block.isValid():
            geo = self.blockBoundingGeometry(block).translated(self.contentOffset())
            if geo.top() <= y < geo.bottom():
                return block.blockNumber() + 1
            if geo.top() > y:
                break
            block = block.next()
        return 0

    # ------------------------------------------------------------------ marks
    def set_errors(self, errors: dict[int, str] | list[tuple[int, str]]) -> None:
        if not isinstance(errors, dict):
            merged: dict[int, str] = {}
            for line, msg in errors:
                merged[line] = merged[line] + "; " + msg if line in merged else msg
            errors = merged
        self._errors = dict(errors)
        self._update_selections()
        self.gutter.update()
        self.errorsChanged.emit()

    def error_lines(self) -> dict[int, str]:
        return dict(self._errors)

    def set_running_line(self, line: int | None) -> None:
        self._running = line
        if line:
            self.go_to_line(line, focus=False)
        self._update_selections()
        self.gutter.update()

    def running_line(self) -> int | None:
        return self._running

    def _line_selection(self, line: int, color: QColor) -> QTextEdit.ExtraSelection | None:
        block = self.document().findBlockByNumber(line - 1)
        if not block.isValid():
            return None
        sel = QTextEdit.ExtraSelection()
        sel.format.setBackground(color)
        sel.format.setProperty(QTextFormat.Property.FullWidthSelection, True)
        sel.cursor = QTextCursor(block)
        sel.cursor.clearSelection()
        return sel

    def _update_selections(self) -> None:
        sels = []
        if not self.isReadOnly():
            cur = QTextEdit.ExtraSelection()
            cur.format.setBackground(CURRENT_BG)
            cur.format.setProperty(QTextFormat.Property.FullWidthSelection, True)
            cur.cursor = self.textCursor()
            cur.cursor.clearSelection()
            sels.append(cur)
        for line in self._errors:
            s = self._line_selection(line, ERROR_BG)
            if s:
                sels.append(s)
        if self._running:
            s = self._line_selection(self._running, RUN_BG)
            if s:
                sels.append(s)
        self.setExtraSelections(sels)

    def go_to_line(self, line: int, focus: bool = True) -> None:
        block = self.document().findBlockByNumber(max(0, line - 1))
        if not block.isValid():
            return
        cursor = QTextCursor(block)
        self.setTextCursor(cursor)
        self.centerCursor()
        if focus:
            self.setFocus()

    def current_line(self) -> int:
        return self.textCursor().blockNumber() + 1

    # ------------------------------------------------------------------ completion
    def _word_before_cursor(self) -> str:
        text = self.textCursor().block().text()[:self.textCursor().positionInBlock()]
        i = len(text)
        while i > 0 and (text[i - 1].isalnum() or text[i - 1] in "-_"):
            i -= 1
        return text[i:]

    def insert_completion(self, word: str) -> None:
        prefix = self.completer.completionPrefix()
        tc = self.textCursor()
        tc.movePosition(QTextCursor.MoveOperation.Left, QTextCursor.MoveMode.KeepAnchor, len(prefix))
        tc.insertText(word + " ")
        self.setTextCursor(tc)

    def complete(self, force: bool = False) -> bool:
        """Show the completion popup for the word before the cursor; True if shown."""
        prefix = self._word_before_cursor()
        if not force and (len(prefix) < 2 or prefix[0].isdigit() or prefix[0] in "+-"):
            self.completer.popup().hide()
            return False
        self.completer.setCompletionPrefix(prefix)
        if self.completer.completionCount() == 0:
            self.completer.popup().hide()
            return False
        if self.completer.completionCount() == 1 and self.completer.currentCompletion().lower() == prefix.lower():
            self.completer.popup().hide()
            return False
        self.completer.popup().setCurrentIndex(self.completer.completionModel().index(0, 0))
        rect = self.cursorRect()
        rect.setWidth(self.completer.popup().sizeHintForColumn(0)
                      + self.completer.popup().verticalScrollBar().sizeHint().width() + 8)
        rect.translate(self.viewportMargins().left(), 0)
        self.completer.complete(rect)
        return True

    def keyPressEvent(self, event) -> None:  # noqa: N802
        popup = self.completer.popup()
        if popup.isVisible() and event.key() in (Qt.Key.Key_Enter, Qt.Key.Key_Return, Qt.Key.Key_Escape,
                                                 Qt.Key.Key_Tab, Qt.Key.Key_Backtab):
            event.ignore()    # the completer handles these
            return
        if event.key() == Qt.Key.Key_Space and event.modifiers() & Qt.KeyboardModifier.ControlModifier:
            self.complete(force=True)
            return
        super().keyPressEvent(event)
        text = event.text()
        if text and (text.isalnum() or text in "-_"):
            self.complete()
        elif popup.isVisible():
            popup.hide()

    def setReadOnly(self, ro: bool) -> None:  # noqa: N802
        super().setReadOnly(ro)
        self._update_selections()


def _pt(x, y) -> QPoint:
    return QPoint(int(x), int(y))


__all__ = ["CodeEditor", "LineNumberArea"]
