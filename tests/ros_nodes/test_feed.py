"""The run's feed to the node: a block of steps gives the batches its steps one by one give."""

from __future__ import annotations

import multiprocessing

import numpy as np
import pytest

from ros_nodes.feed import FeedClosed, FeedSource, FeedWriter


def _steps(n: int, points: int, cars: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    return {"t": (np.arange(n) + 1) * 1e-3, "points": rng.normal(size=(n, points)),
            "cars": rng.normal(size=(n, cars)), "iterations": rng.integers(1, 9, n),
            "residual": rng.random(n) * 1e-9, "losses": rng.integers(0, 3, n)}  # fmt: skip


def _sent(push, n_points: int, n_cars: int, batch: int) -> list[tuple]:
    receive, send = multiprocessing.Pipe(duplex=False)
    writer = FeedWriter(send, n_points, n_cars, batch_steps=batch)
    push(writer)
    writer.finish("completed")
    out = []
    while True:
        try:
            out.append(receive.recv())
        except EOFError:
            return out


@pytest.mark.parametrize(("n", "batch", "cut"), [(23, 7, [5, 9]), (50, 50, [50]), (3, 10, [])])
def test_push_block_sends_the_batches_of_single_pushes(n: int, batch: int,
                                                       cut: list[int]) -> None:
    s = _steps(n, 3, 2)

    def one_by_one(w: FeedWriter) -> None:
        for i in range(n):
            w.push(float(s["t"][i]), s["points"][i], s["cars"][i], int(s["iterations"][i]),
                   float(s["residual"][i]), int(s["losses"][i]))

    def in_blocks(w: FeedWriter) -> None:  # blocks of uneven sizes, across batch boundaries
        for rows in np.split(np.arange(n), cut):
            w.push_block(s["t"][rows], s["points"][rows], s["cars"][rows],
                         s["iterations"][rows], s["residual"][rows], s["losses"][rows])

    expected, got = _sent(one_by_one, 3, 2, batch), _sent(in_blocks, 3, 2, batch)
    assert [m[0] for m in got] == [m[0] for m in expected] == ["batch"] * -(-n // batch) + ["end"]
    for a, b in zip(expected[:-1], got[:-1], strict=True):
        for x, y in zip(a[1:], b[1:], strict=True):
            np.testing.assert_array_equal(x, y)
    # and the node's side reads the steps back (x and y stay 0)
    receive, send = multiprocessing.Pipe(duplex=False)
    writer = FeedWriter(send, 3, 2, batch_steps=batch)
    in_blocks(writer)
    writer.finish("completed")
    samples = list(FeedSource(receive, 1e-3, ["a", "b", "c"], [1, 2]))
    assert [x.t for x in samples] == list(s["t"])
    assert [x.points["b"] for x in samples] == [(0.0, 0.0, z) for z in s["points"][:, 1]]
    assert [x.diagnostics.iterations for x in samples] == list(s["iterations"])


def test_a_closed_feed_says_from_which_step_nothing_arrived() -> None:
    receive, send = multiprocessing.Pipe(duplex=False)
    writer = FeedWriter(send, 1, 0, batch_steps=4)
    t = (np.arange(10) + 1) * 1e-3
    one = np.ones(10)
    writer.push_block(t[:4], one[:4, None], None, one[:4], one[:4], one[:4])  # one batch sent
    receive.close()
    with pytest.raises(FeedClosed):
        writer.push_block(t[4:], one[4:, None], None, one[4:], one[4:], one[4:])
    assert writer.last_sent_t == t[3]
    assert writer.unsent_from_t == t[4]


def test_feed_pipe_holds_the_start_of_a_run_without_a_reader() -> None:
    # While the node's process starts and matches the recorder nobody reads the feed: the
    # run must not stall on it for the first thousands of steps (the default 64 KiB pipe
    # held ~600 steps of the main command).
    import fcntl
    import threading
    from pathlib import Path

    from ros_nodes.feed import PIPE_BYTES, feed_pipe

    limit = int(Path("/proc/sys/fs/pipe-max-size").read_text())
    if limit < PIPE_BYTES:
        pytest.skip(f"pipe-max-size {limit} < {PIPE_BYTES}")
    receive, send = feed_pipe()
    assert fcntl.fcntl(send.fileno(), fcntl.F_GETPIPE_SZ) == PIPE_BYTES
    writer = FeedWriter(send, 3, 0)
    t = (np.arange(5000) + 1) * 1e-3
    z = np.zeros(5000)
    done = threading.Event()

    def push() -> None:
        writer.push_block(t, np.zeros((5000, 3)), None, z, z, z)
        done.set()

    threading.Thread(target=push, daemon=True).start()
    assert done.wait(10.0), "5000 steps did not fit into the feed without a reader"
    receive.close()
