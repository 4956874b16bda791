"""The studio's side of the robot link (``docs/robot.md``): *Simulation → Send to robot…*, the
connection state in the status bar, an always-visible **E-STOP** (button, Esc and Space) and the
live robot in the 3D view from the control unit's telemetry.

Nothing here blocks the GUI thread: reading the token, planning a path the project lacks,
connecting and authenticating run in a worker thread; the link's messages arrive on the
client's reader thread and reach the GUI through a queued signal.  The E-stop is sent from a
short-lived thread as well (a socket write that cannot hold the window up).
"""
from __future__ import annotations

import threading

from PySide6.QtCore import QObject, Qt, Signal, Slot
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (QCheckBox, QDialog, QDialogButtonBox, QFileDialog, QFormLayout, QHBoxLayout, QLabel,
                               QLineEdit, QPushButton, QWidget)

from core.world.model import Pose
from core.world.text import clean

DEFAULT_ADDRESS = "ws://127.0.0.1:8765"


class RobotLink(QObject):
    """One link to a control unit at a time.  ``state`` is ``disconnected``, ``connecting``,
    ``connected`` (watching or idle), ``running`` (a job), ``stopped`` or ``error``."""

    stateChanged = Signal(str, str)        # state, a line for the status bar
    telemetryReceived = Signal(dict)
    eventReceived = Signal(dict)
    jobDone = Signal(dict)
    _incoming = Signal(dict)               # from the client's threads to the GUI thread

    def __init__(self, parent=None):
        super().__init__(parent)
        self.client = None
        self.state = "disconnected"
        self.text = "Robot: not connected"
        self.last_telemetry: dict | None = None
        self.estops_sent = 0
        self._incoming.connect(self._on_message, Qt.ConnectionType.QueuedConnection)

    # ------------------------------------------------------------------ state
    def _set(self, state: str, text: str) -> None:
        self.state, self.text = state, text
        self.stateChanged.emit(state, text)

    @property
    def connected(self) -> bool:
        return self.client is not None and not self.client.closed.is_set()

    # ------------------------------------------------------------------ connect and send
    def start(self, address: str, token_file: str, project=None, *, watch_only: bool = False) -> None:
        """Connect (and with a project, send its path as a job) in a worker thread."""
        self.disconnect()
        self._set("connecting", f"Robot: connecting to {clean(address, 80)}...")
        threading.Thread(target=self._work, args=(address, token_file, project, watch_only),
                         name="robot-link-connect", daemon=True).start()

    def _work(self, address, token_file, project, watch_only) -> None:
        from core.robot import protocol as P
        from core.robot.client import LinkError, RobotClient, path_job

        try:
            token = P.read_token(token_file)
            job = None if watch_only or project is None else path_job(project.copy())
            client = RobotClient(address, token, "watcher" if watch_only else "controller",
                                 on_message=self._incoming.emit)
            client.connect()
        except (P.TokenError, LinkError) as e:
            self._incoming.emit({"type": "_failed", "message": clean(getattr(e, "message", e), 300)})
            return
        except Exception as e:  # never a traceback in the studio
            self._incoming.emit({"type": "_failed", "message": f"{type(e).__name__}: {clean(e, 300)}"})
            return
        self._incoming.emit({"type": "_connected", "client": client, "job": job})

    def disconnect(self) -> None:
        client, self.client = self.client, None
        if client is not None:
            client.on_message = None
            threading.Thread(target=client.close, name="robot-link-close", daemon=True).start()
        if self.state != "disconnected":
            self._set("disconnected", "Robot: not connected")

    def estop(self) -> bool:
        """Send the E-stop (whether or not a job runs); False when no link is up."""
        client = self.client
        if client is None or client.closed.is_set():
            self._set(self.state, "Robot: not connected - no E-stop sent (nothing to stop over the link)")
            return False
        self.estops_sent += 1
        threading.Thread(target=client.estop, args=("E-stop in the studio",), name="robot-link-estop",
                         daemon=True).start()
        self._set("stopped", "Robot: E-STOP sent")
        return True

    # ------------------------------------------------------------------ messages (GUI thread)
    @Slot(dict)
    def _on_message(self, msg: dict) -> None:
        kind = msg.get("type")
        if kind == "_failed":
            self._set("error", f"Robot: {msg['message']}")
            return
        if kind == "_connected":
            self.client = msg["client"]
            role = self.client.role
            job = msg["job"]
            if job is not None:
                self.client.send("job", **job)
                self._set("running", f"Robot: connected ({role}), job {job['id']} sent")
            else:
                self._set("connected", f"Robot: connected ({role})")
            return
        if self.client is None:
            return
        if kind == "telemetry":
            self.last_telemetry = msg
            self.telemetryReceived.emit(msg)
        elif kind == "event":
            self.eventReceived.emit(msg)
            if msg.get("kind") == "stop":
                self._set("stopped", f"Robot: {clean(msg.get('message', ''), 200)}")
        elif kind == "accepted":
            self._set("running", f"Robot: job {clean(msg.get('id'), 40)} running")
        elif kind == "done":
            self.jobDone.emit(msg)
            self._set("connected" if msg.get("outcome") == "reached" else "stopped",
                      f"Robot: job {clean(msg.get('outcome'), 20)}: {clean(msg.get('message', ''), 200)}")
        elif kind == "error":
            self._set("error" if self.state == "connecting" else self.state,
                      f"Robot: refused: {clean(msg.get('message', ''), 200)}")
        elif kind == "closed":
            self.client = None
            self._set("disconnected", f"Robot: link closed ({clean(msg.get('message', ''), 120)})")


class SendToRobotDialog(QDialog):
    """Address and token file of the control unit; *Watch only* connects as a watcher."""

    def __init__(self, parent=None, address: str = DEFAULT_ADDRESS, token_file: str = "", has_path: bool = True):
        super().__init__(parent)
        self.setWindowTitle("Send to robot")
        form = QFormLayout(self)
        self.address = QLineEdit(address, self)
        self.address.setPlaceholderText("ws://HOST:PORT or wss://HOST:PORT")
        form.addRow("Control unit:", self.address)
        row = QHBoxLayout()
        self.token_file = QLineEdit(token_file, self)
        self.token_file.setPlaceholderText("a private file holding the shared token (chmod 600)")
        browse = QPushButton("Browse...", self)
        browse.clicked.connect(self._browse)
        row.addWidget(self.token_file, 1)
        row.addWidget(browse)
        form.addRow("Token file:", row)
        self.watch_only = QCheckBox("Watch only (do not send a job)", self)
        form.addRow("", self.watch_only)
        note = QLabel("The project's planned path is sent to the robot's control unit, which drives "
                      "it on its own drives." + ("" if has_path else " The project has no path: one is "
                                                 "planned first (RRT-Connect, seed 1)."), self)
        note.setWordWrap(True)
        form.addRow(note)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel, self)
        buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Send")
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)
        self.resize(520, self.sizeHint().height())

    def _browse(self) -> None:
        name, _ = QFileDialog.getOpenFileName(self, "Token file", self.token_file.text())
        if name:
            self.token_file.setText(name)


class RobotStatus(QWidget):
    """The status-bar part: the link's state and the E-STOP button (always visible)."""

    def __init__(self, link: RobotLink, parent=None):
        super().__init__(parent)
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.label = QLabel(link.text, self)
        self.label.setTextFormat(Qt.TextFormat.PlainText)
        self.estop_button = QPushButton("E-STOP", self)
        self.estop_button.setObjectName("EStopButton")
        self.estop_button.setToolTip("Quick-stop every drive of the connected robot (Esc or Space)")
        self.estop_button.setStyleSheet("QPushButton#EStopButton { background: #c62828; color: white; "
                                        "font-weight: bold; padding: 2px 14px; border-radius: 3px; }"
                                        "QPushButton#EStopButton:pressed { background: #8e0000; }")
        self.estop_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.estop_button.clicked.connect(link.estop)
        lay.addWidget(self.label)
        lay.addWidget(self.estop_button)
        link.stateChanged.connect(lambda state, text: self.label.setText(text))


def install(window) -> RobotLink:
    """Wire the robot link into the main window: the menu entry, the status bar, the E-stop keys
    and the live robot in the 3D view (``View3D.add_live_pose``)."""
    from . import main_actions

    link = RobotLink(window)
    window.robot_status = RobotStatus(link, window)
    window.statusBar().addPermanentWidget(window.robot_status)
    window.estop_shortcuts = []
    for key in ("Esc", "Space"):
        sc = QShortcut(QKeySequence(key), window)
        sc.setContext(Qt.ShortcutContext.WindowShortcut)
        sc.activated.connect(link.estop)
        window.estop_shortcuts.append(sc)

    def send_dialog():
        settings = window.settings
        dlg = SendToRobotDialog(window, str(settings.value("robot/address", DEFAULT_ADDRESS)),
                                str(settings.value("robot/token_file", "")),
                                has_path=window.engine.project.path is not None)
        window.robot_dialog = dlg
        if dlg.exec() != QDialog.DialogCode.Accepted:
            return
        settings.setValue("robot/address", dlg.address.text().strip())
        settings.setValue("robot/token_file", dlg.token_file.text().strip())
        window.view.clear_live()
        link.start(dlg.address.text().strip(), dlg.token_file.text().strip(), window.engine.project,
                   watch_only=dlg.watch_only.isChecked())

    window.act_send_to_robot = main_actions.action(window, "Send to &robot...", send_dialog,
                                              tip="Send the planned path to the robot's control unit (mrs robot serve)")
    window.act_robot_disconnect = main_actions.action(window, "Disconnect from the robot", link.disconnect,
                                                 tip="Close the robot link (a running job is stopped by the robot)")
    for a in window.menuBar().actions():
        if a.menu() is not None and a.text().replace("&", "") == "Simulation":
            a.menu().addSeparator()
            a.menu().addActions([window.act_send_to_robot, window.act_robot_disconnect])

    def on_telemetry(msg):
        p = msg.get("pose") or {}
        try:
            window.view.add_live_pose(Pose(float(p["x"]), float(p["y"]), float(p["theta"])))
        except (KeyError, TypeError, ValueError):
            pass

    link.telemetryReceived.connect(on_telemetry)
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is not None:
        app.aboutToQuit.connect(link.disconnect)
    return link
