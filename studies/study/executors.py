"""Where units run: local spawned worker processes (:class:`LocalExecutor`, one per :class:`AffinityLanes` lane) or a
Dask cluster (:class:`DaskExecutor`); and the progress line (:class:`Progress`).

An executor has ``submit(payload) -> future``, ``wait(pending) -> done`` and ``close()``; a future's result is the
worker's :class:`~studies.study.workers.Outcome`.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Hashable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Generic, TypeVar

from .payloads import structure_of
from .workers import dispatch, init_worker, spawning_with, worker_environment

T = TypeVar("T")


class AffinityLanes(Generic[T]):
    """Which worker ("lane") runs which ready unit: pure bookkeeping, no processes.

    Each structure gets a home lane when its first unit is added: the lane with the least work
    (queued plus running), lowest index on ties. A lane takes the oldest unit of its own queue; one
    whose queue is empty steals from the lane with the most queued, the newest unit of a structure
    it has already run if there is one (no new trace), else the newest unit. So a structure is traced
    in one process unless another would idle, and no lane idles while units are queued.
    """

    def __init__(self, lanes: int) -> None:
        self.queues: list[deque[tuple[Hashable, T]]] = [deque() for _ in range(lanes)]
        self.home: dict[Hashable, int] = {}
        self.busy: set[int] = set()
        self.ran: list[set[Hashable]] = [set() for _ in range(lanes)]

    def add(self, structure: Hashable, item: T) -> int:
        """Queue ``item`` on the home lane of ``structure`` (chosen now if it has none); returns that lane."""
        if structure not in self.home:
            load = [len(q) + (i in self.busy) for i, q in enumerate(self.queues)]
            self.home[structure] = load.index(min(load))
        self.queues[self.home[structure]].append((structure, item))
        return self.home[structure]

    def take(self, lane: int) -> T | None:
        """The next item for the idle ``lane`` (now busy), stolen if its own queue is empty; None if none is queued."""
        queue = self.queues[lane]
        if queue:
            structure, item = queue.popleft()
        else:
            victim = max(self.queues, key=len)
            if not victim:
                return None
            known = [k for k, (s, _) in enumerate(victim) if s in self.ran[lane]]
            index = known[-1] if known else -1
            structure, item = victim[index]
            del victim[index]
        self.busy.add(lane)
        self.ran[lane].add(structure)
        return item

    def free(self, lane: int) -> None:
        """``lane`` finished its item."""
        self.busy.discard(lane)

    def idle(self) -> list[int]:
        """The lanes not running anything."""
        return [i for i in range(len(self.queues)) if i not in self.busy]


#: How long (s) a stopping worker gets to exit before it is terminated (its interpreter unloads JAX, ~1 s).
WORKER_EXIT_TIMEOUT = 30.0


class LocalExecutor:
    """Local spawned worker processes, one single-process pool per :class:`AffinityLanes` lane.

    :meth:`submit` only queues (it returns a future of our own); :meth:`wait` hands queued units to
    idle lanes, once the run loop has submitted every ready unit, so that all of them are assigned.
    A lane whose process died gets a new one (its unit is recorded as an error, the sweep goes on).
    ``cache_dir``: JAX's persistent compilation cache, shared by the workers.
    """

    def __init__(self, workers: int, cache_dir: Path) -> None:
        self.cache_dir = Path(cache_dir)
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        self.pools = [self._pool() for _ in range(workers)]
        self.lanes: AffinityLanes[tuple[dict, Future]] = AffinityLanes(workers)
        self.running: dict[Future, tuple[int, Future]] = {}  # a lane's future → (lane, the run loop's future)

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=1,
            mp_context=get_context("spawn"),
            initializer=init_worker,
            initargs=(str(self.cache_dir), os.getpid()),  # the workers end with this process (init_worker)
        )

    def submit(self, payload: dict) -> Future:
        future: Future = Future()
        self.lanes.add(structure_of(payload), (payload, future))
        return future

    def _start(self, lane: int, payload: Any, task: Callable[[Any], Any] = dispatch) -> Future:
        # A pool spawns its process at its first submit: the worker environment must be in place then.
        with spawning_with(worker_environment(str(self.cache_dir))):
            try:
                return self.pools[lane].submit(task, payload)
            except BrokenProcessPool:  # its process died while idle
                self.pools[lane] = self._pool()
                return self.pools[lane].submit(task, payload)

    def _fill(self) -> None:
        for lane in self.lanes.idle():
            item = self.lanes.take(lane)
            if item is None:
                return
            payload, future = item
            self.running[self._start(lane, payload)] = (lane, future)

    def wait(self, pending: set) -> set:
        self._fill()
        while not (done := {f for f in pending if f.done()}):
            assert self.running, "units pending but none queued or running"
            for fut in futures_wait(set(self.running), return_when=FIRST_COMPLETED).done:
                lane, future = self.running.pop(fut)
                self.lanes.free(lane)
                if (exc := fut.exception()) is None:
                    future.set_result(fut.result())
                else:
                    future.set_exception(exc)
                    if isinstance(exc, BrokenProcessPool):
                        self.pools[lane].shutdown(wait=False)
                        self.pools[lane] = self._pool()
            self._fill()
        return done

    def close(self, abort: bool = False) -> None:
        """Stop the workers. Every worker is told to stop first, then waited for: their interpreters (JAX loaded)
        exit side by side, not one after the other. ``abort`` (the run was interrupted or failed): the workers are
        terminated, not left to finish units nobody will store."""
        processes = self._processes()
        if abort:
            for process in processes:
                process.terminate()
        for pool in self.pools:
            pool.shutdown(wait=False, cancel_futures=True)
        # the pools' manager threads are gone after shutdown(wait=False), so a second shutdown(wait=True) would
        # return at once: wait for the worker processes themselves (and any a pool listed only by then)
        processes += [p for p in self._processes() if p not in processes]
        for process in processes:
            process.join(WORKER_EXIT_TIMEOUT)
            if process.is_alive():
                process.terminate()
                process.join(WORKER_EXIT_TIMEOUT)
            if process.is_alive():  # one that outlived SIGTERM too: killed, so that close() never leaves a worker
                process.kill()
                process.join()

    def _processes(self) -> list:
        """The pools' worker processes."""
        return [p for pool in self.pools for p in list((getattr(pool, "_processes", None) or {}).values())]


class DaskExecutor:
    """Units on a Dask cluster: ``scheduler`` is its address (a client of our own, closed with the run) or a
    ``distributed.Client``."""

    def __init__(self, scheduler: Any) -> None:
        from distributed import Client

        self.own = not hasattr(scheduler, "submit")
        if self.own:
            try:
                self.client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}") from None
        else:
            self.client = scheduler

    def submit(self, payload: dict) -> Any:
        return self.client.submit(dispatch, payload, pure=False)

    def wait(self, pending: set) -> set:
        from distributed import wait

        done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
        return set(done)

    def close(self, abort: bool = False) -> None:
        if self.own:
            self.client.close()


class Progress:
    """One progress line on stderr: done/total, percent, elapsed, and an ETA from the time per unit computed so far.

    With N workers the rate already includes the parallelism (wall time per finished unit).
    """

    def __init__(self, total: int, stream: Any = None, enabled: bool = True) -> None:
        self.total = total
        self.done = 0
        self.reused = 0
        self.t0 = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    @staticmethod
    def _clock(seconds: float) -> str:
        if not math.isfinite(seconds):
            return "--:--"
        s = round(seconds)
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"

    def line(self, last: str = "") -> str:
        elapsed = time.perf_counter() - self.t0
        computed = self.done - self.reused  # units taken from the store cost nothing: not in the rate
        eta = elapsed / computed * (self.total - self.done) if computed else math.inf
        if self.done == self.total:
            eta = 0.0
        pct = 100.0 * self.done / self.total if self.total else 100.0
        width = 24
        bar = "#" * int(width * pct / 100) + "." * (width - int(width * pct / 100))
        text = f"[{bar}] {self.done}/{self.total} units {pct:3.0f}%  elapsed {self._clock(elapsed)}"
        text += f"  ETA {self._clock(eta)}"
        return text + (f"  last: {last}" if last else "")

    def step(self, last: str = "", reused: bool = False) -> None:
        """One more unit finished (``reused``: taken from the store); prints the line."""
        self.done += 1
        self.reused += reused
        if not self.enabled:
            return
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(self.line(last), end=end, file=self.stream, flush=True)
