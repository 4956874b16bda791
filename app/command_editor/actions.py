"""The Command editor's actions, toolbars and menus: functions of the window (``w``, an
:class:`app.command_editor.window.CommandEditor`) that build its widgets and connect them to
its public methods."""
from __future__ import annotations

import pathlib

import can
from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QIcon, QKeySequence
from PySide6.QtWidgets import QComboBox, QDockWidget, QLabel, QLineEdit, QStyle, QToolBar

from canopen.script import BITRATES, format_bitrate

from . import files

ICON_DIR = pathlib.Path(__file__).resolve().parents[2] / "resources" / "icons"
TARGET_SIMULATED = "simulated"
TARGET_BUS = "bus"
TARGET_SCRIPT = "script"
TARGET_LABELS = {TARGET_SIMULATED: "Simulated robot", TARGET_BUS: "Bus", TARGET_SCRIPT: "As the script's Open says"}


def dock(w, title, name, widget, area) -> QDockWidget:
    d = QDockWidget(title, w)
    d.setObjectName(name)
    d.setWidget(widget)
    w.addDockWidget(area, d)
    return d


def action(w, text, slot, shortcut=None, tip=None) -> QAction:
    a = QAction(text, w)
    if shortcut is not None:
        a.setShortcut(QKeySequence(shortcut))
    if tip:
        a.setToolTip(tip)
        a.setStatusTip(tip)
    a.triggered.connect(lambda checked=False: slot())
    return a


def make_actions(w) -> None:
    S = QKeySequence.StandardKey
    w.act_new = action(w, "&New", w.new_script, S.New, "A new script")
    w.act_open = action(w, "&Open…", w.open_dialog, S.Open, "Open a .cos file")
    w.act_save = action(w, "&Save", w.save, S.Save, "Save the script")
    w.act_save_as = action(w, "Save &as…", w.save_as_dialog, S.SaveAs, "Save the script as a file")
    w.act_save_project = action(w, "Save into &project…", w.save_to_project_dialog, None,
                                         "Store the script in the open project (scripts/NAME.cos)")
    w.act_close = action(w, "&Close", w.close, S.Close)
    e = w.editor
    w.act_undo = action(w, "&Undo", e.undo, S.Undo)
    w.act_redo = action(w, "&Redo", e.redo, S.Redo)
    w.act_cut = action(w, "Cu&t", e.cut, S.Cut)
    w.act_copy = action(w, "&Copy", e.copy, S.Copy)
    w.act_paste = action(w, "&Paste", e.paste, S.Paste)
    w.act_select_all = action(w, "Select &all", e.selectAll, S.SelectAll)
    w.act_find = action(w, "&Find…", lambda: w.find_bar.open(False), S.Find)
    w.act_replace = action(w, "&Replace…", lambda: w.find_bar.open(True), "Ctrl+H")
    w.act_find_next = action(w, "Find &next", w.find_bar.find_next, S.FindNext)
    w.act_find_prev = action(w, "Find pre&vious", w.find_bar.find_previous, S.FindPrevious)
    w.act_goto = action(w, "&Go to line…", w.go_to_line_dialog, "Ctrl+G")
    w.act_complete = action(w, "Complete command", lambda: e.complete(force=True), "Ctrl+Space")
    e.undoAvailable.connect(w.act_undo.setEnabled)
    e.redoAvailable.connect(w.act_redo.setEnabled)
    e.copyAvailable.connect(w.act_cut.setEnabled)
    e.copyAvailable.connect(w.act_copy.setEnabled)
    w.act_undo.setEnabled(False)
    w.act_redo.setEnabled(False)
    w.act_cut.setEnabled(False)
    w.act_copy.setEnabled(False)
    w.act_compile = action(w, "&Compile", w.compile, "F7", "Check every line; nothing is sent")
    w.act_run = action(w, "&Run", w.run, "F5", "Compile and run the script")
    w.act_stop = action(w, "&Stop", w.stop, "Shift+F5", "Stop the running script")
    w.act_stop_drives = action(w, 
        "Quick-stop &drives on Stop or error", lambda: None, None,
        "When a run is stopped or a step fails, send a CiA 402 quick stop to every drive the run set moving")
    w.act_stop_drives.setCheckable(True)
    w.act_stop_drives.setChecked(True)      # the safe default; unchecked leaves them running
    w.act_generate = action(w, "&Generate from path", w.generate_from_path, None,
                                     "A script that drives the robot's wheels along the planned path")


def set_icons(w) -> None:
    st = w.style()
    P = QStyle.StandardPixmap
    for action, pixmap in ((w.act_new, P.SP_FileIcon), (w.act_open, P.SP_DialogOpenButton),
                           (w.act_save, P.SP_DialogSaveButton), (w.act_undo, P.SP_ArrowBack),
                           (w.act_redo, P.SP_ArrowForward), (w.act_find, P.SP_FileDialogContentsView),
                           (w.act_compile, P.SP_DialogApplyButton), (w.act_run, P.SP_MediaPlay),
                           (w.act_stop, P.SP_MediaStop), (w.act_generate, P.SP_ArrowRight)):
        action.setIcon(st.standardIcon(pixmap))
    icon = ICON_DIR / "command-editor.svg"
    if icon.is_file():
        w.setWindowIcon(QIcon(str(icon)))


def make_toolbars(w) -> None:
    set_icons(w)
    tb = QToolBar("Edit", w)
    tb.setObjectName("EditToolBar")
    tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
    tb.addActions([w.act_new, w.act_open, w.act_save])
    tb.addSeparator()
    tb.addActions([w.act_undo, w.act_redo, w.act_cut, w.act_copy, w.act_paste, w.act_find])
    w.addToolBar(tb)
    w.addToolBarBreak()
    rb = QToolBar("Run", w)
    rb.setObjectName("RunToolBar")
    rb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
    rb.addActions([w.act_compile, w.act_run, w.act_stop])
    rb.addSeparator()
    rb.addWidget(QLabel(" Run on: "))
    w.target_combo = QComboBox()
    for key in (TARGET_SIMULATED, TARGET_BUS, TARGET_SCRIPT):
        w.target_combo.addItem(TARGET_LABELS[key], key)
    w.target_combo.setToolTip("Simulated robot: CiA 402 drives on a virtual bus (every Open goes there).\n"
                                 "Bus: the python-can interface and channel below (every Open goes there).\n"
                                 "As the script's Open says: the bus named in the script.")
    rb.addWidget(w.target_combo)
    w.interface_combo = QComboBox()
    w.interface_combo.addItems(sorted(can.interfaces.VALID_INTERFACES))
    w.interface_combo.setCurrentText("socketcan")
    w.interface_combo.setToolTip("python-can interface")
    w.channel_edit = QLineEdit("can0")
    w.channel_edit.setToolTip("channel, e.g. can0, PCAN_USBBUS1, /dev/ttyUSB0, robot")
    w.channel_edit.setMaximumWidth(140)
    w.bitrate_combo = QComboBox()
    for b in BITRATES:
        w.bitrate_combo.addItem(format_bitrate(b), b)
    w.bitrate_combo.setCurrentText("500k")
    for widget in (w.interface_combo, w.channel_edit, w.bitrate_combo):
        rb.addWidget(widget)
    w.target_combo.currentIndexChanged.connect(w.update_actions)
    rb.addSeparator()
    rb.addAction(w.act_generate)
    w.addToolBar(rb)


def make_menus(w) -> None:
    mb = w.menuBar()
    m = mb.addMenu("&File")
    m.addActions([w.act_new, w.act_open])
    w.project_menu = m.addMenu("Open from p&roject")
    w.project_menu.aboutToShow.connect(lambda: files.fill_project_menu(w))
    m.addSeparator()
    m.addActions([w.act_save, w.act_save_as, w.act_save_project])
    m.addSeparator()
    m.addAction(w.act_close)
    m = mb.addMenu("&Edit")
    m.addActions([w.act_undo, w.act_redo])
    m.addSeparator()
    m.addActions([w.act_cut, w.act_copy, w.act_paste, w.act_select_all])
    m.addSeparator()
    m.addActions([w.act_find, w.act_replace, w.act_find_next, w.act_find_prev, w.act_goto,
                  w.act_complete])
    m = mb.addMenu("&Script")
    m.addActions([w.act_compile, w.act_run, w.act_stop, w.act_stop_drives])
    m.addSeparator()
    m.addAction(w.act_generate)
    m = mb.addMenu("&View")
    for d in (w.errors_dock, w.log_dock, w.drives_dock, w.monitor_dock):
        m.addAction(d.toggleViewAction())
