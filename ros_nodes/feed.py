"""The run's samples, sent in batches over a pipe to the simulation node's process.

The co-simulation runs in the caller's process exactly as without ROS; :class:`FeedWriter` (an
observer-side buffer) collects each step's accelerations into arrays and sends one batch every
``batch_steps`` steps over a ``multiprocessing`` connection. :class:`FeedSource`, in the node's
process, is the :class:`~ros_nodes.source.SampleSource` that yields them. Sensor models,
publishing and recording so run in other processes and overlap with stepping instead of adding
to it; a full pipe blocks the writer, which bounds the memory when the node falls behind.

Messages on the pipe (pickled tuples): ``("batch", t, points, cars, diag)`` with ``t`` (n,),
``points`` (n, P, 3), ``cars`` (n, C, 3) or None, ``diag`` (n, 3) or None (iterations, residual,
contact losses); then one ``("end", status)``, status ``"completed"``, ``"failed: <why>"`` or
``"interrupted"``. A pipe closed without ``end`` (the caller died) ends the feed as ``"cut"``.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
from collections.abc import Iterator, Sequence
from multiprocessing.connection import Connection
from typing import Any

try:
    import fcntl
except ImportError:  # not POSIX
    fcntl = None  # type: ignore[assignment]

import numpy as np

from ros_nodes.source import Sample, StepDiagnostics

logger = logging.getLogger(__name__)

#: Steps per batch: a few kB per send, and 50 ms of simulated time at a 1 ms step.
DEFAULT_BATCH_STEPS = 50

#: Pipe buffer asked for (Linux's default limit for F_SETPIPE_SZ): about 190 batches of three
#: points, ~9,500 steps, against ~12 batches in the default 64 KiB.
PIPE_BYTES = 1 << 20


def feed_pipe(ctx: Any = multiprocessing, *, large: bool = True
              ) -> tuple[Connection, Connection]:
    """(read end, write end) of a one-way pipe for the feed; with ``large`` its buffer is
    enlarged to :data:`PIPE_BYTES` where the system allows (Linux): the run then never waits
    while the node's process starts up and matches the recorder (it fills the buffer
    meanwhile), and the buffer still bounds the memory when the node falls behind. A paced
    run keeps the default buffer, so its loop stays within ~600 steps of what is published
    (a Ctrl-C then stops the run itself, not only the stream)."""
    receive, send = ctx.Pipe(duplex=False)
    set_size = getattr(fcntl, "F_SETPIPE_SZ", None)  # None too where fcntl is missing
    if large and set_size is not None:
        with contextlib.suppress(OSError):  # above the system's limit: keep the default
            fcntl.fcntl(send.fileno(), set_size, PIPE_BYTES)
    return receive, send


class FeedClosed(Exception):
    """The node's end of the feed is gone (its process stopped or was killed)."""


class FeedWriter:
    """Caller side: buffers steps and sends them in batches.

    Args:
        conn: writable end of a ``multiprocessing.Pipe(duplex=False)``.
        n_points: observation points per step.
        n_cars: car bodies per step (0: none are sent).
        batch_steps: steps per batch.
    """

    def __init__(
        self, conn: Connection, n_points: int, n_cars: int, batch_steps: int = DEFAULT_BATCH_STEPS
    ) -> None:
        self._conn = conn
        self._n = 0
        self._batch = max(1, int(batch_steps))
        self._t = np.empty(self._batch)
        self._points = np.zeros((self._batch, n_points, 3))
        self._cars = np.zeros((self._batch, n_cars, 3)) if n_cars > 0 else None
        self._diag = np.zeros((self._batch, 3))
        self.closed = False
        self.sent_steps = 0
        self.last_sent_t: float | None = None
        self.unsent_from_t: float | None = None
        """First step of the batch whose send failed (the first step the node never got)."""

    def push(
        self,
        t: float,
        points_z: np.ndarray,
        cars_z: np.ndarray | None,
        iterations: int,
        residual: float,
        contact_losses: int,
    ) -> None:
        """Add one step (vertical accelerations only; x and y stay 0); send a full batch.

        Raises:
            FeedClosed: the node's process no longer reads (the step is dropped).
        """
        if self.closed:
            raise FeedClosed("feed closed")
        i = self._n
        self._t[i] = t
        self._points[i, :, 2] = points_z
        if self._cars is not None and cars_z is not None:
            self._cars[i, :, 2] = cars_z
        self._diag[i] = (iterations, residual, contact_losses)
        self._n = i + 1
        if self._n == self._batch:
            self.flush()

    def push_block(
        self,
        t: np.ndarray,
        points_z: np.ndarray,
        cars_z: np.ndarray | None,
        iterations: np.ndarray,
        residual: np.ndarray,
        contact_losses: np.ndarray,
    ) -> None:
        """:meth:`push` for n steps at once (``t`` (n,), ``points_z`` (n, P), ``cars_z``
        (n, C) or None, the rest (n,)): the same batches, copied slice-wise.

        Raises:
            FeedClosed: the node's process no longer reads (the steps not sent are dropped).
        """
        n, k = len(t), 0
        while k < n:
            if self.closed:
                raise FeedClosed("feed closed")
            i = self._n
            m = min(n - k, self._batch - i)
            rows = slice(k, k + m)
            self._t[i : i + m] = t[rows]
            self._points[i : i + m, :, 2] = points_z[rows]
            if self._cars is not None and cars_z is not None:
                self._cars[i : i + m, :, 2] = cars_z[rows]
            self._diag[i : i + m, 0] = iterations[rows]
            self._diag[i : i + m, 1] = residual[rows]
            self._diag[i : i + m, 2] = contact_losses[rows]
            self._n = i + m
            k += m
            if self._n == self._batch:
                self.flush()

    def flush(self) -> None:
        """Send what is buffered (nothing if empty)."""
        n = self._n
        if n == 0 or self.closed:
            return
        cars = None if self._cars is None else self._cars[:n].copy()
        self._n = 0
        if self.unsent_from_t is None:
            self.unsent_from_t = float(self._t[0])  # until the send below succeeds
        self._send(("batch", self._t[:n].copy(), self._points[:n].copy(), cars,
                    self._diag[:n].copy()))
        self.sent_steps += n
        self.last_sent_t = float(self._t[n - 1])
        self.unsent_from_t = None

    def finish(self, status: str) -> None:
        """Send the rest and the end marker, then close the pipe (idempotent, never raises)."""
        if self.closed:
            return
        try:
            self.flush()
            self._send(("end", status))
        except FeedClosed:
            pass
        self.closed = True
        self._conn.close()

    def _send(self, message: tuple) -> None:
        try:
            self._conn.send(message)
        except (BrokenPipeError, ConnectionError, OSError, EOFError) as exc:
            self.closed = True
            self._conn.close()
            raise FeedClosed(str(exc)) from None


class FeedSource:
    """Node side: a SampleSource yielding the steps received from a :class:`FeedWriter`.

    After iteration :attr:`end_status` is the caller's status (``"completed"``, ...) or
    ``"cut"`` when the pipe closed without an end marker.
    """

    def __init__(
        self,
        conn: Connection,
        dt: float,
        point_names: Sequence[str],
        car_indices: Sequence[int] = (),
    ) -> None:
        self._conn = conn
        self._dt = float(dt)
        self._names = tuple(point_names)
        self._cars = tuple(car_indices)
        self.end_status: str | None = None

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def point_names(self) -> Sequence[str]:
        return self._names

    @property
    def car_indices(self) -> Sequence[int]:
        return self._cars

    def __iter__(self) -> Iterator[Sample]:
        names, cars_k = self._names, self._cars
        try:
            while True:
                try:
                    message = self._conn.recv()
                except (EOFError, OSError):
                    self.end_status = "cut"
                    logger.warning("the run's feed closed without an end marker")
                    return
                if message[0] == "end":
                    self.end_status = str(message[1])
                    return
                _, t, points, cars, diag = message
                for i in range(len(t)):
                    p = points[i].tolist()
                    c = cars[i].tolist() if cars is not None else None
                    d = diag[i]
                    yield Sample(
                        float(t[i]),
                        {name: tuple(p[j]) for j, name in enumerate(names)},
                        {k: tuple(c[j]) for j, k in enumerate(cars_k)} if c is not None else None,
                        StepDiagnostics(int(d[0]), float(d[1]), int(d[2])),
                    )
        finally:
            self._conn.close()
