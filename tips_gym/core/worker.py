"""Learning beside the simulator: a background lane for torch work, and a torch thread limit.

A :class:`Lane` runs the jobs given to it one after another, in the order they were
given, on a thread of its own (torch releases the GIL while it computes, so the env
steps meanwhile). Whoever reads what the jobs write calls :meth:`Lane.join` first; the
jobs' inputs (batches drawn from a buffer, random numbers) are drawn by the caller when
it submits, so every update sees what it would have seen run inline, and the results
are the same bit for bit. A lane that does not overlap runs each job at once. Jobs
given inside :meth:`Lane.held` start when the block ends, so that the caller finishes
its own work first.

Torch work runs under :func:`torch_threads`: the networks are small, and torch's
default of one thread per core makes each of their operations slower, often much
slower on a busy machine. The limit is the calling thread's own (torch keeps its
thread setting per thread) and is restored afterwards; a lane's thread keeps it for
good.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

import torch

__all__ = ["Lane", "resolve", "torch_threads"]

T = TypeVar("T")


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch threads in this thread; restore the setting after.

    ``None`` leaves the setting as it is.
    """
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    if before == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def resolve(value: float | Future[float]) -> float:
    """A job's result (waiting for it), or ``value`` itself when it is a number."""
    return value.result() if isinstance(value, Future) else value


class Lane:
    """Jobs run one at a time in submission order, beside the caller or inline.

    Args:
        name: Names the lane's thread (``tips-<name>``).
        overlap: Run jobs on the lane's thread (``True``) or at once in the caller's.
        threads: Torch threads for the jobs (see :func:`torch_threads`); ``None``: torch's.

    The thread starts with the first job that overlaps; pickling or copying a lane
    joins it and keeps its settings, not its thread, and a forked process starts its
    own. An exception in a job is raised by
    the next :meth:`join` (in the caller's thread), after the jobs before it have run.

    Example:
        >>> lane = Lane("example")
        >>> results = []
        >>> for i in range(3):
        ...     _ = lane.submit(results.append, i)
        >>> lane.join()
        >>> results
        [0, 1, 2]

    """

    def __init__(self, name: str, *, overlap: bool = True, threads: int | None = 1) -> None:
        self.name = name
        self.overlap = bool(overlap)
        self.threads = threads
        self._executor: ThreadPoolExecutor | None = None
        self._pending: list[Future[Any]] = []
        self._held: list[tuple[Future[Any], Callable[..., Any], tuple[Any, ...]]] | None = None
        self._pid = os.getpid()

    def submit(self, fn: Callable[..., T], *args: Any) -> Future[T]:
        """Run ``fn(*args)`` after the jobs before it; its future (done already inline)."""
        if not self.overlap:
            done: Future[T] = Future()
            with torch_threads(self.threads):
                done.set_result(fn(*args))  # an exception is raised here, at once
            return done
        if self._held is not None:
            future: Future[T] = Future()
            self._held.append((future, fn, args))
            self._pending.append(future)
            return future
        future = self._start(Future(), fn, args)
        self._pending.append(future)
        return future

    def _start(self, future: Future[T], fn: Callable[..., T], args: tuple[Any, ...]) -> Future[T]:
        """Queue ``fn(*args)`` on the lane's thread; its outcome goes to ``future``."""
        if self._executor is not None and self._pid != os.getpid():  # forked: no thread
            self._executor, self._pending = None, []
        if self._executor is None:
            self._pid = os.getpid()
            self._executor = ThreadPoolExecutor(
                max_workers=1,
                thread_name_prefix=f"tips-{self.name}",
                initializer=_limit,
                initargs=(self.threads,),
            )
        self._executor.submit(_run_into, future, self.threads, fn, args)
        return future

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """Keep the jobs given in the block from starting until it ends (or a join).

        The caller's thread then runs the rest of the block without sharing the
        interpreter with them: on networks this small most of a job is Python, which
        holds the GIL. The jobs run in the order given, as always.
        """
        if not self.overlap or self._held is not None:
            yield
            return
        self._held = []
        try:
            yield
        finally:
            self._release()

    def _release(self) -> None:
        held, self._held = self._held, None
        for future, fn, args in held or ():
            self._start(future, fn, args)

    @property
    def queued(self) -> int:
        """Jobs given since the last :meth:`join` (done or not)."""
        return len(self._pending)

    @property
    def busy(self) -> bool:
        """Whether a job is still queued or running."""
        return any(not f.done() for f in self._pending)

    def join(self) -> None:
        """Wait for every job given so far; raise the first exception one of them raised."""
        if self._held is not None:  # a join inside held(): the held jobs start now
            self._release()
            self._held = []
        pending, self._pending = self._pending, []
        error: BaseException | None = None
        for future in pending:
            exc = future.exception()
            if exc is not None and error is None:
                error = exc
        if error is not None:
            raise error

    def close(self) -> None:
        """Join, then stop the thread (a later job starts a new one)."""
        try:
            self.join()
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True)
                self._executor = None

    def __getstate__(self) -> dict[str, Any]:
        self.join()
        return {"name": self.name, "overlap": self.overlap, "threads": self.threads}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["name"], overlap=state["overlap"], threads=state["threads"])  # type: ignore[misc]

    def __deepcopy__(self, memo: dict[int, Any]) -> Lane:
        self.join()
        return Lane(self.name, overlap=self.overlap, threads=self.threads)


def _limit(threads: int | None) -> None:
    """Set a lane thread's limit, after torch's lazy set-up of the thread.

    Torch gives a thread, at its first parallel operation, the thread count set last in
    any thread; asking for the count first runs that set-up, so the limit stays.
    """
    if threads is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def _run_into(
    future: Future[T], threads: int | None, fn: Callable[..., T], args: tuple[Any, ...]
) -> None:
    """Run ``fn(*args)`` on a lane's thread; its result or exception into ``future``."""
    if not future.set_running_or_notify_cancel():
        return
    _limit(threads)
    try:
        future.set_result(fn(*args))
    except BaseException as exc:  # raised in the caller's thread by the next join
        future.set_exception(exc)
