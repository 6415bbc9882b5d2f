"""The engines of a sweep: its chunks run in this process (a thread pool, one chunk a thread) or on a Dask
cluster (a bounded window of chunks in flight), each result handed back as it comes; and the progress
line on stderr that counts the chunks.

Which engine runs and what each promises is in ``thelen.sweep``'s module docstring.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from typing import Callable

from .sweep_chunk import _run_chunk


class _Progress:
    def __init__(self, show: bool, total: int, done: int, n_sets: int, label: str) -> None:
        self.show, self.total, self.done, self.n_sets, self.label = show, total, done, n_sets, label
        self.start = time.perf_counter()
        self.first = done
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def step(self) -> None:
        self.done += 1
        if not self.show:
            return
        now = time.perf_counter()
        if not self.tty and now - self.last < 5.0 and self.done < self.total:
            return
        self.last = now
        el = now - self.start
        rate = (self.done - self.first) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        line = f"{self.label}: {self.done}/{self.total} chunks, {el:.0f} s" + (f", ~{eta:.0f} s left" if math.isfinite(eta) else "")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)
        if self.tty and self.done == self.total:
            print(file=sys.stderr)


def _in_process(pending: list[int], payload: Callable, finish: Callable, workers: int) -> None:
    """Run the chunks in this process, ``workers`` at a time, each on one thread (as a Dask worker thread runs
    one): a pool that takes the next chunk as soon as one ends keeps every core busy on a machine shared with
    other work, where one batch split evenly over the threads waits for its slowest thread. Results are
    written (``finish``) here, in the calling thread, as they come."""
    if workers == 1:
        for i in pending:
            pi, part_i, so, ot, red = payload(i)
            finish(i, _run_chunk(pi, part_i, so, ot, red, 1))
        return
    from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

    todo = iter(pending)
    running: dict[Future, int] = {}
    pool = ThreadPoolExecutor(workers, thread_name_prefix="thelen-sweep")

    def submit() -> None:
        i = next(todo, None)
        if i is not None:
            pi, part_i, so, ot, red = payload(i)
            running[pool.submit(_run_chunk, pi, part_i, so, ot, red, 1)] = i

    try:
        for _ in range(2 * workers):  # a chunk waiting behind each running one, no more: memory per chunk
            submit()
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=running.__getitem__):
                i = running.pop(fut)
                out = fut.result()
                submit()
                finish(i, out)
    except BaseException:
        # an error or Ctrl-C: no new chunk starts, the running ones end (a chunk's time at most) and those
        # that ended well are written, so that a resumed sweep computes none of them again
        pool.shutdown(wait=True, cancel_futures=True)
        for fut, i in sorted(running.items(), key=lambda x: x[1]):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                finish(i, fut.result())
        raise
    pool.shutdown(wait=True)


def _on_dask(client, pending: list[int], payload: Callable, finish: Callable) -> None:
    """Submit the chunks with a bounded window (a few per worker thread); write each result as it comes."""
    from distributed import as_completed

    slots = max(2, 2 * sum(client.nthreads().values()))
    token = uuid.uuid4().hex[:12]
    todo = iter(pending)
    key_of = {}

    def submit(i):
        fut = client.submit(_run_chunk, *payload(i), 1, key=f"thelen-sweep-{token}-{i}", pure=False)
        key_of[fut.key] = i
        return fut

    first = [submit(i) for _, i in zip(range(slots), todo)]
    queue = as_completed(first)
    try:
        for fut in queue:
            i = key_of.pop(fut.key)
            out = fut.result()
            fut.release()
            nxt = next(todo, None)
            if nxt is not None:
                queue.add(submit(nxt))
            finish(i, out)
    except BaseException:
        for fut in list(queue.futures):
            fut.cancel()
        raise
