"""Find / replace bar for the script editor (Ctrl+F, Ctrl+H, F3, Shift+F3, Esc)."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QTextCursor, QTextDocument
from PySide6.QtWidgets import QCheckBox, QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit, QPushButton, QWidget

from .. import messages


class FindReplaceBar(QWidget):
    def __init__(self, editor: QPlainTextEdit, parent: QWidget | None = None):
        super().__init__(parent)
        self.editor = editor
        self.find_edit = QLineEdit(placeholderText="Find")
        self.replace_edit = QLineEdit(placeholderText="Replace with")
        self.case = QCheckBox("Match case")
        self.status = messages.plain_label()  # quotes the searched text
        self.btn_next = QPushButton("Next")
        self.btn_prev = QPushButton("Previous")
        self.btn_replace = QPushButton("Replace")
        self.btn_all = QPushButton("Replace all")
        close = QPushButton("✕")
        close.setFlat(True)
        close.setToolTip("Close (Esc)")
        lay = QHBoxLayout(self)
        lay.setContentsMargins(4, 2, 4, 2)
        for w in (QLabel("Find:"), self.find_edit, self.btn_next, self.btn_prev, self.case, QLabel("Replace:"),
                  self.replace_edit, self.btn_replace, self.btn_all, self.status, close):
            lay.addWidget(w)
        lay.addStretch(1)
        self.find_edit.returnPressed.connect(self.find_next)
        self.replace_edit.returnPressed.connect(self.replace)
        self.btn_next.clicked.connect(self.find_next)
        self.btn_prev.clicked.connect(self.find_previous)
        self.btn_replace.clicked.connect(self.replace)
        self.btn_all.clicked.connect(self.replace_all)
        close.clicked.connect(self.hide)
        self.hide()

    def keyPressEvent(self, event) -> None:  # noqa: N802
        if event.key() == Qt.Key.Key_Escape:
            self.hide()
            self.editor.setFocus()
            return
        super().keyPressEvent(event)

    def open(self, replace: bool = False) -> None:
        selected = self.editor.textCursor().selectedText()
        if selected and "\u2029" not in selected:
            self.find_edit.setText(selected)
        self.show()
        (self.replace_edit if replace and self.find_edit.text() else self.find_edit).setFocus()
        self.find_edit.selectAll()

    def _flags(self, backward: bool = False):
        flags = QTextDocument.FindFlag(0)
        if self.case.isChecked():
            flags |= QTextDocument.FindFlag.FindCaseSensitively
        if backward:
            flags |= QTextDocument.FindFlag.FindBackward
        return flags

    def _find(self, backward: bool) -> bool:
        text = self.find_edit.text()
        if not text:
            return False
        if self.editor.find(text, self._flags(backward)):
            self.status.setText("")
            return True
        # wrap around
        cursor = self.editor.textCursor()
        cursor.movePosition(QTextCursor.MoveOperation.End if backward else QTextCursor.MoveOperation.Start)
        self.editor.setTextCursor(cursor)
        found = self.editor.find(text, self._flags(backward))
        self.status.setText("wrapped" if found else "not found")
        return found

    def find_next(self) -> bool:
        return self._find(False)

    def find_previous(self) -> bool:
        return self._find(True)

    def _matches(self, selected: str) -> bool:
        text = self.find_edit.text()
        return selected == text if self.case.isChecked() else selected.lower() == text.lower()

    def replace(self) -> bool:
        """Replace the current match (if the selection is one) and find the next."""
        if self.editor.isReadOnly():
            return False
        cursor = self.editor.textCursor()
        if cursor.hasSelection() and self._matches(cursor.selectedText()):
            cursor.insertText(self.replace_edit.text())
        return self.find_next()

    def replace_all(self) -> int:
        text = self.find_edit.text()
        if not text or self.editor.isReadOnly():
            return 0
        doc = self.editor.document()
        cursor = QTextCursor(doc)
        count = 0
        cursor.beginEditBlock()
        found = doc.find(text, 0, self._flags())
        while not found.isNull():
            found.insertText(self.replace_edit.text())
            count += 1
            found = doc.find(text, found.position(), self._flags())
        cursor.endEditBlock()
        self.status.setText(f"{count} replaced")
        return count
