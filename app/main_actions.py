"""The main window's actions, menus, toolbar and status bar: functions of the window (``w``, an
:class:`app.main_window.MainWindow`) that build them and connect them to its public methods
(the thesis's figure 25 gives the toolbar's order)."""
from __future__ import annotations

from pathlib import Path as FsPath

from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QAction, QIcon, QKeySequence
from PySide6.QtWidgets import QMenu, QStyle, QToolBar

from . import messages

ICON_DIR = FsPath(__file__).resolve().parent.parent / "resources" / "icons"


def icon_for(w, name: str, fallback: QStyle.StandardPixmap | None = None) -> QIcon:
    f = ICON_DIR / f"{name}.svg"
    if f.is_file():
        return QIcon(str(f))
    return w.style().standardIcon(fallback) if fallback is not None else QIcon()


def action(w, text: str, slot, shortcut=None, icon: str | None = None, tip: str = "",
                checkable: bool = False, fallback=None) -> QAction:
    a = QAction(text, w)
    if icon:
        a.setIcon(icon_for(w, icon, fallback))
    if shortcut is not None:
        a.setShortcut(QKeySequence(shortcut))
    a.setStatusTip(tip or text.replace("&", ""))
    a.setToolTip((tip or text.replace("&", "")) + (f" ({a.shortcut().toString()})" if shortcut else ""))
    a.setCheckable(checkable)
    (a.toggled if checkable else a.triggered).connect(slot)
    w.addAction(a)
    return a


def make_actions(w) -> None:
    SP = QStyle.StandardPixmap
    K = QKeySequence.StandardKey
    w.act_new = action(w, "&New project", w.new_project, K.New, tip="Start a new project")
    w.act_open = action(w, "&Open project...", w.open_dialog, K.Open, "open", "Open a project (.mrp)")
    w.act_open_folder = action(w, "Open &unpacked project folder...", w.open_folder_dialog,
                                        "Ctrl+Shift+O", tip="Open a project stored as a folder")
    w.act_save = action(w, "&Save", w.save, K.Save, "save", "Save the project")
    w.act_save_as = action(w, "Save &as...", w.save_as, K.SaveAs, tip="Save the project to a new file")
    w.act_project_info = action(w, "Project &information...", w.show_project_info, "Ctrl+I", "info",
                                         "The entities of the open project")
    w.act_quit = action(w, "&Quit", w.close, K.Quit, tip="Quit the studio")

    w.act_refresh = action(w, "&Refresh scene", w.refresh_scene, K.Refresh, "refresh",
                                    "Rebuild the 3D scene from the project", fallback=SP.SP_BrowserReload)
    w.act_wireframe = action(w, "&Wireframe", w.view.set_wireframe, "Ctrl+Shift+W", "wireframe",
                                      "Show the scene as a wireframe", checkable=True)
    w.act_auto_rotate = action(w, "&Auto-rotation", w.view.set_auto_rotate, "Ctrl+R", "rotate",
                                        "Rotate the camera around the world; off: manual camera "
                                        "(drag to orbit, middle-drag to pan, wheel to zoom)", checkable=True)
    w.act_zoom_in = action(w, "Zoom &in", w.view.zoom_in, K.ZoomIn, "zoom-in", "Zoom in")
    w.act_zoom_out = action(w, "Zoom &out", w.view.zoom_out, K.ZoomOut, "zoom-out", "Zoom out")
    w.act_reset_camera = action(w, "Reset &camera", w.view.reset_camera, "Ctrl+0",
                                         tip="Look at the whole world")
    w.act_hardware = action(w, "&Hardware information...", w.show_hardware_info, "Ctrl+Shift+H",
                                     "hardware", "OpenGL and library versions")

    w.act_build_rrt = action(w, "&Build RRT...", lambda: w.open_tool("build_rrt"), "Ctrl+B",
                                      "build-rrt", "Plan the robot's path (RRT, RRPC)")
    w.act_world_editor = action(w, "&World editor...", lambda: w.open_tool("world_editor"), "Ctrl+E",
                                         "world-editor", "Edit the wall and the blocks")
    w.act_command_editor = action(w, "&Command editor...", lambda: w.open_tool("command_editor"),
                                           "Ctrl+K", "command-editor", "Edit and run CANopen command scripts")
    w.act_benchmark = action(w, "Bench&mark...", lambda: w.open_tool("benchmark"), None,
                                      tip="Seeds x planners on this project, as mrs bench runs them")
    w.act_set_start = action(w, "Set &start by mouse", lambda on: w.set_pose_tool("start" if on else None),
                                      "Ctrl+Alt+S", tip="Press on the floor at the start, drag for its heading",
                                      checkable=True)
    w.act_set_goal = action(w, "Set &goal by mouse", lambda on: w.set_pose_tool("goal" if on else None),
                                     "Ctrl+Alt+G", tip="Press on the floor at the goal, drag for its heading",
                                     checkable=True)
    w.view.gl.poseSet.connect(w._pose_set)
    w.view.gl.posePreview.connect(w._pose_preview)
    w.act_sim_control = w.sim_dock.toggleViewAction()
    w.act_sim_control.setText("&SimulationControl")
    w.act_sim_control.setIcon(icon_for(w, "simulation"))
    w.act_sim_control.setShortcut(QKeySequence("F9"))
    w.act_sim_control.setToolTip("Show or hide the SimulationControl panel (F9)")
    w.addAction(w.act_sim_control)

    sc = w.sim_control
    # the SimulationControl's own actions (one shortcut per step, named in its tool tips);
    # added here too, so that they work while the dock is hidden
    acts = sc.actions_by_name
    w.act_run, w.act_pause, w.act_stop = acts["run"], acts["pause"], acts["stop"]
    w.act_first, w.act_previous = acts["first"], acts["previous"]
    w.act_next, w.act_last = acts["next"], acts["last"]
    for a in acts.values():
        w.addAction(a)
    w.act_about = action(w, "&About", w.show_about)


def make_menus(w) -> None:
    mb = w.menuBar()
    m = mb.addMenu("&Project")
    m.addActions([w.act_new, w.act_open, w.act_open_folder])
    w.recent_menu = QMenu("Open &recent", w)
    w.recent_menu.aboutToShow.connect(w.fill_recent_menu)
    m.addMenu(w.recent_menu)
    m.addSeparator()
    m.addActions([w.act_save, w.act_save_as])
    m.addSeparator()
    m.addAction(w.act_project_info)
    m.addSeparator()
    m.addAction(w.act_quit)
    v = mb.addMenu("&View")
    v.addActions([w.act_refresh, w.act_wireframe, w.act_auto_rotate])
    v.addSeparator()
    v.addActions([w.act_zoom_in, w.act_zoom_out, w.act_reset_camera])
    v.addSeparator()
    w.act_display = w.display_dock.toggleViewAction()
    w.act_display.setText("&Display panel")
    w.act_display.setShortcut(QKeySequence("F10"))
    v.addActions([w.act_sim_control, w.act_display, w.act_hardware])
    v.addSeparator()
    w.act_top_view = action(w, "&Top view", w.view.top_view, "Ctrl+T", tip="Look straight down on the world")
    v.addAction(w.act_top_view)
    v.addSeparator()
    v.addActions([w.act_set_start, w.act_set_goal])
    t = mb.addMenu("&Tools")
    t.addActions([w.act_build_rrt, w.act_world_editor, w.act_command_editor])
    t.addSeparator()
    t.addAction(w.act_benchmark)
    s = mb.addMenu("&Simulation")
    s.addActions([w.act_run, w.act_pause, w.act_stop])
    s.addSeparator()
    s.addActions([w.act_first, w.act_previous, w.act_next, w.act_last])
    s.addSeparator()
    s.addAction(action(w, "&Drive with sensing...", lambda: w.open_tool("drive_sensing"),
                             tip="Drive on simulated CANopen drives, sense unknown blocks, re-plan"))
    h = mb.addMenu("&Help")
    h.addAction(w.act_about)
    w.fill_recent_menu()


def make_toolbar(w) -> None:
    tb = QToolBar("Main toolbar", w)
    tb.setObjectName("MainToolbar")
    tb.setIconSize(QSize(24, 24))
    tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextUnderIcon)
    # the order of the thesis's figure 25
    short = {w.act_open: "Open", w.act_refresh: "Refresh", w.act_project_info: "Project info",
             w.act_auto_rotate: "Auto-rotate", w.act_build_rrt: "Build RRT", w.act_world_editor: "World editor",
             w.act_command_editor: "Commands", w.act_sim_control: "Simulation", w.act_hardware: "Hardware"}
    for a, text in short.items():
        a.setIconText(text)
    for a in (w.act_open, w.act_save, None, w.act_refresh, w.act_project_info, w.act_wireframe,
              w.act_auto_rotate, None, w.act_build_rrt, w.act_world_editor, w.act_command_editor,
              w.act_sim_control, None, w.act_zoom_in, w.act_zoom_out, None, w.act_hardware):
        if a is None:
            tb.addSeparator()
        else:
            tb.addAction(a)
    w.toolbar = tb
    w.addToolBar(Qt.ToolBarArea.TopToolBarArea, tb)


def make_status_bar(w) -> None:
    sb = w.statusBar()
    w.location_label = messages.plain_label("", w)  # a file name
    w.renderer_label = messages.plain_label("", w)
    sb.addPermanentWidget(w.location_label)
    sb.addPermanentWidget(w.renderer_label)
    sb.showMessage("Ready", 3000)
