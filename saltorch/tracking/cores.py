"""A spare core for one frame's step: work that splits into independent parts, one of them done in a second thread.

A tracker's step on the CPU is many small torch ops run one after the other (about 1,350 on a 640x360 frame of
target_aware). Where the tracker runs at fewer torch threads than the process has cores, its run lends the
tracking thread a second one (:func:`spare_core`), which reads the frames ahead, and the steps whose work falls
into independent parts made of big ops (the scale search's windows, the colour integral histogram's two bands
of rows, the template's update beside the colour model's) hand one part to it (:func:`in_parts`,
:func:`both`; :class:`Beside` where the part may run on past the caller's block: the template's update goes on
into the next frame until its models are read). Parts made of small ops are left whole: the two threads would
take turns at Python's lock (docs/speed.md). Each part is the same ops on the same inputs at the same torch
thread count, so the numbers are the same as in turn (the tests check them bit for bit): only the wall time
changes. Without a spare core, or inside a part, the parts run in turn. A part runs in its caller's
:func:`torch.inference_mode` (the tracker's steps run in it; torch keeps the mode per thread).

The spare core is a context variable: set by :func:`spare_core` in the thread that tracks, unseen in any other
(the spare thread among them, which therefore never waits on itself). A tracker driven one frame at a time
(:meth:`~saltorch.tracking.tracker.SalientTracker.init` and ``step``: a toolkit's adapter, a live source) lends
itself a spare core of its own for each call, kept across calls (:func:`spare_thread`); inside ``with
in_turn():`` it does not (one core's measurement, trackers run side by side in threads).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import Generic, TypeVar

import torch

__all__ = ["Beside", "available_cores", "both", "in_parts", "in_turn", "lent_core", "may_lend", "spare_core",
           "spare_thread"]

T = TypeVar("T")
U = TypeVar("U")


def available_cores() -> int:
    """The CPU cores this process may run on: its affinity mask (what a container or ``taskset`` allows),
    else the machine's count; at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity on this platform
        return max(1, os.cpu_count() or 1)


_SPARE: contextvars.ContextVar[ThreadPoolExecutor | None] = contextvars.ContextVar("saltorch_spare_core", default=None)
_IN_TURN: contextvars.ContextVar[bool] = contextvars.ContextVar("saltorch_in_turn", default=False)


def spare_thread(threads: int, name: str = "spare-core") -> ThreadPoolExecutor:
    """A one-thread executor to lend as a spare core (:func:`spare_core`), or to read frames ahead in, its
    thread (named ``name``) at ``threads`` torch intra-op threads, as the tracker's (a new thread starts at
    torch's default count, and the boxes depend on the count). Its thread ends with
    :meth:`~concurrent.futures.Executor.shutdown`, or once the executor is garbage-collected."""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix=name, initializer=torch.set_num_threads,
                              initargs=(threads,))


@contextlib.contextmanager
def spare_core(threads: int, pool: ThreadPoolExecutor | None = None) -> Iterator[ThreadPoolExecutor]:
    """Lend this thread a second one for the parts of its steps (:func:`both`, :func:`in_parts`) until the
    block ends. Yields its executor, which the tracker also gives work of its own (the frames it reads ahead).

    Args:
        threads: the torch threads of the spare core's thread (the tracker's).
        pool: an executor kept across blocks (:func:`spare_thread`: a streaming tracker's), left running at the
            end; None: one of the block's own, shut down at its end.
    """
    with contextlib.ExitStack() as stack:
        if pool is None:
            pool = stack.enter_context(spare_thread(threads))
        token = _SPARE.set(pool)
        try:
            yield pool
        finally:
            _SPARE.reset(token)


@contextlib.contextmanager
def in_turn() -> Iterator[None]:
    """Inside the block this thread's trackers lend themselves no spare core (:func:`may_lend` is False): the
    parts run in turn on one core, as a one-core measurement wants, or beside other trackers' threads. A
    spare core lent by :func:`spare_core` inside the block is lent still."""
    token = _IN_TURN.set(True)
    try:
        yield
    finally:
        _IN_TURN.reset(token)


def may_lend() -> bool:
    """Whether a tracker may lend itself a spare core here: none is lent and this is not an :func:`in_turn`
    block."""
    return _SPARE.get() is None and not _IN_TURN.get()


def lent_core() -> ThreadPoolExecutor | None:
    """The spare core lent to this thread (:func:`spare_core`), or None."""
    return _SPARE.get()


class Beside(Generic[U]):
    """``function()`` begun on the spare core where one is lent (here and now otherwise), its value taken when
    it is needed (:meth:`result`), so that this thread goes on meanwhile: with work beyond the caller's
    block (the template's update, which may run on into the next frame until its models are read). Where the
    spare core has not begun it by then (busy with other work: a frame read ahead) it is taken back and run
    here: it never waits in the spare core's queue. An exception in it is raised by :meth:`result`.

    Example:
        >>> with spare_core(threads=1):
        ...     later = Beside(lambda: torch.arange(4).sum())
        ...     here = torch.arange(3).sum()  # meanwhile
        ...     int(here + later.result())
        9
    """

    def __init__(self, function: Callable[[], U]) -> None:
        pool = _SPARE.get()
        self._function = function
        self._future: Future[U] | None = None if pool is None else pool.submit(_in_callers_mode(function))
        if self._future is None:
            self._value = function()

    def result(self) -> U:
        """The function's value (its exception raised), once it has ended."""
        if self._future is not None and self._future.cancel():  # not begun: run here
            self._future = None
            self._value = self._function()
        return self._value if self._future is None else self._future.result()

    def end(self) -> None:
        """Make sure it has ended, or will not begin (a caller that fails must not clean up under it)."""
        if self._future is not None and not self._future.cancel():
            wait([self._future])


def both(first: Callable[[], T], second: Callable[[], U]) -> tuple[T, U]:
    """``(first(), second())``, ``second`` on the spare core while ``first`` runs here where one is lent (in
    turn otherwise; :class:`Beside`: taken back if the spare core has not begun it when ``first`` ends). An
    exception in either is raised here, once both have ended."""
    if _SPARE.get() is None:
        return first(), second()
    pending = Beside(second)
    taken = _SPARE.set(None)  # the spare core is busy with the second: what the first splits runs in turn
    try:
        result = first()
    except BaseException:
        pending.end()  # the second part may touch what the first's caller cleans up: it ends first
        raise
    finally:
        _SPARE.reset(taken)
    return result, pending.result()


def _in_callers_mode(function: Callable[[], U]) -> Callable[[], U]:
    """``function`` to run in another thread under this thread's :func:`torch.inference_mode` (thread-local in
    torch: a pool's thread starts outside it, where the tensors the caller made inside it could not be
    updated in place)."""
    if not torch.is_inference_mode_enabled():
        return function

    def in_inference_mode() -> U:
        with torch.inference_mode():
            return function()

    return in_inference_mode


def in_parts(function: Callable[[slice], torch.Tensor], count: int) -> torch.Tensor:
    """``function(slice(0, count))`` for a ``function`` whose rows (along dim 0) are each computed from its own
    input alone (a batch of windows): made as two parts, the second half on the spare core where one is lent,
    and concatenated. Exact, not approximate: each row goes through the same ops as in one batch (the
    callers' tests check the parts against the whole bit for bit)."""
    if count < 2 or _SPARE.get() is None:
        return function(slice(0, count))
    half = (count + 1) // 2
    head, tail = both(lambda: function(slice(0, half)), lambda: function(slice(half, count)))
    return torch.cat([head, tail])
