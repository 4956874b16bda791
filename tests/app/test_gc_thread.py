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


def test_a_full_collection_waits_fifty_times_its_own_duration(qtbot, gc_in_main_thread):
    """A full collection walks every tracked object (190-400 ms in the studio before the freeze):
    the next one is put off until its cost is at most ``full_share`` of the time in between;
    generation-1 collections go on meanwhile.  (An injected clock: no real time involved.)"""
    from app.qt_workarounds import MainThreadGC

    now = [100.0]
    guard = MainThreadGC(clock=lambda: now[0], full_share=0.02)
    try:
        guard.threshold = (-1, -1, -1)          # every generation always due
        assert guard.due() == 2
        readings = iter([100.0, 100.01])        # the full collection "takes" 10 ms
        guard.clock = lambda: next(readings, now[0])
        guard.collect()                          # gen 2: 10 ms
        assert abs(guard.full_not_before - (100.01 + 0.01 / 0.02)) < 1e-9
        for t, gen in ((100.02, 1), (100.4, 1), (100.509, 1), (100.52, 2)):
            now[0] = t
            assert guard.due() == gen, t
    finally:
        guard.stop()


def test_freeze_keeps_start_up_out_of_full_collections_and_later_cycles_are_still_collected(qtbot, gc_in_main_thread):
    """``freeze`` (the studio calls it once its window is up) moves what lives then out of every
    later collection; a widget cycle made afterwards is still collected by the GUI thread's timer,
    and ``stop`` gives the objects back (a test's studio leaves nothing frozen)."""
    import gc

    before = len(gc.get_objects())
    gc_in_main_thread.freeze()
    assert gc.get_freeze_count() >= before // 2 > 0
    assert len(gc.get_objects()) < before // 2
    w = QWidget()
    w.cycle = w
    alive = weakref.ref(w)
    del w
    junk = [[i] for i in range(5000)]  # kept: past generation 0's threshold
    qtbot.waitUntil(lambda: alive() is None, timeout=60_000)
    del junk
    gc_in_main_thread.stop()
    assert gc.get_freeze_count() == 0
