"""One dedicated thread per simulator environment.

MuJoCo's EGL/OSMesa GL contexts are bound to the thread that made them, while a web server
(Gradio) calls its handlers from a thread pool. A :class:`SimWorker` owns one thread for its
whole life: everything that touches the environment — building it, ``reset``, ``observe``,
``execute``, ``close`` — is sent to that thread with :meth:`SimWorker.call`, which blocks the
caller until the function has run there and returns its result (or re-raises its exception
in the caller). Calls run one at a time, in the order they were made.

A call made from the worker's own thread (a function that calls back into the worker) runs at
once, inline, instead of waiting on itself.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, TypeVar

from geomanip.errors import AgentError

log = logging.getLogger(__name__)

T = TypeVar("T")

_STOP = object()


class SimWorker:
    """A thread that runs the calls sent to it, one at a time.

    Args:
        name: the thread's name (for logs), e.g. ``"sim-metaworld-basketball"``.
    """

    def __init__(self, name: str) -> None:
        self.name = str(name)
        self._queue: queue.Queue[Any] = queue.Queue()
        self._hooks: list[Callable[[], Any]] = []
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=self.name, daemon=True)
        self._thread.start()

    @property
    def thread_id(self) -> int | None:
        """The worker thread's identifier (``threading.get_ident()`` on it)."""
        return self._thread.ident

    @property
    def closed(self) -> bool:
        return self._closed

    def call(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """Run ``fn(*args, **kwargs)`` on the worker thread and return its result.

        Raises:
            AgentError: the worker is closed.
            Exception: whatever ``fn`` raised, re-raised in the caller.
        """
        if threading.get_ident() == self._thread.ident:
            return fn(*args, **kwargs)
        fut: Future[T] = Future()
        with self._lock:
            if self._closed:
                raise AgentError(f"the simulator worker {self.name!r} is closed; load the "
                                 "scene again")
            self._queue.put((fut, fn, args, kwargs))
        return fut.result()

    def on_close(self, hook: Callable[[], Any]) -> None:
        """Run ``hook()`` on the worker thread when the worker closes (e.g. ``env.close``);
        hooks run in reverse order of registration."""
        with self._lock:
            if self._closed:
                raise AgentError(f"the simulator worker {self.name!r} is closed")
            self._hooks.append(hook)

    def close(self, timeout_s: float = 30.0) -> None:
        """Run the close hooks on the worker thread, then stop it (idempotent). A hook's
        exception is logged, not raised, so that every hook runs."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            hooks = list(reversed(self._hooks))
            self._hooks.clear()
            done: Future[None] = Future()
            self._queue.put((done, self._run_hooks, (hooks,), {}))
            self._queue.put(_STOP)
        if threading.get_ident() == self._thread.ident:
            return  # closed from inside a call: the loop ends after it
        try:
            done.result(timeout=timeout_s)
        except Exception:  # pragma: no cover - _run_hooks never raises
            log.exception("closing %s", self.name)
        self._thread.join(timeout=timeout_s)

    @staticmethod
    def _run_hooks(hooks: list[Callable[[], Any]]) -> None:
        for hook in hooks:
            try:
                hook()
            except Exception:
                log.exception("a close hook failed")

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            fut, fn, args, kwargs = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # re-raised in the caller
                fut.set_exception(exc)

    def __enter__(self) -> SimWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SimWorker({self.name!r}, closed={self._closed})"
