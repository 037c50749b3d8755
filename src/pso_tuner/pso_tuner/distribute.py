"""Where batches of episodes run: in this process, or over a Dask cluster's workers.

A backend's :meth:`rows` runs ``fn(shared, *row_arrays, *args)`` and returns its tuple
of per-row arrays. ``shared`` is what every row needs and does not change between calls
(the plant variations' kernel arrays); ``row_arrays`` are split into chunks of rows.
Episodes are independent rows of the batch kernels, so a row's result does not depend on
which chunk, worker or thread ran it: the cluster's figures are the in-process ones, bit
for bit.

:class:`InProcess` (the default) calls ``fn`` once on all rows: numba's threads spread
them over this machine's cores, and Dask is not imported. :class:`DaskCluster` sends
``shared`` to every worker once, then one chunk of contiguous rows per worker per call.
Each worker's numba runs its chunk over that worker's cores, so the layout that fits is
one worker process per machine with one Dask thread (``--nthreads 1``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


class InProcess:
    """All rows in one call in this process (numba over the cores)."""

    def rows(self, fn: Callable, shared, arrays: Sequence[np.ndarray], *args) -> tuple:
        return fn(shared, *arrays, *args)

    def close(self) -> None:
        """Nothing to release; here so that every backend can be closed alike."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DaskCluster:
    """Rows spread over the workers of a Dask cluster.

    ``scheduler``: the scheduler's address (``"tcp://host:8786"``; the backend's own
    client, closed by :meth:`close`) or a ``dask.distributed.Client`` (the caller's).
    ``chunks``: chunks per call (default: one per worker). Workers need this package
    importable (the functions travel by reference, not by value).
    """

    def __init__(self, scheduler, chunks: int | None = None, timeout: float = 30.0):
        from dask.distributed import Client  # here, so the in-process path needs no Dask

        if isinstance(scheduler, str):
            self.client, self._own = Client(scheduler, timeout=timeout), True
        else:
            self.client, self._own = scheduler, False
        if chunks is not None and chunks < 1:
            raise ValueError(f"chunks must be >= 1, got {chunks}")
        self.chunks = chunks
        self._shared: tuple = (None, None)  # (object, its future on the workers)

    def _chunk_count(self) -> int:
        return self.chunks or max(1, len(self.client.nthreads()))

    def _scatter(self, shared):
        """``shared``'s future, sent to every worker the first time it is seen: later
        calls (every optimiser iteration) send only their rows."""
        if self._shared[0] is not shared:
            future = self.client.scatter(shared, broadcast=True, hash=False)
            self._shared = (shared, future)
        return self._shared[1]

    def rows(self, fn: Callable, shared, arrays: Sequence[np.ndarray], *args) -> tuple:
        n = len(arrays[0])
        cuts = np.linspace(0, n, min(self._chunk_count(), n) + 1).round().astype(int)
        future = self._scatter(shared)
        futures = [
            self.client.submit(fn, future, *(a[lo:hi] for a in arrays), *args, pure=False)
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)
            if hi > lo
        ]
        parts = self.client.gather(futures)
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(len(parts[0])))

    def close(self) -> None:
        """Release the workers' copy of the shared data; close the client if it is ours."""
        self._shared = (None, None)
        if self._own:
            self.client.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def backend(scheduler=None, **options) -> InProcess | DaskCluster:
    """In-process without ``scheduler``; else a :class:`DaskCluster` on it."""
    return InProcess() if scheduler is None else DaskCluster(scheduler, **options)
