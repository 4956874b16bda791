"""Cyclic garbage holding Qt objects is collected in the GUI thread, never in a worker
(app.qt_workarounds.MainThreadGC): a closed widget caught in a reference cycle is not destroyed
by a worker thread that allocates, and the GUI thread's timer collects it."""
from __future__ import annotations

import gc
import threading
import weakref

from PySide6.QtWidgets import QLineEdit, QWidget


def test_a_cycle_holding_widgets_is_collected_by_the_gui_thread_not_by_a_worker(qtbot, gc_in_main_thread):
    assert not gc.isenabled()
    w = QWidget()
    QLineEdit(w)
    w.cycle = w                      # unreachable once dropped: only the cyclic collector frees it
    alive = weakref.ref(w)
    destroyed_in = []
    w.destroyed.connect(lambda *_: destroyed_in.append(threading.current_thread().name))
    del w

    def allocate():                  # far past every generation's threshold
        junk = []
        for i in range(200_000):
            a = [i]
            a.append(a)
            junk.append(a)
            if len(junk) > 1000:
                junk.clear()

    t = threading.Thread(target=allocate, name="worker")
    t.start()
    t.join(120)
    assert not t.is_alive()
    assert alive() is not None and destroyed_in == []        # the worker destroyed nothing
    qtbot.waitUntil(lambda: alive() is None, timeout=60_000)  # the GUI thread's timer did
    assert destroyed_in in ([], [threading.main_thread().name])
