"""The Command editor's files: a new script, .cos files, scripts stored in the project, and
the go-to-line dialog.  Functions of the window (``w``, an
:class:`app.command_editor.window.CommandEditor`, whose methods of the same names call them);
a file is read as ``mrs script`` reads it (:func:`core.session.script_session.read_script`)."""
from __future__ import annotations

import os
import re

from PySide6.QtWidgets import QFileDialog, QInputDialog

from core.session.script_session import ScriptFileError, read_script

_HREF_RE = re.compile(r"^[A-Za-z0-9_\-./ ]+\.cos$")

NEW_SCRIPT = """# CANopen script: one command per line, '#' or '//' start a comment
Open virtual:robot
Init 500k
StartRemoteNode 1
SdoRead 1 0x1000 0 u32            // device type
"""


def new_script(w) -> None:
    if not w.confirm_discard():
        return
    w.file_path = w.project_href = None
    w.set_text(NEW_SCRIPT)
    w.update_title()


def open_dialog(w) -> None:
    if not w.confirm_discard():
        return
    name, _ = QFileDialog.getOpenFileName(w, "Open CANopen script", start_dir(w),
                                          "CANopen scripts (*.cos);;All files (*)")
    if name:
        w.open_file(name)


def start_dir(w) -> str:
    if w.file_path:
        return os.path.dirname(w.file_path)
    if w.engine.location:
        return os.path.dirname(os.path.abspath(w.engine.location))
    return os.getcwd()


def open_file(w, path: str) -> bool:
    try:
        text = read_script(path)     # bounded, as mrs script reads it
    except ScriptFileError as e:
        if e.unreadable:
            return w.fail(f"Cannot open {path}: {e.message}")
        return w.fail(f"{path}:{e.line}: {e.message}" if e.line else f"Cannot open {path}: {e.message}")
    w.file_path, w.project_href = str(path), None
    w.set_text(text)
    w.update_title()
    w.show_status(f"Opened {path}")
    return True


def save(w) -> bool:
    if w.file_path:
        return w.save_file(w.file_path)
    if w.project_href:
        return w.save_to_project(w.project_href)
    return w.save_as_dialog()


def save_as_dialog(w) -> bool:
    name, _ = QFileDialog.getSaveFileName(w, "Save CANopen script", os.path.join(start_dir(w), "script.cos"),
                                          "CANopen scripts (*.cos);;All files (*)")
    return w.save_file(name) if name else False


def save_file(w, path: str) -> bool:
    from core.world.project import atomic_write

    try:
        atomic_write(path, w.text().encode("utf-8"))
    except OSError as e:
        return w.fail(f"Cannot save {path}: {e.strerror or e}")
    w.file_path, w.project_href = str(path), None
    w.editor.document().setModified(False)
    w.update_title()
    w.show_status(f"Saved {path}")
    return True

# -- scripts inside the project


def project_scripts(w) -> list[str]:
    return list(w.engine.project.scripts)


def fill_project_menu(w) -> None:
    w.project_menu.clear()
    scripts = w.project_scripts()
    if not scripts:
        a = w.project_menu.addAction("(the project has no scripts)")
        a.setEnabled(False)
    for href in scripts:
        w.project_menu.addAction(href, lambda h=href: w.confirm_discard() and w.open_project_script(h))


def open_project_script(w, href: str) -> bool:
    project = w.engine.project
    if href not in project.files:
        return w.fail(f"The project has no entry {href}")
    try:
        text = project.script_text(href)
    except UnicodeDecodeError:
        return w.fail(f"{href}: not UTF-8 text")
    w.project_href, w.file_path = href, None
    w.set_text(text)
    w.update_title()
    w.show_status(f"Opened {href} from the project")
    return True


def save_to_project_dialog(w) -> bool:
    default = w.project_href or "scripts/script.cos"
    href, ok = QInputDialog.getText(w, "Save into project", "Entry name in the project:", text=default)
    return w.save_to_project(href.strip()) if ok and href.strip() else False


def save_to_project(w, href: str) -> bool:
    """Store the script as ``href`` (e.g. ``scripts/path.cos``) in the engine's project; the
    project becomes unsaved (File > Save in the studio writes it)."""
    href = href.replace("\\", "/").strip()
    parts = href.split("/")
    if not _HREF_RE.match(href) or href.startswith("/") or ".." in parts or "" in parts:
        return w.fail(f"{href!r} is not a script entry name: use e.g. scripts/drives.cos")
    project = w.engine.project
    project.files[href] = w.text().encode("utf-8")
    if href not in project.scripts:
        project.scripts.append(href)
    w.engine.mark_dirty()
    w.project_href, w.file_path = href, None
    w.editor.document().setModified(False)
    w.update_title()
    w.show_status(f"Stored {href} in the project (save the project to keep it)")
    return True


def go_to_line_dialog(w) -> None:
    n, ok = QInputDialog.getInt(w, "Go to line", "Line:", w.editor.current_line(), 1,
                                max(1, w.editor.blockCount()))
    if ok:
        w.editor.go_to_line(n)
