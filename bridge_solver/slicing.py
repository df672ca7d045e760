"""Spectrum slicing: the eigenpairs of ``K phi = lam M phi`` below a bound, ~80 per shift.

Why: one shift-invert Lanczos run (``eigsh``) for a few hundred modes spends much of its time
outside the factorisation: ARPACK's reorthogonalisation grows as ``n ncv^2`` with
``ncv ~ 2 k`` Lanczos vectors, and so does forming the Ritz vectors. Several shifts spread over
the interval, each finding the eigenvalues nearest to it, keep that small; they are
independent, so they run in parallel processes; and each shift's factorisation of ``K - s M``
gives, for free, the Sturm count ``nu(s)`` (the number of eigenvalues below ``s``: the negative
pivots of its LDL^T, :func:`bridge_solver.linalg.negative_pivots`), which proves the result
complete. Each slice pays its own factorisation, though: where that dominates (the n lowest
modes of a large solid), one run about ``FLOOR`` plus one Sturm count is cheaper
(:func:`lowest_eigenpairs`, :data:`SINGLE_MAX`).

Method (:func:`eigenpairs_below`):

1. ``nu(upper)`` from one factorisation: how many eigenvalues the interval holds.
2. Windows ``[b_i, b_(i+1)]`` from ``FLOOR`` (just below zero) to ``upper`` with about
   ``per_slice`` eigenvalues each, for a count growing as ``f^1.25`` (:data:`GROWTH`, measured
   on both viaduct models; a wrong guess costs time, not correctness); one shift at the middle
   of each.
3. Each shift (:func:`solve_slice`): factorise ``K - s M``, count its negative pivots, and run
   eigsh for the k eigenvalues nearest ``s``, growing k until they reach past both window
   edges, so that every eigenvalue in the window is among them.
4. Adjacent slices overlap; each pair is cut in the widest gap between eigenvalues in their
   common complete range, so no mode is taken twice or lost at a cut.
5. Check, for every pair of consecutive points (``FLOOR``, the shifts, ``upper``), that the
   number of eigenvalues taken between them equals the difference of their Sturm counts; any
   miss or duplicate raises :class:`EigenError`.

Results are a pure function of ``(K, M, upper, per_slice)``: the windows depend only on counts,
eigsh starts from a fixed vector, every slice runs with single-threaded BLAS (so the number of
worker processes cannot change a bit), and each mode's sign is fixed (:func:`fix_signs`).
"""

from __future__ import annotations

import logging
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from itertools import pairwise
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.context import BaseContext

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse import linalg as sla
from threadpoolctl import threadpool_limits

from bridge_solver.errors import EigenError
from bridge_solver.linalg import negative_pivots, symmetric_lu

__all__ = [
    "FLOOR",
    "PER_SLICE",
    "SOLVER_VERSION",
    "Slice",
    "eigenpairs_below",
    "fix_signs",
    "lowest_eigenpairs",
    "solve_slice",
    "sturm_count",
]

log = logging.getLogger(__name__)

SOLVER_VERSION = 1
"""The version of the modal basis this solver returns: bump it when the bits that
:func:`bridge_solver.modal.compute_modes` returns change (this module, the factorisation of
:mod:`bridge_solver.linalg`, the dense path or the normalisation in :mod:`bridge_solver.modal`),
even by round-off. It is part of the mode cache's key (:func:`bridge_solver.mode_cache.basis_key`),
so a basis written by an older solver is never reused: a run's answer cannot depend on the
cache's history."""

FLOOR = -((2 * math.pi * 0.01) ** 2)
"""Lower end of every interval, (rad/s)^2: just below zero, so rigid-body modes would be counted."""
PER_SLICE = 80
"""Eigenvalues per slice aimed at; ARPACK's cost per mode grows with it, the shifts' with 1/it."""
GROWTH = 1.25
"""Exponent p of the eigenvalue count N ~ f^p assumed to place windows when nothing better is
known: the frame viaduct has N(38.9 Hz) = 80, N(100 Hz) = 262 (p = 1.26), the 0.4 m solid
N(50 Hz) = 114, N(100 Hz) = 268 (p = 1.23). A wrong p costs time (larger k), not correctness."""
SINGLE_MAX = 300
"""Up to this many lowest modes, one shift-invert run about ``FLOOR`` (then one Sturm count):
on the 0.4 m solid viaduct the 200 lowest modes cost 50 s of CPU that way (402 solves, one
factorisation) against about twice that in slices (each slice's factorisation, and the overlap
of their reaches), which only a second idle core repays."""
PARALLEL_MIN_DOFS = 40_000
"""Models with fewer DOFs solve their slices in this process: a worker's start-up (about 1 s)
would cost more than it saves."""
_SEED = 20_240_617


def _fixed_vector(n: int) -> NDArray[np.float64]:
    """A fixed pseudo-random vector of length n: eigsh's start and the sign reference."""
    return np.random.default_rng(_SEED).standard_normal(n)


def fix_signs(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """``phi`` with each column's sign chosen so its product with a fixed random vector is > 0.

    A mode's sign is arbitrary; fixing it makes a modal basis reproducible. A fixed random
    reference (rather than, say, the largest component) cannot tie on symmetric structures,
    whose mode shapes have many components of equal magnitude.
    """
    s = _fixed_vector(phi.shape[0]) @ phi
    return phi * np.where(s < 0, -1.0, 1.0)[None, :]


def sturm_count(K: sparse.spmatrix, M: sparse.spmatrix, shift: float) -> int:
    """Number of eigenvalues of ``(K, M)`` below ``shift`` (inertia of ``K - shift M``)."""
    try:
        return negative_pivots(symmetric_lu(K - shift * M))
    except RuntimeError as exc:
        msg = f"K - s M is singular at s = {shift:.6g} (an eigenvalue): {exc}"
        raise EigenError(msg) from None


@dataclass(frozen=True)
class Slice:
    """The eigenpairs nearest one shift: all those with ``|lam - shift| < reach``.

    ``below``: the Sturm count at the shift; ``lam`` ascending; ``phi`` M-normalised.
    """

    shift: float
    below: int
    lam: NDArray[np.float64]
    phi: NDArray[np.float64]

    @property
    def reach(self) -> float:
        """Distance from the shift to the farthest eigenvalue found."""
        return float(np.max(np.abs(self.lam - self.shift)))


def solve_slice(
    K: sparse.spmatrix, M: sparse.spmatrix, shift: float, lo: float, hi: float, k: int
) -> Slice:
    """Every eigenpair in ``[lo, hi]`` (and more), by shift-invert Lanczos about ``shift``.

    Starts with ``k`` eigenvalues and, while the farthest found does not lie beyond both
    ``lo`` and ``hi``, asks for more (extrapolating the count to the distance needed).
    Single-threaded BLAS, fixed start vector: the same inputs give the same bits anywhere.
    """
    n = K.shape[0]
    t0 = time.perf_counter()
    with threadpool_limits(1):
        try:
            lu = symmetric_lu((K - shift * M).tocsc())
        except RuntimeError as exc:
            msg = f"K - s M is singular at the shift s = {shift:.6g}: {exc}"
            raise EigenError(msg) from None
        below = negative_pivots(lu)
        opinv = sla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
        v0 = _fixed_vector(n)
        need = max(shift - lo, hi - shift)
        k = min(max(k, 1), n - 1)
        while True:
            try:
                lam, phi = sla.eigsh(K, k=k, M=M, sigma=shift, which="LM", OPinv=opinv, v0=v0)
            except (sla.ArpackNoConvergence, sla.ArpackError) as exc:
                msg = f"eigsh did not converge for {k} modes about {shift:.6g} (rad/s)^2: {exc}"
                raise EigenError(msg) from None
            reach = float(np.max(np.abs(lam - shift)))
            log.debug(
                "slice about %.4g Hz: %d eigenvalues, %.4g-%.4g Hz, window %.4g-%.4g Hz, %.2f s",
                _hz(shift), k, _hz(lam.min()), _hz(lam.max()), _hz(lo), _hz(hi),
                time.perf_counter() - t0,
            )  # fmt: skip
            if reach > need or k >= n - 1:
                break
            k = min(n - 1, max(k + 8, math.ceil(1.2 * k * need / reach) + 4))
    order = np.argsort(lam)
    return Slice(shift, below, lam[order], phi[:, order])


_WORKER: dict[str, sparse.spmatrix] = {}


def _init_worker(K: sparse.spmatrix, M: sparse.spmatrix) -> None:
    _WORKER["K"], _WORKER["M"] = K, M


def _worker_slice(shift: float, lo: float, hi: float, k: int) -> Slice:
    return solve_slice(_WORKER["K"], _WORKER["M"], shift, lo, hi, k)


def default_workers() -> int:
    """Processes for slices: the cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _context() -> BaseContext:
    """Fork where there is one: the workers inherit K and M without a copy through a pipe, and
    a user's script is not imported again in each worker (as "spawn" does, running its
    top-level code unless guarded by ``if __name__ == "__main__"``)."""
    return get_context("fork" if "fork" in get_all_start_methods() else "spawn")


def _run_slices(
    K: sparse.spmatrix,
    M: sparse.spmatrix,
    tasks: list[tuple[float, float, float, int]],
    workers: int | None,
) -> list[Slice]:
    """:func:`solve_slice` for each ``(shift, lo, hi, k)``, in worker processes when it pays.

    A process that may not start children (a daemonic sweep worker) solves them in turn.
    """
    n_workers = min(default_workers() if workers is None else workers, len(tasks))
    if n_workers > 1 and K.shape[0] >= PARALLEL_MIN_DOFS:
        try:
            with ProcessPoolExecutor(
                n_workers, mp_context=_context(), initializer=_init_worker, initargs=(K, M)
            ) as pool:
                return list(pool.map(_worker_slice, *zip(*tasks, strict=True)))
        except (AssertionError, OSError, BrokenProcessPool) as exc:
            # a daemonic process may not start children; a worker that died (memory) is retried
            # here, where an error is reported as such
            log.warning("spectrum slices in this process (worker processes failed: %s)", exc)
    return [solve_slice(K, M, *task) for task in tasks]


def _windows(
    lower: float, upper: float, count: int, per_slice: int, p: float
) -> NDArray[np.float64]:
    """Edges of windows from ``lower`` to ``upper`` holding about ``per_slice`` eigenvalues
    each, for a count growing as ``f^p`` (equal steps of ``f^p``)."""
    m = max(1, round(count / per_slice))
    g = np.linspace(max(lower, 0.0) ** (p / 2), upper ** (p / 2), m + 1)
    edges = g ** (2 / p)
    edges[0] = lower
    return edges


def _cut(a: Slice, b: Slice) -> float:
    """A point between shifts ``a`` and ``b`` where both are complete, in the widest gap
    between ``a``'s eigenvalues there, so that a mode near the cut is taken exactly once."""
    lo = max(b.shift - b.reach, a.shift)
    hi = min(a.shift + a.reach, b.shift)
    if not lo < hi:
        msg = f"spectrum slices about {a.shift:.6g} and {b.shift:.6g} (rad/s)^2 do not overlap"
        raise EigenError(msg)
    inside = a.lam[(a.lam > lo) & (a.lam < hi)]
    points = np.concatenate([[lo], inside, [hi]])
    i = int(np.argmax(np.diff(points)))
    return 0.5 * (points[i] + points[i + 1])


def _hz(lam: float) -> float:
    return math.sqrt(max(lam, 0.0)) / (2 * math.pi)


def _growth(f_a: float, n_a: int, f_b: float, n_b: int) -> float:
    """Exponent p of N ~ f^p through two counts, clipped to [0.5, 3] (:data:`GROWTH` when the
    two do not determine it)."""
    if not (f_a > 0 and f_b > 0 and n_a > 0 and n_b > 0) or abs(math.log(f_b / f_a)) < 1e-6:
        return GROWTH
    return float(np.clip(math.log(n_b / n_a) / math.log(f_b / f_a), 0.5, 3.0))


def _assemble(
    slices: list[Slice], upper: float, count_upper: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The eigenpairs in ``[FLOOR, upper)`` from ordered, overlapping slices, checked against
    the Sturm counts at every shift and at ``upper``."""
    cuts = [FLOOR, *(_cut(a, b) for a, b in pairwise(slices)), upper]
    lam_parts, phi_parts = [], []
    for s, lo, hi in zip(slices, cuts[:-1], cuts[1:], strict=True):
        if s.shift + s.reach <= hi and s.lam.size < s.phi.shape[0] - 1:
            msg = f"the slice about {_hz(s.shift):.4g} Hz stops short of {_hz(hi):.4g} Hz"
            raise EigenError(msg)
        take = (s.lam >= lo) & (s.lam < hi)
        lam_parts.append(s.lam[take])
        phi_parts.append(s.phi[:, take])
    lam = np.concatenate(lam_parts)
    points = [(FLOOR, 0)] + [(s.shift, s.below) for s in slices] + [(upper, count_upper)]
    for (a, na), (b, nb) in pairwise(points):
        found = int(np.count_nonzero((lam >= a) & (lam < b)))
        if found != nb - na:
            msg = (
                f"spectrum slicing found {found} eigenvalue(s) in {_hz(a):.4g}-{_hz(b):.4g} Hz "
                f"where the Sturm count says {nb - na} (a missed or repeated mode)"
            )
            raise EigenError(msg)
    return lam, fix_signs(np.hstack(phi_parts))


def eigenpairs_below(
    K: sparse.spmatrix,
    M: sparse.spmatrix,
    upper: float,
    *,
    per_slice: int = PER_SLICE,
    workers: int | None = None,
    count: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every eigenpair of ``K phi = lam M phi`` with ``FLOOR <= lam < upper``, checked complete.

    Args:
        K, M: symmetric stiffness and mass (M positive definite, K positive semi-definite).
        upper: the bound, (rad/s)^2.
        per_slice: eigenvalues per shift aimed at.
        workers: processes for the slices; default the cores available (models below
            :data:`PARALLEL_MIN_DOFS` DOFs always solve in this process). Never changes the
            result.
        count: the Sturm count at ``upper`` when the caller has it (saves a factorisation).

    Returns:
        ``lam`` ascending (rad/s)^2 and ``phi`` (n, len(lam)) M-normalised, signs fixed.

    Raises:
        EigenError: a singular shift, eigsh not converging, or a count that does not match.
    """
    K, M = sparse.csc_matrix(K), sparse.csc_matrix(M)
    if count is None:
        count = sturm_count(K, M, upper)
    return _slices_below(K, M, upper, count, None, per_slice, workers)


def _slices_below(
    K: sparse.csc_matrix,
    M: sparse.csc_matrix,
    upper: float,
    count: int,
    first: Slice | None,
    per_slice: int,
    workers: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`eigenpairs_below` given the Sturm count at ``upper``, and optionally a slice
    about ``FLOOR`` already solved (its lower part is kept, the windows start above it)."""
    t0 = time.perf_counter()
    if count == 0:
        return np.zeros(0), np.zeros((K.shape[0], 0))
    lower, done, p = FLOOR, 0, GROWTH
    if first is not None:
        lower = first.shift + 0.9 * first.reach
        done = int(np.count_nonzero(first.lam < lower))
        p = _growth(_hz(lower), done, _hz(upper), count)
    edges = _windows(lower, upper, count - done, per_slice, p)
    per = (count - done) / (edges.size - 1)
    # generous k: a few eigenvalues too many cost a few solves each, too few a second run
    tasks = [(0.5 * (lo + hi), lo, hi, math.ceil(1.3 * per) + 10) for lo, hi in pairwise(edges)]
    slices = _run_slices(K, M, tasks, workers)
    if first is not None:
        slices.insert(0, first)
    lam, phi = _assemble(slices, upper, count)
    log.info(
        "spectrum slicing: %d eigenvalues below %.4g Hz in %d slice(s), %.2f s",
        lam.size, _hz(upper), len(slices), time.perf_counter() - t0,
    )  # fmt: skip
    return lam, phi


def lowest_eigenpairs(
    K: sparse.spmatrix,
    M: sparse.spmatrix,
    n_modes: int,
    *,
    per_slice: int = PER_SLICE,
    workers: int | None = None,
    single: int = SINGLE_MAX,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``n_modes`` lowest eigenpairs (ascending, M-normalised, signs fixed), checked
    complete by a Sturm count.

    Up to ``single`` modes (:data:`SINGLE_MAX`), one slice from just below zero; otherwise a
    first slice's eigenvalues estimate a bound holding ``n_modes`` (N ~ f^p, p fitted), Sturm
    counts refine it, and slices above the first one (:func:`eigenpairs_below`) solve up to it.
    """
    K, M = sparse.csc_matrix(K), sparse.csc_matrix(M)
    n = K.shape[0]
    if not 1 <= n_modes < n:
        msg = f"n_modes = {n_modes}, must be in [1, {n - 1}] for a model with {n} DOFs"
        raise EigenError(msg)
    k = min(n - 1, n_modes + 3 if n_modes <= single else per_slice)
    first = solve_slice(K, M, FLOOR, FLOOR, FLOOR, k)
    if first.below != 0:
        msg = f"{first.below} eigenvalue(s) below {FLOOR:.3g} (rad/s)^2: K is not semi-definite"
        raise EigenError(msg)
    if k >= n_modes + 1:
        # all found eigenvalues are the lowest, unless one was missed: count below a cut in the
        # widest gap after mode n_modes
        lam = first.lam
        top = lam[n_modes - 1 :]
        if top.size == 1:
            return lam[:n_modes], fix_signs(first.phi[:, :n_modes])
        i = int(np.argmax(np.diff(top)))
        cut = 0.5 * (top[i] + top[i + 1])
        taken = n_modes + i
        count = sturm_count(K, M, cut)
        if count != taken:
            msg = (
                f"eigsh found {taken} eigenvalue(s) below {_hz(cut):.4g} Hz where the Sturm "
                f"count says {count} (a missed mode)"
            )
            raise EigenError(msg)
        return lam[:n_modes], fix_signs(first.phi[:, :n_modes])
    # a bound holding n_modes to within ~20 %: extrapolate N ~ f^p through the last two known
    # counts (first from the first slice), each try checked by a Sturm count (a factorisation)
    f = np.sqrt(np.maximum(first.lam, 0.0)) / (2 * math.pi)
    half = max(1, k // 2)
    f_a, n_a, f_b, n_b = float(f[half - 1]), half, float(f[k - 1]), k
    target = 1.05 * n_modes + 2
    for _ in range(8):
        f_up = f_b * (target / n_b) ** (1 / _growth(f_a, n_a, f_b, n_b))
        count = sturm_count(K, M, (2 * math.pi * f_up) ** 2)
        if n_modes <= count <= 1.2 * n_modes + 10:
            break
        f_a, n_a, f_b, n_b = f_b, n_b, f_up, count
    else:
        if count < n_modes:
            msg = f"no bound holding {n_modes} eigenvalues found ({count} below {f_up:.4g} Hz)"
            raise EigenError(msg)
    upper = (2 * math.pi * f_up) ** 2
    if not first.reach > 0:
        msg = "the first spectrum slice found no spread of eigenvalues"
        raise EigenError(msg)
    lam, phi = _slices_below(K, M, upper, count, first, per_slice, workers)
    return lam[:n_modes], np.ascontiguousarray(phi[:, :n_modes])
