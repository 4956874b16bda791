"""The widgets of the *Build RRT* window (``app.build_rrt``): the left column (start and goal,
the planner's parameters, the buttons, the status line), the two pictures with the scan box and
the simulation control's place, and the path table.  ``build_ui(w)`` makes them as attributes
of the window ``w`` and connects them to its slots; the window decides what they show."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QAbstractItemView, QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QGridLayout, QGroupBox, QHBoxLayout,
    QHeaderView,
    QLabel, QPushButton, QSizePolicy, QSpinBox, QSplitter, QTableWidget, QVBoxLayout, QWidget,
)

from core.drive.sensing import RangeSensor
from core.planning import DEFAULT_PLANNER, PlanningProblem

from . import messages
from .pose_editor import PoseEditor
from .rrt_plot import WorldPlot


def build_ui(w) -> None:
    central = QWidget()
    w.setCentralWidget(central)
    root = QHBoxLayout(central)
    root.setContentsMargins(6, 6, 6, 6)
    splitter = QSplitter(Qt.Orientation.Horizontal)
    splitter.setObjectName("columns")
    root.addWidget(splitter)

    # ---- left: configurations, parameters, buttons
    left = QWidget()
    lv = QVBoxLayout(left)
    lv.setContentsMargins(0, 0, 0, 0)
    w.start_editor = PoseEditor("Start configuration")
    w.goal_editor = PoseEditor("Goal configuration")
    w.start_editor.changed.connect(w._validate_endpoints)
    w.goal_editor.changed.connect(w._validate_endpoints)
    lv.addWidget(w.start_editor)
    lv.addWidget(w.goal_editor)

    params = QGroupBox("Parameters")
    form = QFormLayout(params)
    w.planner_combo = QComboBox()
    w.planner_combo.addItems(list(w.planners))
    if DEFAULT_PLANNER in w.planners:
        w.planner_combo.setCurrentText(DEFAULT_PLANNER)
    w.step_spin = QDoubleSpinBox()
    w.step_spin.setRange(0.0, 100.0)  # 0: auto, the core's default step for the world
    w.step_spin.setSpecialValueText("auto (a fifth of the world)")
    w.step_spin.setDecimals(3)
    w.step_spin.setSingleStep(0.05)
    w.step_spin.setSuffix(" m")
    w.step_spin.setValue(PlanningProblem.step or 0.0)
    w.bias_spin = QDoubleSpinBox()
    w.bias_spin.setRange(0.0, 1.0)
    w.bias_spin.setDecimals(2)
    w.bias_spin.setSingleStep(0.05)
    w.bias_spin.setValue(PlanningProblem.goal_bias)
    w.iter_spin = QSpinBox()
    w.iter_spin.setRange(1, 10_000_000)
    w.iter_spin.setSingleStep(1000)
    w.iter_spin.setValue(PlanningProblem.max_iterations or 10_000_000)
    w.time_spin = QDoubleSpinBox()
    w.time_spin.setRange(0.1, 3600.0)
    w.time_spin.setDecimals(1)
    w.time_spin.setSuffix(" s")
    w.time_spin.setValue(PlanningProblem.timeout)
    w.seed_spin = QSpinBox()
    w.seed_spin.setRange(0, 2_147_483_647)
    w.seed_spin.setValue(1)
    w.emax_spin = QSpinBox()
    w.emax_spin.setRange(1, 1_000_000)
    w.emax_spin.setValue(30)
    form.addRow("Planner", w.planner_combo)
    form.addRow("Step Δq", w.step_spin)
    form.addRow("Goal bias", w.bias_spin)
    form.addRow("Max iterations", w.iter_spin)
    form.addRow("Time limit", w.time_spin)
    form.addRow("Seed", w.seed_spin)
    form.addRow("RRPC E_max", w.emax_spin)
    lv.addWidget(params)

    buttons = QGridLayout()
    w.generate_button = QPushButton("Generate")
    w.abort_button = QPushButton("Abort")
    w.optimise_button = QPushButton("Optimise")
    w.save_button = QPushButton("Save path")
    w.export_button = QPushButton("Export path.xml…")
    w.simulate_button = QPushButton("Simulate")
    w.generate_button.setToolTip("Grow the tree from the start until the goal is reached")
    w.abort_button.setToolTip("Stop the running planner or optimiser")
    w.optimise_button.setToolTip("Shorten the path with RRPC (random removal of configurations)")
    w.save_button.setToolTip("Store the path in the project (and save the project file)")
    w.export_button.setToolTip("Write the path alone to a path.xml file")
    w.simulate_button.setToolTip("Move the robot along the path")
    for i, b in enumerate((w.generate_button, w.abort_button, w.optimise_button,
                           w.save_button, w.export_button, w.simulate_button)):
        buttons.addWidget(b, i // 2, i % 2)
    for button, keys in ((w.generate_button, "Ctrl+Return"), (w.abort_button, "Escape"),
                         (w.optimise_button, "Ctrl+R"), (w.save_button, "Ctrl+S"),
                         (w.export_button, "Ctrl+E"), (w.simulate_button, "Ctrl+M")):
        shortcut = QShortcut(QKeySequence(keys), w)
        shortcut.activated.connect(lambda b=button: b.click() if b.isEnabled() else None)
        button.setToolTip(f"{button.toolTip()} ({QKeySequence(keys).toString(QKeySequence.SequenceFormat.NativeText)})")
    w.generate_button.clicked.connect(w.generate)
    w.abort_button.clicked.connect(w.abort)
    w.optimise_button.clicked.connect(w.optimise)
    w.save_button.clicked.connect(w.save_path)
    w.export_button.clicked.connect(w.export_path_dialog)
    w.simulate_button.clicked.connect(w.simulate)
    lv.addLayout(buttons)

    w.status_label = messages.plain_label("")  # file names, error texts
    w.status_label.setWordWrap(True)
    w.status_label.setAlignment(Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignTop)
    # a word-wrapped label in a box layout gets the height of ONE line (Qt does not ask a
    # wrapped label's heightForWidth there): room for three lines keeps the RRPC and the
    # "no path" messages readable and the table below from jumping on every message
    w.status_label.setMinimumHeight(3 * w.status_label.fontMetrics().lineSpacing() + 4)
    w.status_label.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Minimum)
    lv.addWidget(w.status_label)
    # the numeric table of the path (thesis figure 26, item 4)
    row = QHBoxLayout()
    row.addWidget(QLabel("Path"))
    w.path_choice = QComboBox()
    w.path_choice.addItems(["Raw (RRT)", "Optimised (RRPC)"])
    w.path_choice.setToolTip("Which path the table, Save, Export and Simulate use")
    w.path_choice.currentIndexChanged.connect(w._on_path_choice)
    row.addWidget(w.path_choice, 1)
    lv.addLayout(row)
    w.table = QTableWidget(0, 4)
    w.table.setHorizontalHeaderLabels(["#", "x [m]", "y [m]", "θ [°]"])
    w.table.verticalHeader().setVisible(False)
    w.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
    w.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    w.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
    w.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
    w.table.itemSelectionChanged.connect(w._on_row_selected)
    lv.addWidget(w.table, 1)
    left.setMinimumWidth(320)
    left.setMaximumWidth(400)
    splitter.addWidget(left)

    # ---- middle: the two pictures and the simulation control
    middle = QWidget()
    mv = QVBoxLayout(middle)
    mv.setContentsMargins(0, 0, 0, 0)
    plots = QSplitter(Qt.Orientation.Horizontal)
    plots.setObjectName("plots")
    w.tree_plot = WorldPlot("RRT", show_tree=True)
    w.opt_plot = WorldPlot("Optimised path", show_tree=False)
    plots.addWidget(w.tree_plot)
    plots.addWidget(w.opt_plot)
    mv.addWidget(plots, 1)
    w.plots = (w.tree_plot, w.opt_plot)
    #: the simulated range sensor at the shown configuration (core.drive.sensing's defaults), cast
    #: against the real world: blocks the planner does not know (known="false") show up too
    w.sensor = RangeSensor(noise_sd=0.0)
    w.scan_box = QCheckBox("Sensor scan at the shown configuration")
    w.scan_box.setToolTip("What the simulated range sensor (360°, 8 m) sees from the robot's "
                          "configuration: pick a row of the table or simulate")
    w.scan_box.toggled.connect(w._update_scan)
    for p in w.plots:  # drag a marker to place it, its arrow to turn it
        p.poseDragged.connect(w._on_pose_dragged)
    w.sim_box = QWidget()
    sl = QHBoxLayout(w.sim_box)
    sl.setContentsMargins(0, 0, 0, 0)
    mv.addWidget(w.sim_box)
    mv.addWidget(w.scan_box)
    splitter.addWidget(middle)

    splitter.setStretchFactor(1, 1)
    splitter.setSizes([340, 1020])
    # Create the status bar now: QMainWindow makes it on the first statusBar() call, and if
    # that is the first message (the Generate click) the status bar appearing shrinks both
    # plots, which re-lays them out and re-renders their axes and grids in one ~30 ms frame.
    status_bar = w.statusBar()
    w.message.connect(status_bar.showMessage)
