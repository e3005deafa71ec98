"""Process-wide settings: the collector's pause is shared by threads and restores what it found."""

import gc
import threading

from pimech.process import collection_paused


def test_collection_pause_restores_the_collector():
    assert gc.isenabled()
    with collection_paused():
        assert not gc.isenabled()
        with collection_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # the outer pause still holds
    assert gc.isenabled()
    gc.disable()
    try:
        with collection_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # off before: left off
    finally:
        gc.enable()


def test_collection_pause_ends_with_the_last_thread():
    inside, leave = threading.Event(), threading.Event()
    states = []

    def hold():
        with collection_paused():
            inside.set()
            leave.wait(10)

    other = threading.Thread(target=hold)
    other.start()
    assert inside.wait(10)
    with collection_paused():
        pass
    states.append(gc.isenabled())  # this thread is done, the other still converts
    leave.set()
    other.join(10)
    states.append(gc.isenabled())
    assert states == [False, True]
