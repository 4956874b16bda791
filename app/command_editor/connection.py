"""The connection dialog: which CAN adapter, and who answers on it.

Interface (python-can's list; *Detect* asks ``can.detect_available_configs`` in a worker
thread, where the interfaces answer), channel, bit rate, and *Test*: an NMT-free scan
(an SDO read of 1000h to every node id at once, ``CanOpenServer.scan``) that lists each node
with its device type (1000h) and name (1008h).  The choice is remembered per user (QSettings,
``connection/interface`` ...).  Nothing here runs on the GUI thread but the widgets: opening a
bus, scanning and detecting can take seconds.
"""
from __future__ import annotations

import threading

import can
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import (QComboBox, QDialog, QDialogButtonBox, QFormLayout, QHBoxLayout, QLabel, QLineEdit,
                               QPushButton, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

from canopen.script import BITRATES, format_bitrate
from core.world.text import clean

#: QSettings keys
KEY_INTERFACE, KEY_CHANNEL, KEY_BITRATE = "connection/interface", "connection/channel", "connection/bitrate"
#: the node ids *Test* asks, and how long it waits for answers (s)
SCAN_NODES, SCAN_WINDOW = range(1, 128), 0.5


def scan_bus(interface: str, channel: str | None, bitrate: int | None, *, window: float = SCAN_WINDOW):
    """Open the bus, find the nodes (SDO read of 1000h to all at once), read each one's 1000h and
    1008h.  Returns ``[(node, device_type or None, name or message)]``; raises CanOpenError when
    the bus cannot be opened."""
    from canopen import CanOpenServer
    from canopen.errors import CanOpenError

    server = CanOpenServer(sdo_timeout=2.0)
    try:
        server.open(interface, channel, bitrate=bitrate)
        found = server.sdo_client.scan(SCAN_NODES, timeout=window)
        out = []
        for n in found:
            try:
                raw = server.sdo_read(n, 0x1000, 0)
                device_type = int.from_bytes(raw[:4], "little") if len(raw) >= 4 else None
            except CanOpenError as e:
                device_type = None
                out.append((n, None, f"1000h: {e}"))
                continue
            try:
                name = server.sdo_read(n, 0x1008, 0).decode("latin-1").rstrip("\x00")
            except CanOpenError as e:
                name = f"(no name: {e})"
            out.append((n, device_type, name))
        return out
    finally:
        server.close()


class _Worker(QObject):
    """Runs a function in a thread; ``done(result, error)`` comes back on the GUI thread."""

    done = Signal(object, str)

    def run(self, fn) -> None:
        def work():
            try:
                result, error = fn(), ""
            except Exception as e:  # a clear message, never a traceback in the dialog
                result, error = None, str(e) or type(e).__name__
            self.done.emit(result, error)
        threading.Thread(target=work, name="connection-dialog", daemon=True).start()


class ConnectionDialog(QDialog):
    """Choose interface, channel and bit rate; *Test* scans the bus; OK remembers the choice."""

    def __init__(self, settings, parent: QWidget | None = None, *, interface: str | None = None,
                 channel: str | None = None, bitrate: int | None = None):
        super().__init__(parent)
        self.setWindowTitle("CAN connection")
        self.settings = settings
        self.interface_combo = QComboBox()
        self.interface_combo.setEditable(False)
        self.interface_combo.addItems(sorted(can.interfaces.VALID_INTERFACES))
        self.channel_edit = QLineEdit()
        self.channel_edit.setPlaceholderText("can0, /dev/ttyACM0, PCAN_USBBUS1, ws://robot:54701/ ...")
        self.bitrate_combo = QComboBox()
        for b in BITRATES:
            self.bitrate_combo.addItem(format_bitrate(b), b)
        self.btn_detect = QPushButton("Detect")
        self.btn_detect.setToolTip("ask python-can which adapters answer (can.detect_available_configs)")
        self.btn_detect.clicked.connect(self.detect)
        self.detected = QComboBox()
        self.detected.setPlaceholderText("detected adapters")
        self.detected.activated.connect(self._use_detected)
        self.btn_test = QPushButton("Test")
        self.btn_test.setToolTip("open the bus and list every node with its device type (1000h) and name (1008h)")
        self.btn_test.clicked.connect(self.test)
        self.status = QLabel("")
        self.status.setWordWrap(True)
        self.nodes_table = QTableWidget(0, 3)
        self.nodes_table.setHorizontalHeaderLabels(["node", "device type (1000h)", "name (1008h)"])
        self.nodes_table.horizontalHeader().setStretchLastSection(True)
        self.nodes_table.setColumnWidth(0, 60)
        self.nodes_table.setColumnWidth(1, 170)
        self.nodes_table.verticalHeader().setVisible(False)
        self.nodes_table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        form = QFormLayout()
        form.addRow("Interface", self.interface_combo)
        form.addRow("Channel", self.channel_edit)
        form.addRow("Bit rate", self.bitrate_combo)
        row = QHBoxLayout()
        row.addWidget(self.btn_detect)
        row.addWidget(self.detected, 1)
        row.addWidget(self.btn_test)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addLayout(row)
        lay.addWidget(self.status)
        lay.addWidget(self.nodes_table, 1)
        lay.addWidget(buttons)
        self._worker = _Worker()
        self._worker.done.connect(self._done, Qt.ConnectionType.QueuedConnection)
        self._pending = None
        self.scan_results: list = []
        self.detected_configs: list[dict] = []
        self._load(interface, channel, bitrate)
        self.resize(560, 420)

    # ------------------------------------------------------------------ settings
    def _load(self, interface, channel, bitrate) -> None:
        s = self.settings
        interface = s.value(KEY_INTERFACE, interface or "socketcan")
        channel = s.value(KEY_CHANNEL, channel if channel is not None else "can0")
        try:
            bitrate = int(s.value(KEY_BITRATE, bitrate or 500_000))
        except (TypeError, ValueError):
            bitrate = 500_000
        self.set_values(str(interface), str(channel), bitrate)

    def set_values(self, interface: str, channel: str, bitrate: int) -> None:
        if self.interface_combo.findText(interface) >= 0:
            self.interface_combo.setCurrentText(interface)
        self.channel_edit.setText(channel)
        i = self.bitrate_combo.findData(bitrate)
        if i >= 0:
            self.bitrate_combo.setCurrentIndex(i)

    def values(self) -> tuple[str, str | None, int]:
        return (self.interface_combo.currentText(), self.channel_edit.text().strip() or None,
                self.bitrate_combo.currentData())

    def accept(self) -> None:
        interface, channel, bitrate = self.values()
        self.settings.setValue(KEY_INTERFACE, interface)
        self.settings.setValue(KEY_CHANNEL, channel or "")
        self.settings.setValue(KEY_BITRATE, bitrate)
        self.settings.sync()
        super().accept()

    # ------------------------------------------------------------------ work off the GUI thread
    def busy(self) -> bool:
        return self._pending is not None

    def _start(self, kind: str, fn, message: str) -> None:
        if self.busy():
            return
        self._pending = kind
        self.btn_test.setEnabled(False)
        self.btn_detect.setEnabled(False)
        self.status.setText(message)
        self._worker.run(fn)

    def test(self) -> None:
        interface, channel, bitrate = self.values()
        self.nodes_table.setRowCount(0)
        self._start("test", lambda: scan_bus(interface, channel, bitrate),
                    f"scanning {interface}:{channel or ''} at {format_bitrate(bitrate)} …")

    def detect(self) -> None:
        self._start("detect", lambda: can.detect_available_configs(), "asking python-can's interfaces …")

    def _done(self, result, error: str) -> None:
        kind, self._pending = self._pending, None
        self.btn_test.setEnabled(True)
        self.btn_detect.setEnabled(True)
        if error:
            self.status.setText(clean(error))
            return
        if kind == "detect":
            self.detected_configs = [dict(c) for c in result or []]
            self.detected.clear()
            for c in self.detected_configs:
                self.detected.addItem(clean(f"{c.get('interface')}:{c.get('channel')}"))
            self.status.setText(f"{len(self.detected_configs)} adapter(s) answered" if self.detected_configs
                                else "no interface reported an adapter (type the channel)")
            return
        self.scan_results = list(result)
        self.nodes_table.setRowCount(len(self.scan_results))
        for r, (node, device_type, name) in enumerate(self.scan_results):
            for c, text in enumerate((str(node), "" if device_type is None else f"0x{device_type:08X}", clean(name))):
                self.nodes_table.setItem(r, c, QTableWidgetItem(text))
        self.status.setText(f"{len(self.scan_results)} node(s) answered" if self.scan_results
                            else "no node answered (check the bit rate, the wiring and the termination)")

    def _use_detected(self, index: int) -> None:
        if 0 <= index < len(self.detected_configs):
            c = self.detected_configs[index]
            self.set_values(str(c.get("interface")), str(c.get("channel")), self.bitrate_combo.currentData())
