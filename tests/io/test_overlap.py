"""ReadAhead and WriteBehind: order, nothing lost, bounded depth, exceptions re-raised in the caller, early close."""
import threading
import time

import pytest

from centerloc3d.io.overlap import ReadAhead, WriteBehind


def test_read_ahead_keeps_order_and_reads_at_most_depth_ahead():
    produced = []

    def source():
        for i in range(50):
            produced.append(i)
            yield i

    reader = ReadAhead(source(), depth=3)
    assert next(reader) == 0
    time.sleep(0.2)
    assert len(produced) <= 1 + 3 + 1  # taken + queued + the one waiting to be queued
    assert [0] + list(reader) == list(range(50))
    assert list(reader) == []  # exhausted stays exhausted


def test_read_ahead_reraises_the_source_exception_after_the_items_before_it():
    def source():
        yield from range(3)
        raise KeyboardInterrupt  # e.g. Ctrl-C while decoding: the consumer sees the frames done, then the interrupt

    got = []
    with pytest.raises(KeyboardInterrupt):
        for item in ReadAhead(source(), depth=2):
            got.append(item)
    assert got == [0, 1, 2]


def test_read_ahead_close_stops_the_thread_and_closes_the_source():
    closed = threading.Event()

    def source():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    reader = ReadAhead(source(), depth=2)
    assert next(reader) == 0
    reader.close()
    assert closed.wait(2.0) and not reader._thread.is_alive()
    with pytest.raises(StopIteration):
        next(reader)


def test_write_behind_calls_in_order_and_close_waits_for_all():
    done = []

    def slow(i, square):
        time.sleep(0.002)
        done.append((i, square))

    with WriteBehind(slow, depth=2) as writer:
        for i in range(40):
            writer.submit(i, i * i)
    assert done == [(i, i * i) for i in range(40)]
    with pytest.raises(RuntimeError, match="after close"):
        writer.submit(1, 1)


def test_write_behind_error_is_raised_by_submit_or_close_and_later_items_are_not_run():
    done = []

    def fn(i):
        if i == 3:
            raise ValueError("item 3 failed")
        done.append(i)

    writer = WriteBehind(fn, depth=1)
    with pytest.raises(ValueError, match="item 3 failed"):
        for i in range(100):
            writer.submit(i)
            time.sleep(0.001)
    writer.close()  # the error was raised once; the thread is gone
    assert done == [0, 1, 2] and not writer._thread.is_alive()
    writer = WriteBehind(fn, depth=8)
    for i in range(5):
        writer.submit(i)
    with pytest.raises(ValueError, match="item 3 failed"):
        writer.close()
    assert done == [0, 1, 2, 0, 1, 2]


def test_write_behind_block_error_cancels_the_waiting_items_and_propagates():
    started = threading.Event()
    release = threading.Event()
    done = []

    def fn(i):
        started.set()
        release.wait(2.0)
        time.sleep(0.05 * (i > 0))
        done.append(i)

    with pytest.raises(KeyError):
        with WriteBehind(fn, depth=4) as writer:
            for i in range(4):
                writer.submit(i)
            started.wait(2.0)
            release.set()
            raise KeyError("the caller failed")
    assert done[:1] == [0] and len(done) <= 2  # the call under way finishes, the waiting ones are dropped


def test_depth_must_be_positive():
    with pytest.raises(ValueError, match="depth"):
        ReadAhead([], depth=0)
    with pytest.raises(ValueError, match="depth"):
        WriteBehind(print, depth=0)
