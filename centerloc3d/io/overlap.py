"""Overlapping the stages of a job with threads: read ahead of the consumer, write behind the producer.

:class:`ReadAhead` iterates a source (decoding video frames, reading images)
in a background thread, a bounded number of items ahead; :class:`WriteBehind`
hands items to a function (encoding, drawing, writing files) in a background
thread, a bounded number of items behind. Both keep the order of the items,
lose none at the end and re-raise the background thread's exception in the
caller's thread (the same exception object, ``KeyboardInterrupt`` included).

They pay off where the background work releases the GIL (OpenCV's decoding,
encoding and drawing, file writes and ``fsync``, NumPy, torch and
onnxruntime compute): pure-Python work only interleaves.
"""
from __future__ import annotations

import queue
import threading
from typing import Callable, Iterable

_ITEM, _END, _ERROR = 0, 1, 2
_POLL_S = 0.05  # how often a blocked put looks whether the other side has stopped


class ReadAhead:
    """Iterate ``source`` in a background thread, at most ``depth`` items ahead of the consumer.

    Items come out in the source's order. When the source raises (any
    ``BaseException``), the items before it come out first, then the consumer's
    ``next()`` raises that exception. :meth:`close` (also on leaving a ``with``
    block) stops the thread and closes the source (a generator's ``finally``
    runs in the background thread) without reading it to its end.
    """

    def __init__(self, source: Iterable, depth: int = 4, name: str = "read-ahead"):
        if int(depth) < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._queue: queue.Queue = queue.Queue(maxsize=int(depth))
        self._stop = threading.Event()
        self._finished = False
        self._thread = threading.Thread(target=self._run, args=(iter(source),), name=name, daemon=True)
        self._thread.start()

    def _put(self, entry) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(entry, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def _run(self, it) -> None:
        try:
            for item in it:
                if not self._put((_ITEM, item)):
                    return
            self._put((_END, None))
        except BaseException as exc:  # handed to the consumer, re-raised there
            self._put((_ERROR, exc))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    def __iter__(self):
        return self

    def __next__(self):
        if self._finished:
            raise StopIteration
        kind, value = self._queue.get()
        if kind == _ITEM:
            return value
        self._finished = True
        self._thread.join()
        if kind == _ERROR:
            raise value
        raise StopIteration

    def close(self) -> None:
        """Stop reading (items not taken yet are dropped) and wait for the thread to end."""
        self._finished = True
        self._stop.set()
        while self._thread.is_alive():
            try:
                while True:
                    self._queue.get_nowait()
            except queue.Empty:
                pass
            self._thread.join(timeout=_POLL_S)

    def __enter__(self) -> "ReadAhead":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class WriteBehind:
    """Call ``fn(*args)`` for every :meth:`submit` ``(*args)`` in a background thread, in submission order,
    at most ``depth`` calls waiting.

    An exception of ``fn`` (any ``BaseException``) stops the calls (later items
    are dropped) and is re-raised in the caller's thread by the next
    :meth:`submit` or by :meth:`close`. :meth:`close` waits until every item
    submitted before it is done (``cancel=True``: drops those not started).
    ``with WriteBehind(...) as w:`` closes on leaving the block: it waits for
    the items on a normal exit and cancels them when the block raised (that
    exception then propagates; the writer's own one only when the block did
    not raise).
    """

    def __init__(self, fn: Callable, depth: int = 4, name: str = "write-behind"):
        if int(depth) < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        self._fn = fn
        self._queue: queue.Queue = queue.Queue(maxsize=int(depth))
        self._error: BaseException | None = None  # not yet re-raised
        self._failed = threading.Event()  # set for good by the first exception
        self._cancel = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            kind, args = self._queue.get()
            if kind == _END:
                return
            if self._failed.is_set() or self._cancel.is_set():
                continue  # drained, not run
            try:
                self._fn(*args)
            except BaseException as exc:
                self._error = exc
                self._failed.set()

    def _raise(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    def submit(self, *args) -> None:
        """Queue ``fn(*args)``; blocks while ``depth`` calls wait. Raises the background call's exception, if any."""
        if self._closed:
            raise RuntimeError("WriteBehind: submit after close")
        self._raise()
        while True:
            if self._failed.is_set() and self._error is None:
                raise RuntimeError("WriteBehind: an earlier call failed (its exception was raised already)")
            try:
                self._queue.put((_ITEM, args), timeout=_POLL_S)
                return
            except queue.Full:
                self._raise()

    def close(self, cancel: bool = False) -> None:
        """Wait for the submitted calls (``cancel``: drop those not started), end the thread, raise its exception.

        Safe to call again (e.g. after an interrupted wait): it waits for the thread again.
        """
        if cancel:
            self._cancel.set()
        if not self._closed:
            self._queue.put((_END, None))  # the thread always drains the queue: this never blocks for long
            self._closed = True
        self._thread.join()
        self._raise()

    def __enter__(self) -> "WriteBehind":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            try:
                self.close(cancel=True)
            except BaseException:  # the block's exception is the one to report
                pass
        return False
