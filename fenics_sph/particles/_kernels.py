r"""Numba kernels of the SPH subsystem: pure functions of arrays and scalars.

Conventions shared by every kernel (theory.md sections 1-4):

* positions ``x`` and velocities ``v`` are ``(n, dim)`` float64 arrays, ``dim`` in 1, 2, 3;
  the first ``n_owned`` rows are owned particles, the rows after them ghosts (symmetry
  mirrors now, MPI halo copies later). Kernels write only rows ``< n_owned``;
* a neighbour list is CSR-like: the neighbours of query ``i`` are
  ``idx[offsets[i]:offsets[i + 1]]`` (indices into the source arrays), self included;
* the pair smoothing length is ``h_ij = (h_i + h_j)/2`` (``hrule = 0``) or
  ``max(h_i, h_j)`` (``hrule = 1``); both kernels have support radius ``2 h``;
* ``grad_i W_ij = dW/dr(r_ij, h_ij) (x_i - x_j)/r_ij``;
* stresses are Voigt ``(n, 6)`` (xx, yy, zz, xy, yz, zx), Cauchy, tension positive;
* kernel kinds: 0 = cubic B-spline, 1 = Wendland C2.

Loops over particles use ``prange`` only where each iteration writes its own row (gathers).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

CUBIC = 0
WENDLAND = 1



# ---------------------------------------------------------------------------------------
# smoothing kernels
# ---------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _va(a, b):
    """Voigt index (xx, yy, zz, xy, yz, zx) of the tensor component (a, b)."""
    if a == b:
        return a
    if a + b == 1:
        return 3
    if a + b == 3:
        return 4
    return 5


@njit(cache=True, inline="always")
def kernel_w(kind, dim, r, h):
    """Kernel value ``W(r, h)``, 1/m^dim (support radius 2h for both kinds)."""
    q = r / h
    if kind == 0:  # CUBIC (kinds are literals: no globals in kernels)
        if dim == 1:
            s = 2.0 / 3.0 / h
        elif dim == 2:
            s = 10.0 / (7.0 * np.pi * h * h)
        else:
            s = 1.0 / (np.pi * h * h * h)
        if q < 1.0:
            return s * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        if q < 2.0:
            t = 2.0 - q
            return s * 0.25 * t * t * t
        return 0.0
    # Wendland C2 (1D: the C2 polynomial of Wendland's psi_{1,1}; 2D/3D: psi_{3,1})
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    if dim == 1:
        return 5.0 / (8.0 * h) * t * t * t * (1.5 * q + 1.0)
    if dim == 2:
        return 7.0 / (4.0 * np.pi * h * h) * t * t * t * t * (2.0 * q + 1.0)
    return 21.0 / (16.0 * np.pi * h * h * h) * t * t * t * t * (2.0 * q + 1.0)


@njit(cache=True, inline="always")
def kernel_dw(kind, dim, r, h):
    """Radial derivative ``dW/dr (r, h)``, 1/m^(dim+1)."""
    q = r / h
    if kind == 0:  # CUBIC (kinds are literals: no globals in kernels)
        if dim == 1:
            s = 2.0 / 3.0 / (h * h)
        elif dim == 2:
            s = 10.0 / (7.0 * np.pi * h * h * h)
        else:
            s = 1.0 / (np.pi * h * h * h * h)
        if q < 1.0:
            return s * (-3.0 * q + 2.25 * q * q)
        if q < 2.0:
            t = 2.0 - q
            return -s * 0.75 * t * t
        return 0.0
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    if dim == 1:
        return -5.0 / (8.0 * h * h) * 3.0 * q * t * t
    if dim == 2:
        return -7.0 / (4.0 * np.pi * h * h * h) * 5.0 * q * t * t * t
    return -21.0 / (16.0 * np.pi * h * h * h * h) * 5.0 * q * t * t * t


@njit(cache=True, inline="always")
def kernel_fw(kind, dim, r, ih):
    """``(dW/dr)/r`` for ``r > 0`` given the inverse smoothing length ``ih = 1/h``
    (1/m^(dim+2)); the form the pair loops use, with one division fewer."""
    q = r * ih
    ih2 = ih * ih
    if kind == 0:  # CUBIC (kinds are literals: no globals in kernels)
        if dim == 1:
            s = 2.0 / 3.0 * ih2 * ih
        elif dim == 2:
            s = 10.0 / (7.0 * np.pi) * ih2 * ih2
        else:
            s = 1.0 / np.pi * ih2 * ih2 * ih
        if q < 1.0:
            return s * (-3.0 + 2.25 * q)
        if q < 2.0:
            t = 2.0 - q
            return -s * 0.75 * t * t / q
        return 0.0
    if q >= 2.0:
        return 0.0
    t = 1.0 - 0.5 * q
    if dim == 1:
        return -5.0 / 8.0 * ih2 * ih * 3.0 * t * t
    if dim == 2:
        return -7.0 / (4.0 * np.pi) * ih2 * ih2 * 5.0 * t * t * t
    return -21.0 / (16.0 * np.pi) * ih2 * ih2 * ih * 5.0 * t * t * t


@njit(cache=True, inline="always")
def pair_h(hrule, hi, hj):
    """The pair smoothing length: mean (``hrule = 0``) or max (``hrule = 1``)."""
    if hrule == 0:
        return 0.5 * (hi + hj)
    return max(hi, hj)


@njit(cache=True, parallel=True)
def kernel_values(kind, dim, r, h, out):
    """``W`` of every entry of the arrays ``r``, ``h`` (same shape, flattened) into ``out``."""
    for i in prange(r.shape[0]):
        out[i] = kernel_w(kind, dim, r[i], h[i])


@njit(cache=True, parallel=True)
def kernel_derivatives(kind, dim, r, h, out):
    """``dW/dr`` of every entry into ``out``."""
    for i in prange(r.shape[0]):
        out[i] = kernel_dw(kind, dim, r[i], h[i])


# ---------------------------------------------------------------------------------------
# neighbour search: cell linked list
# ---------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _cell_coord(xd, lo, cell, nc):
    """Integer cell coordinate of the coordinate ``xd`` (clamped to ``[0, nc)``)."""
    k = int(np.floor((xd - lo) / cell))
    if k < 0:
        return 0
    if k > nc - 1:
        return nc - 1
    return k


@njit(cache=True, inline="always")
def _cell_of(x, dim, lo, cell, ncell):
    """The three integer cell coordinates of the point ``x`` (clamped to the grid)."""
    c0 = _cell_coord(x[0], lo[0], cell, ncell[0])
    c1 = _cell_coord(x[1], lo[1], cell, ncell[1]) if dim > 1 else 0
    c2 = _cell_coord(x[2], lo[2], cell, ncell[2]) if dim > 2 else 0
    return c0, c1, c2


@njit(cache=True)
def bin_sources(xs, dim, lo, cell, ncell):
    """Counting sort of the source points into cells.

    Returns ``order`` (source indices sorted by cell) and ``start`` (``ncells + 1``), so
    the sources of cell ``k`` are ``order[start[k]:start[k + 1]]``.
    """
    n = xs.shape[0]
    nc = ncell[0] * ncell[1] * ncell[2]
    cid = np.empty(n, dtype=np.int64)
    count = np.zeros(nc + 1, dtype=np.int64)
    for i in range(n):
        c0, c1, c2 = _cell_of(xs[i], dim, lo, cell, ncell)
        k = (c2 * ncell[1] + c1) * ncell[0] + c0
        cid[i] = k
        count[k + 1] += 1
    for k in range(nc):
        count[k + 1] += count[k]
    start = count.copy()
    fill = count[:nc].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        k = cid[i]
        order[fill[k]] = i
        fill[k] += 1
    return order, start


@njit(cache=True)
def cell_order(x, cell):
    """A permutation of the rows of ``x`` (n, dim) that sorts them by cubic cells of side
    ``cell`` (m; about the kernel support 2h): cell rows in x fastest, then y, then z, the
    original order kept inside a cell. Rows reordered by it put a particle's neighbours
    within a few cell rows of it, which the pair loops read from cache; on a shuffled
    2D dam break the pair loops ran 1.5-1.65x slower than in this order (docs/sph.md).

    The particle body does not reorder itself (its row order is owned by the MPI layer);
    its pair loops get cell order from :func:`half_neighbours_sorted`'s position map
    instead. Whoever owns the order applies ``order`` to every per-particle array at once.
    Returns ``order`` (n,) int64.
    """
    n = x.shape[0]
    dim = x.shape[1]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    lo = np.zeros(3)
    hi = np.zeros(3)
    for d in range(dim):
        lo[d] = x[0, d]
        hi[d] = x[0, d]
    for i in range(n):
        for d in range(dim):
            lo[d] = min(lo[d], x[i, d])
            hi[d] = max(hi[d], x[i, d])
    c = cell
    while True:                          # at most 4 n + 64 cells (sparse sets)
        total = 1.0
        for d in range(dim):
            total *= np.floor((hi[d] - lo[d]) / c) + 1.0
        if total <= 4 * n + 64:
            break
        c *= 1.5
    ncell = np.ones(3, dtype=np.int64)
    for d in range(dim):
        ncell[d] = int(np.floor((hi[d] - lo[d]) / c)) + 1
    order, _ = bin_sources(x, dim, lo, c, ncell)
    return order


@njit(cache=True, parallel=True)
def _search_pass(xq, hq, xs, hs, dim, hrule, radius, lo, cell, ncell, order, start,
                 offsets, idx, fill, reach):
    """Count (``fill = False``) or write (``fill = True``) the neighbours of every query."""
    nq = xq.shape[0]
    for i in prange(nq):
        lo0, hi0, lo1, hi1, lo2, hi2 = _block(xq[i], dim, lo, cell, ncell, reach)
        cnt = 0
        hi = hq[i]
        pos = offsets[i] if fill else 0
        for c2 in range(lo2, hi2 + 1):
            for c1 in range(lo1, hi1 + 1):
                for c0 in range(lo0, hi0 + 1):
                    k = (c2 * ncell[1] + c1) * ncell[0] + c0
                    for s in range(start[k], start[k + 1]):
                        j = order[s]
                        dx = xq[i, 0] - xs[j, 0]
                        r2 = dx * dx
                        if dim > 1:
                            dx = xq[i, 1] - xs[j, 1]
                            r2 += dx * dx
                        if dim > 2:
                            dx = xq[i, 2] - xs[j, 2]
                            r2 += dx * dx
                        rad = radius * pair_h(hrule, hi, hs[j])
                        if r2 < rad * rad:
                            if fill:
                                idx[pos] = j
                                pos += 1
                            else:
                                cnt += 1
        if not fill:
            offsets[i + 1] = cnt


@njit(cache=True, inline="always")
def _block(xqi, dim, lo, cell, ncell, reach):
    """The cell-index ranges of the (2 reach + 1)^dim block around the point ``xqi``
    (unused dimensions have one cell)."""
    q0, q1, q2 = _cell_of(xqi, dim, lo, cell, ncell)
    return (max(q0 - reach, 0), min(q0 + reach, ncell[0] - 1), max(q1 - reach, 0),
            min(q1 + reach, ncell[1] - 1), max(q2 - reach, 0), min(q2 + reach, ncell[2] - 1))


@njit(cache=True, parallel=True)
def _candidate_counts(xq, dim, lo, cell, ncell, start, cap, reach):
    """Upper bound of the neighbours of every query: the sources in its cell block."""
    for i in prange(xq.shape[0]):
        lo0, hi0, lo1, hi1, lo2, hi2 = _block(xq[i], dim, lo, cell, ncell, reach)
        cnt = 0
        for c2 in range(lo2, hi2 + 1):
            for c1 in range(lo1, hi1 + 1):
                k0 = (c2 * ncell[1] + c1) * ncell[0]
                cnt += start[k0 + hi0 + 1] - start[k0 + lo0]
        cap[i + 1] = cnt


@njit(cache=True, parallel=True)
def _search_buffered(xq, hq, xs_sorted, hs_sorted, order, dim, hrule, radius, lo, cell,
                     ncell, start, capoff, buf, counts, reach):
    """One distance pass: the neighbours of query ``i`` into ``buf[capoff[i]:]``.

    The sources are read in cell order (``xs_sorted = xs[order]``), so the inner loop runs
    over contiguous memory; a row of cells in x is one contiguous range.
    """
    for i in prange(xq.shape[0]):
        lo0, hi0, lo1, hi1, lo2, hi2 = _block(xq[i], dim, lo, cell, ncell, reach)
        hi = hq[i]
        x0 = xq[i, 0]
        x1 = xq[i, 1] if dim > 1 else 0.0
        x2 = xq[i, 2] if dim > 2 else 0.0
        pos = capoff[i]
        for c2 in range(lo2, hi2 + 1):
            for c1 in range(lo1, hi1 + 1):
                k0 = (c2 * ncell[1] + c1) * ncell[0]
                for s in range(start[k0 + lo0], start[k0 + hi0 + 1]):
                    dx = x0 - xs_sorted[s, 0]
                    r2 = dx * dx
                    if dim > 1:
                        dx = x1 - xs_sorted[s, 1]
                        r2 += dx * dx
                    if dim > 2:
                        dx = x2 - xs_sorted[s, 2]
                        r2 += dx * dx
                    rad = radius * pair_h(hrule, hi, hs_sorted[s])
                    if r2 < rad * rad:
                        buf[pos] = order[s]
                        pos += 1
        counts[i] = pos - capoff[i]


@njit(cache=True, parallel=True)
def _compact(capoff, buf, offsets, idx):
    for i in prange(offsets.shape[0] - 1):
        a = offsets[i]
        b = capoff[i]
        for k in range(offsets[i + 1] - a):
            idx[a + k] = buf[b + k]


@njit(cache=True)
def _sort_rows(offsets, idx):
    """Sort every row of a CSR list (deterministic order, independent of the cell layout)."""
    for i in range(offsets.shape[0] - 1):
        row = idx[offsets[i]:offsets[i + 1]]
        row.sort()


@njit(cache=True)
def neighbour_search(xq, hq, xs, hs, dim, hrule, radius, max_cells_factor, sort_rows,
                     reach=2):
    """All source points ``j`` with ``|xq_i - xs_j| < radius * h_ij``, for every query ``i``.

    Cell linked list with cubic cells of side ``radius * max(h) / reach`` (enlarged if the
    grid would have more than ``max_cells_factor * n_sources + 64`` cells); a query scans
    the ``(2 reach + 1)^dim`` cells around its own. ``reach = 2`` (the default) scans
    ``(5/6)^dim`` of the volume that ``reach = 1`` (3^dim cells of side ``radius max h``)
    does: 30% fewer distance tests in 2D, 42% in 3D. O(N) work; the per-query passes run
    in parallel.

    Returns:
        offsets (nq + 1,) int64 and idx (nnz,) int32: the CSR neighbour list (each row
        sorted when ``sort_rows``; otherwise in cell order, still deterministic).
    """
    nq = xq.shape[0]
    ns = xs.shape[0]
    offsets = np.zeros(nq + 1, dtype=np.int64)
    if nq == 0 or ns == 0:
        return offsets, np.zeros(0, dtype=np.int32)
    hmax = 0.0
    for i in range(nq):
        hmax = max(hmax, hq[i])
    for j in range(ns):
        hmax = max(hmax, hs[j])
    lo, cell, ncell = _grid(xs, hmax, dim, radius, max_cells_factor, reach)
    order, start = bin_sources(xs, dim, lo, cell, ncell)
    # one distance pass into a buffer bounded by the candidate counts, unless that buffer
    # would be large (dense 3D sets): then count and fill in two distance passes
    cap = np.zeros(nq + 1, dtype=np.int64)
    _candidate_counts(xq, dim, lo, cell, ncell, start, cap, reach)
    for i in range(nq):
        cap[i + 1] += cap[i]
    if cap[nq] <= 64 * 1024 * 1024:
        xs_sorted = np.empty((ns, dim))
        hs_sorted = np.empty(ns)
        for s in range(ns):
            j = order[s]
            for d in range(dim):
                xs_sorted[s, d] = xs[j, d]
            hs_sorted[s] = hs[j]
        buf = np.empty(cap[nq], dtype=np.int32)
        counts = np.empty(nq, dtype=np.int64)
        _search_buffered(xq, hq, xs_sorted, hs_sorted, order, dim, hrule, radius, lo, cell,
                         ncell, start, cap, buf, counts, reach)
        for i in range(nq):
            offsets[i + 1] = offsets[i] + counts[i]
        idx = np.empty(offsets[nq], dtype=np.int32)
        _compact(cap, buf, offsets, idx)
        if sort_rows:
            _sort_rows(offsets, idx)
        return offsets, idx
    dummy = np.zeros(0, dtype=np.int32)
    _search_pass(xq, hq, xs, hs, dim, hrule, radius, lo, cell, ncell, order, start,
                 offsets, dummy, False, reach)
    for i in range(nq):
        offsets[i + 1] += offsets[i]
    idx = np.empty(offsets[nq], dtype=np.int32)
    _search_pass(xq, hq, xs, hs, dim, hrule, radius, lo, cell, ncell, order, start,
                 offsets, idx, True, reach)
    if sort_rows:
        _sort_rows(offsets, idx)
    return offsets, idx


@njit(cache=True)
def _grid(xs, hmax, dim, radius, max_cells_factor, reach):
    """The cell grid of :func:`neighbour_search` over the points ``xs``: ``(lo, cell,
    ncell)``."""
    ns = xs.shape[0]
    lo = np.zeros(3)
    hi = np.zeros(3)
    for d in range(dim):
        lo[d] = xs[0, d]
        hi[d] = xs[0, d]
    for j in range(ns):
        for d in range(dim):
            lo[d] = min(lo[d], xs[j, d])
            hi[d] = max(hi[d], xs[j, d])
    cell = radius * hmax / reach
    limit = max_cells_factor * ns + 64
    while True:
        total = 1.0
        for d in range(dim):
            total *= np.floor((hi[d] - lo[d]) / cell) + 1.0
        if total <= limit:
            break
        cell *= 1.5
    ncell = np.ones(3, dtype=np.int64)
    for d in range(dim):
        ncell[d] = int(np.floor((hi[d] - lo[d]) / cell)) + 1
    return lo, cell, ncell


@njit(cache=True, parallel=True)
def _half_sorted_pass(xs, hs, n_owned, dim, hrule, radius, inner, lo, cell, ncell, start_o,
                      start_e, reach, capoff, buf, counts, nfront, count_only):
    """The forward pairs of every owned position ``p`` (see :func:`half_neighbours_sorted`):
    the later positions of its own cell and the block cells after it (owned sources), then
    every extra source of its block. ``count_only``: the candidate counts into
    ``counts`` (an upper bound); else the neighbours within ``inner h_pq`` into
    ``buf[capoff[p]:]`` from the front (``nfront[p]`` of them) and those between ``inner``
    and ``radius`` (the skin band) from the back of the row's capacity."""
    nx = ncell[0]
    ny = ncell[1]
    for p in prange(n_owned):
        q0, q1, q2 = _cell_of(xs[p], dim, lo, cell, ncell)
        lo0, hi0 = max(q0 - reach, 0), min(q0 + reach, nx - 1)
        lo1, hi1 = max(q1 - reach, 0), min(q1 + reach, ny - 1)
        lo2, hi2 = max(q2 - reach, 0), min(q2 + reach, ncell[2] - 1)
        hp = hs[p]
        x0 = xs[p, 0]
        x1 = xs[p, 1] if dim > 1 else 0.0
        x2 = xs[p, 2] if dim > 2 else 0.0
        pos = capoff[p] if not count_only else 0
        back = capoff[p + 1] - 1 if not count_only else 0
        cnt = 0
        for part in range(2):
            st = start_o if part == 0 else start_e
            for c2 in range(q2 if part == 0 else lo2, hi2 + 1):
                for c1 in range(lo1, hi1 + 1):
                    if part == 0 and c2 == q2 and c1 < q1:
                        continue
                    k0 = (c2 * ny + c1) * nx
                    a = st[k0 + lo0]
                    b = st[k0 + hi0 + 1]
                    if part == 0 and c2 == q2 and c1 == q1:
                        a = p + 1               # the rest of its cell, the cells after
                    if count_only:
                        cnt += max(b - a, 0)
                        continue
                    for s in range(a, b):
                        dx = x0 - xs[s, 0]
                        r2 = dx * dx
                        if dim > 1:
                            dx = x1 - xs[s, 1]
                            r2 += dx * dx
                        if dim > 2:
                            dx = x2 - xs[s, 2]
                            r2 += dx * dx
                        hh = pair_h(hrule, hp, hs[s])
                        rad = radius * hh
                        rin = inner * hh
                        # branch-free: write at both ends, advance the one that got a
                        # hit. Both slots are free (the front and the back hold fewer
                        # entries than the candidates seen so far; when they are the
                        # same slot both writes are s)
                        near = r2 < rin * rin
                        band = (r2 < rad * rad) & (not near)
                        buf[pos] = s
                        buf[back] = s
                        pos += 1 if near else 0
                        back -= 1 if band else 0
        if count_only:
            counts[p] = cnt
        else:
            nfront[p] = pos - capoff[p]
            counts[p] = nfront[p] + capoff[p + 1] - 1 - back


@njit(cache=True, parallel=True)
def _gather_rows(x, h, order, xs, hs):
    """``xs = x[order]``, ``hs = h[order]``."""
    for s in prange(order.shape[0]):
        r = order[s]
        for d in range(x.shape[1]):
            xs[s, d] = x[r, d]
        hs[s] = h[r]


@njit(cache=True)
def half_neighbours_sorted(x, h, n_owned, dim, hrule, radius, max_cells_factor, reach=2,
                           inner=0.0):
    """The half neighbour list of the pair-once loops, built in cell order.

    The rows ``[0, n_owned)`` of ``x`` (n, dim), ``h`` (n,) are the owned particles (the
    queries), the rows after them extra sources (halo copies, mirror ghosts). Both groups
    are sorted by the cells of :func:`neighbour_search`'s grid: ``order`` (n,) maps a
    *position* to its row, owned rows to the positions ``[0, n_owned)``, the extra rows to
    ``[n_owned, n)``. The list is in positions: row ``p`` holds every position ``q > p``
    with ``|x_p - x_q| < radius h_pq`` (each pair of owned particles once, every extra
    source of an owned one), found by scanning only the forward half of the cell block
    (the rest of its own cell and the cells after it), so half the distance tests of the
    full search and no second pass. A pair loop that reads its rows through ``order``
    works in cell order (neighbours close in memory) without moving the rows. With
    ``inner`` (< radius; the support 2 of a Verlet list with a skin) each row lists the
    positions within ``inner h_pq`` first and those of the skin band after them, each part
    ascending: a pair loop's cutoff test then mostly passes, then mostly fails, instead of
    failing at random (a mispredicted branch per skin-band entry).

    Returns:
        order (n,) int64, offsets (n_owned + 1,) int64, idx int32 (positions; each row
        ascending, or its two parts ascending with ``inner``).
    """
    n = x.shape[0]
    ne = n - n_owned
    offsets = np.zeros(n_owned + 1, dtype=np.int64)
    if n_owned == 0:
        return np.arange(n), offsets, np.zeros(0, dtype=np.int32)
    hmax = 0.0
    for i in range(n):
        hmax = max(hmax, h[i])
    lo, cell, ncell = _grid(x, hmax, dim, radius, max_cells_factor, reach)
    order_o, start_o = bin_sources(x[:n_owned], dim, lo, cell, ncell)
    order_e, start_e = bin_sources(x[n_owned:], dim, lo, cell, ncell)
    order = np.empty(n, dtype=np.int64)
    order[:n_owned] = order_o
    for s in range(ne):
        order[n_owned + s] = n_owned + order_e[s]
    for k in range(start_e.shape[0]):
        start_e[k] += n_owned
    xs = np.empty((n, dim))
    hs = np.empty(n)
    _gather_rows(x, h, order, xs, hs)
    cap = np.zeros(n_owned + 1, dtype=np.int64)
    counts = np.empty(n_owned, dtype=np.int64)
    nfront = np.empty(n_owned, dtype=np.int64)
    dummy = np.zeros(0, dtype=np.int32)
    _half_sorted_pass(xs, hs, n_owned, dim, hrule, radius, inner, lo, cell, ncell, start_o,
                      start_e, reach, cap, dummy, counts, nfront, True)
    for p in range(n_owned):
        cap[p + 1] = cap[p] + counts[p]
    buf = np.empty(cap[n_owned], dtype=np.int32)
    _half_sorted_pass(xs, hs, n_owned, dim, hrule, radius, inner, lo, cell, ncell, start_o,
                      start_e, reach, cap, buf, counts, nfront, False)
    for p in range(n_owned):
        offsets[p + 1] = offsets[p] + counts[p]
    idx = np.empty(offsets[n_owned], dtype=np.int32)
    _compact_split(cap, buf, nfront, offsets, idx)
    return order, offsets, idx


@njit(cache=True, parallel=True)
def _compact_split(capoff, buf, nfront, offsets, idx):
    """Rows of :func:`_half_sorted_pass` into CSR: the front part, then the skin band
    (written backwards from the end of the capacity; copied back in ascending order)."""
    for p in prange(offsets.shape[0] - 1):
        a = offsets[p]
        b = capoff[p]
        nf = nfront[p]
        for k in range(nf):
            idx[a + k] = buf[b + k]
        nb = offsets[p + 1] - a - nf
        e = capoff[p + 1] - 1
        for k in range(nb):
            idx[a + nf + k] = buf[e - nb + 1 + k]


# ---------------------------------------------------------------------------------------
# physics: one kernel per equation
# ---------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def summation_density(x, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, shepard, out):
    r"""Summation density :math:`\rho_i = \sum_j m_j W_{ij}` (thesis Eq. 2.113).

    With ``shepard`` the sum is divided by the Shepard sum :math:`\sum_j V_j W_{ij}`,
    :math:`V_j = m_j/\rho_j` with the old densities (Eq. 2.103).
    """
    for i in prange(n_owned):
        s = 0.0
        sh = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            w = kernel_w(kind, dim, np.sqrt(r2), pair_h(hrule, h[i], h[j]))
            s += m[j] * w
            sh += m[j] / rho[j] * w
        if shepard and sh > 0.0:
            s /= sh
        out[i] = s


@njit(cache=True, parallel=True)
def shepard_sum(x, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, out):
    r"""Zeroth moment :math:`\sum_j V_j W_{ij}` of every owned particle (1 inside a body)."""
    for i in prange(n_owned):
        s = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            s += m[j] / rho[j] * kernel_w(kind, dim, np.sqrt(r2), pair_h(hrule, h[i], h[j]))
        out[i] = s


@njit(cache=True, parallel=True)
def correction_matrices(x, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, out):
    r"""Gradient correction :math:`C_i = M_i^{-1}` (thesis ch. 2.5, Eq. 2.105-2.108).

    .. math:: M_i^{ab} = \sum_j V_j\, \partial_a W_{ij}\, (x_j - x_i)_b

    so that :math:`\sum_j V_j (f_j - f_i)\, C_i \nabla_i W_{ij}` is exact for linear ``f``.
    ``out`` is ``(n, 3, 3)``; unused dimensions hold the identity. Where ``M`` is singular
    (an isolated particle) the identity is used.
    """
    for i in prange(n_owned):
        M = np.zeros((3, 3))
        for d in range(3):
            M[d, d] = 1.0 if d >= dim else 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            f = kernel_dw(kind, dim, r, pair_h(hrule, h[i], h[j])) / r * m[j] / rho[j]
            for a in range(dim):
                ga = f * (x[i, a] - x[j, a])
                for b in range(dim):
                    M[a, b] += ga * (x[j, b] - x[i, b])
        det = np.linalg.det(M)
        if abs(det) > 1e-8:
            out[i] = np.linalg.inv(M)
        else:
            out[i] = np.eye(3)


@njit(cache=True, parallel=True)
def strain_rate_general(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, corrected,
                        C, L, drho):
    r"""The general (corrected-gradient) form of :func:`strain_rate`.

    .. math:: L_i^{ab} = \sum_j V_j (v_j^a - v_i^a)\, \partial W_{ij}/\partial x_i^b,
              \qquad \dot\rho_i = \sum_j m_j (v_i - v_j)\cdot\nabla_i W_{ij}

    with :math:`V_j = m_j/\rho_j`. With ``corrected`` the gradient in ``L`` is the
    corrected :math:`C_i \nabla_i W_{ij}` (the continuity sum stays plain).

    Args:
        L: (n, 3, 3) output, 1/s (rows < n_owned written; zero-padded beyond ``dim``).
        drho: (n,) output, kg/m^3/s.
    """
    for i in prange(n_owned):
        Li = np.zeros((3, 3))
        dr = 0.0
        g = np.zeros(3)
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            f = kernel_dw(kind, dim, r, pair_h(hrule, h[i], h[j])) / r
            vg = 0.0
            for d in range(dim):
                g[d] = f * (x[i, d] - x[j, d])
                vg += (v[i, d] - v[j, d]) * g[d]
            dr += m[j] * vg
            if corrected:
                gc = np.zeros(3)
                for a in range(dim):
                    acc = 0.0
                    for b in range(dim):
                        acc += C[i, a, b] * g[b]
                    gc[a] = acc
                for d in range(dim):
                    g[d] = gc[d]
            Vj = m[j] / rho[j]
            for a in range(dim):
                dva = v[j, a] - v[i, a]
                for b in range(dim):
                    Li[a, b] += Vj * dva * g[b]
        for a in range(3):
            for b in range(3):
                L[i, a, b] = Li[a, b]
        drho[i] = dr


@njit(cache=True, parallel=True)
def strain_rate(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, corrected, C,
                L, drho):
    r"""Velocity gradient (thesis Eq. 2.152) and the continuity rate (Eq. 2.114).

    .. math:: L_i^{ab} = \sum_j V_j (v_j^a - v_i^a)\, \partial W_{ij}/\partial x_i^b,
              \qquad \dot\rho_i = \sum_j m_j (v_i - v_j)\cdot\nabla_i W_{ij}

    with :math:`V_j = m_j/\rho_j`. With ``corrected`` the gradient in ``L`` is the
    corrected :math:`C_i \nabla_i W_{ij}` (the continuity sum stays plain).

    Args:
        x, v, m, rho, h: as in :func:`momentum`.
        L: (n, 3, 3) output, 1/s (rows < n_owned written; zero-padded beyond ``dim``).
        drho: (n,) output, kg/m^3/s.
    """
    if corrected:
        strain_rate_general(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule,
                            corrected, C, L, drho)
        return
    n = x.shape[0]
    V = np.empty(n)                # particle volumes m/rho of every row
    for j in prange(n):
        V[j] = m[j] / rho[j]
    for i in prange(n_owned):
        xi0 = x[i, 0]
        xi1 = _comp(x, i, 1, dim)
        xi2 = _comp(x, i, 2, dim)
        vi0 = v[i, 0]
        vi1 = _comp(v, i, 1, dim)
        vi2 = _comp(v, i, 2, dim)
        hi = h[i]
        l00 = l01 = l02 = l10 = l11 = l12 = l20 = l21 = l22 = 0.0
        dr = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            dx0 = xi0 - x[j, 0]
            dx1 = xi1 - _comp(x, j, 1, dim)
            dx2 = xi2 - _comp(x, j, 2, dim)
            r2 = dx0 * dx0 + dx1 * dx1 + dx2 * dx2
            hij = pair_h(hrule, hi, h[j])
            if r2 == 0.0 or r2 >= 4.0 * hij * hij:
                continue
            fw = kernel_fw(kind, dim, np.sqrt(r2), 1.0 / hij)
            g0 = fw * dx0
            g1 = fw * dx1
            g2 = fw * dx2
            dv0 = v[j, 0] - vi0
            dv1 = _comp(v, j, 1, dim) - vi1
            dv2 = _comp(v, j, 2, dim) - vi2
            dr -= m[j] * (dv0 * g0 + dv1 * g1 + dv2 * g2)
            Vj = V[j]
            l00 += Vj * dv0 * g0
            l01 += Vj * dv0 * g1
            l02 += Vj * dv0 * g2
            l10 += Vj * dv1 * g0
            l11 += Vj * dv1 * g1
            l12 += Vj * dv1 * g2
            l20 += Vj * dv2 * g0
            l21 += Vj * dv2 * g1
            l22 += Vj * dv2 * g2
        L[i, 0, 0] = l00
        L[i, 0, 1] = l01
        L[i, 0, 2] = l02
        L[i, 1, 0] = l10
        L[i, 1, 1] = l11
        L[i, 1, 2] = l12
        L[i, 2, 0] = l20
        L[i, 2, 1] = l21
        L[i, 2, 2] = l22
        drho[i] = dr


@njit(cache=True, parallel=True)
def split_velocity_gradient(L, n_owned, D, W):
    """``D = (L + L^T)/2`` and ``W = (L - L^T)/2`` for the owned rows (Eq. 2.152)."""
    for i in prange(n_owned):
        for a in range(3):
            for b in range(3):
                D[i, a, b] = 0.5 * (L[i, a, b] + L[i, b, a])
                W[i, a, b] = 0.5 * (L[i, a, b] - L[i, b, a])


@njit(cache=True, parallel=True)
def momentum_general(x, v, m, rho, h, c, stress, offsets, idx, n_owned, dim, kind, hrule,
                     alpha, beta, corrected, C, force, dedt):
    r"""SPH momentum equation with Monaghan's artificial viscosity (thesis Eq. 2.144, 4.10).

    .. math:: f_i = \sum_j m_i m_j \left(\frac{\sigma_i}{\rho_i^2} \tilde\nabla_i W_{ij}
              + \frac{\sigma_j}{\rho_j^2} \tilde\nabla_j W_{ij}
              - \Pi_{ij} \nabla_i W_{ij}\right)

    :math:`\Pi_{ij} = (-\alpha c_{ij}\mu_{ij} + \beta\mu_{ij}^2)/\rho_{ij}` when
    :math:`v_{ij}\cdot x_{ij} < 0`, :math:`\mu_{ij} = h_{ij} v_{ij}\cdot x_{ij}/(r_{ij}^2 +
    0.01 h_{ij}^2)`. Plain: :math:`\tilde\nabla = \nabla_i W_{ij}` for both terms; with
    ``corrected`` :math:`C_i \nabla_i W_{ij}` and :math:`C_j \nabla_i W_{ij}` (Bonet-Lok form:
    pair forces stay equal and opposite, so linear momentum is conserved). ``C`` must hold the
    correction of every row, ghosts included.

    Also returns the artificial-viscosity heating ``dedt`` (W/kg),
    :math:`\tfrac12 \sum_j m_j \Pi_{ij} v_{ij}\cdot\nabla_i W_{ij}`.

    Args:
        force: (n_owned, dim) output, N (internal force; the caller adds gravity).
        dedt: (n_owned,) output, W/kg.
    """
    for i in prange(n_owned):
        fi = np.zeros(3)
        de = 0.0
        Ai = np.zeros((3, 3))
        Aj = np.zeros((3, 3))
        ri2 = 1.0 / (rho[i] * rho[i])
        for a in range(dim):
            for b in range(dim):
                Ai[a, b] = stress[i, _va(a, b)] * ri2
        if corrected:
            Ai = Ai @ C[i]
        g = np.zeros(3)
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            vx = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
                vx += (v[i, d] - v[j, d]) * dx
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            hij = pair_h(hrule, h[i], h[j])
            f = kernel_dw(kind, dim, r, hij) / r
            for d in range(dim):
                g[d] = f * (x[i, d] - x[j, d])
            rj2 = 1.0 / (rho[j] * rho[j])
            for a in range(dim):
                for b in range(dim):
                    Aj[a, b] = stress[j, _va(a, b)] * rj2
            if corrected:
                Aj = Aj @ C[j]
            pi = 0.0
            if vx < 0.0:
                mu = hij * vx / (r2 + 0.01 * hij * hij)
                pi = ((-alpha * 0.5 * (c[i] + c[j]) * mu + beta * mu * mu)
                      / (0.5 * (rho[i] + rho[j])))
            mj = m[j]
            vg = 0.0
            for a in range(dim):
                acc = -pi * g[a]
                for b in range(dim):
                    acc += (Ai[a, b] + Aj[a, b]) * g[b]
                fi[a] += mj * acc
                vg += (v[i, a] - v[j, a]) * g[a]
            de += 0.5 * mj * pi * vg
        for a in range(dim):
            force[i, a] = m[i] * fi[a]
        dedt[i] = de


@njit(cache=True, inline="always")
def _comp(a, i, d, dim):
    """Component ``d`` of row ``i`` of an (n, dim) array, 0 beyond ``dim``."""
    if d < dim:
        return a[i, d]
    return 0.0


@njit(cache=True, parallel=True)
def momentum(x, v, m, rho, h, c, stress, offsets, idx, n_owned, dim, kind, hrule,
             alpha, beta, corrected, C, force, dedt):
    r"""SPH momentum equation with Monaghan's artificial viscosity (thesis Eq. 2.144, 4.10).

    .. math:: f_i = \sum_j m_i m_j \left(\frac{\sigma_i}{\rho_i^2} \tilde\nabla_i W_{ij}
              + \frac{\sigma_j}{\rho_j^2} \tilde\nabla_j W_{ij}
              - \Pi_{ij} \nabla_i W_{ij}\right)

    :math:`\Pi_{ij} = (-\alpha c_{ij}\mu_{ij} + \beta\mu_{ij}^2)/\rho_{ij}` when
    :math:`v_{ij}\cdot x_{ij} < 0`, :math:`\mu_{ij} = h_{ij} v_{ij}\cdot x_{ij}/(r_{ij}^2 +
    0.01 h_{ij}^2)`, :math:`c_{ij}, \rho_{ij}` pair means. Plain: :math:`\tilde\nabla =
    \nabla_i W_{ij}` for both terms; with ``corrected`` :math:`C_i \nabla_i W_{ij}` and
    :math:`C_j \nabla_i W_{ij}` (Bonet-Lok form: pair forces stay equal and opposite, so
    linear momentum is conserved); ``C`` must then hold every row, ghosts included.

    Also returns the artificial-viscosity heating ``dedt`` (W/kg),
    :math:`\tfrac12 \sum_j m_j \Pi_{ij} v_{ij}\cdot\nabla_i W_{ij}`.

    Args:
        x, v: (n, dim) positions (m) and velocities (m/s), owned rows then ghosts.
        m, rho, h, c: (n,) masses (kg), densities (kg/m^3), smoothing lengths (m) and
            wave speeds (m/s).
        stress: (n, 6) Voigt Cauchy stress, Pa.
        force: (n_owned, dim) output, N (internal force; the caller adds gravity).
        dedt: (n_owned,) output, W/kg.
    """
    if corrected:
        momentum_general(x, v, m, rho, h, c, stress, offsets, idx, n_owned, dim, kind, hrule,
                         alpha, beta, corrected, C, force, dedt)
        return
    n = x.shape[0]
    A = np.empty((n, 6))           # sigma / rho^2 of every row, owned and ghost
    for j in prange(n):
        rj2 = 1.0 / (rho[j] * rho[j])
        for k in range(6):
            A[j, k] = stress[j, k] * rj2
    for i in prange(n_owned):
        xi0 = x[i, 0]
        xi1 = _comp(x, i, 1, dim)
        xi2 = _comp(x, i, 2, dim)
        vi0 = v[i, 0]
        vi1 = _comp(v, i, 1, dim)
        vi2 = _comp(v, i, 2, dim)
        sxx = A[i, 0]
        syy = A[i, 1]
        szz = A[i, 2]
        sxy = A[i, 3]
        syz = A[i, 4]
        szx = A[i, 5]
        hi = h[i]
        ci = c[i]
        rhoi = rho[i]
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        de = 0.0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            dx0 = xi0 - x[j, 0]
            dx1 = xi1 - _comp(x, j, 1, dim)
            dx2 = xi2 - _comp(x, j, 2, dim)
            r2 = dx0 * dx0 + dx1 * dx1 + dx2 * dx2
            hij = pair_h(hrule, hi, h[j])
            if r2 == 0.0 or r2 >= 4.0 * hij * hij:
                continue
            fw = kernel_fw(kind, dim, np.sqrt(r2), 1.0 / hij)
            g0 = fw * dx0
            g1 = fw * dx1
            g2 = fw * dx2
            dv0 = vi0 - v[j, 0]
            dv1 = vi1 - _comp(v, j, 1, dim)
            dv2 = vi2 - _comp(v, j, 2, dim)
            vx = dv0 * dx0 + dv1 * dx1 + dv2 * dx2
            pi = 0.0
            if vx < 0.0:
                mu = hij * vx / (r2 + 0.01 * hij * hij)
                pi = (-alpha * 0.5 * (ci + c[j]) * mu + beta * mu * mu) / (0.5 * (rhoi + rho[j]))
            axx = sxx + A[j, 0] - pi
            ayy = syy + A[j, 1] - pi
            azz = szz + A[j, 2] - pi
            axy = sxy + A[j, 3]
            ayz = syz + A[j, 4]
            azx = szx + A[j, 5]
            mj = m[j]
            f0 += mj * (axx * g0 + axy * g1 + azx * g2)
            f1 += mj * (axy * g0 + ayy * g1 + ayz * g2)
            f2 += mj * (azx * g0 + ayz * g1 + azz * g2)
            de += 0.5 * mj * pi * (dv0 * g0 + dv1 * g1 + dv2 * g2)
        mi = m[i]
        force[i, 0] = mi * f0
        if dim > 1:
            force[i, 1] = mi * f1
        if dim > 2:
            force[i, 2] = mi * f2
        dedt[i] = de


@njit(cache=True, parallel=True)
def xsph(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, eps, out):
    r"""XSPH velocity correction (Monaghan 1989):
    :math:`\Delta v_i = \epsilon \sum_j \frac{m_j}{\bar\rho_{ij}} (v_j - v_i) W_{ij}`."""
    for i in prange(n_owned):
        acc = np.zeros(3)
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            w = kernel_w(kind, dim, np.sqrt(r2), pair_h(hrule, h[i], h[j]))
            f = m[j] / (0.5 * (rho[i] + rho[j])) * w
            for d in range(dim):
                acc[d] += f * (v[j, d] - v[i, d])
        for d in range(dim):
            out[i, d] = eps * acc[d]


@njit(cache=True, parallel=True)
def gradient(x, f, V, h, offsets, idx, n_owned, dim, kind, hrule, corrected, C, out):
    r"""Difference-form SPH gradient of the fields ``f`` (n, k):
    :math:`\langle\nabla f\rangle_i = \sum_j V_j (f_j - f_i) \otimes \tilde\nabla_i W_{ij}`.

    ``out`` is (n_owned, k, dim); with ``corrected`` the gradient is :math:`C_i \nabla_i W`
    and linear fields are reproduced exactly (thesis ch. 2.5).
    """
    k = f.shape[1]
    for i in prange(n_owned):
        acc = np.zeros((k, 3))
        g = np.zeros(3)
        gc = np.zeros(3)
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            w = kernel_dw(kind, dim, r, pair_h(hrule, h[i], h[j])) / r
            for d in range(dim):
                g[d] = w * (x[i, d] - x[j, d])
            if corrected:
                for a in range(dim):
                    s = 0.0
                    for b in range(dim):
                        s += C[i, a, b] * g[b]
                    gc[a] = s
            else:
                for a in range(dim):
                    gc[a] = g[a]
            for q in range(k):
                df = V[j] * (f[j, q] - f[i, q])
                for d in range(dim):
                    acc[q, d] += df * gc[d]
        for q in range(k):
            for d in range(dim):
                out[i, q, d] = acc[q, d]


# ---------------------------------------------------------------------------------------
# total-Lagrangian SPH (thesis ch. 8)
# ---------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def tl_gradient_tensor(X, y, V0, h0, offsets, idx, n_owned, dim, kind, hrule, corrected, C0,
                       out, identity_pad):
    r"""Reference gradient of the field ``y``:
    :math:`G_i = \sum_j V^0_j (y_j - y_i) \otimes \tilde\nabla_X W(X_i - X_j)` (Eq. 8.9).

    With ``y = x`` this is the deformation gradient ``F`` (then ``identity_pad`` puts 1 on
    the unused diagonal); with ``y = v`` it is ``dF/dt`` (``identity_pad`` False).
    ``out`` is (n, 3, 3).
    """
    for i in prange(n_owned):
        G = np.zeros((3, 3))
        g = np.zeros(3)
        gc = np.zeros(3)
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = X[i, d] - X[j, d]
                r2 += dx * dx
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            w = kernel_dw(kind, dim, r, pair_h(hrule, h0[i], h0[j])) / r
            for d in range(dim):
                g[d] = w * (X[i, d] - X[j, d])
            if corrected:
                for a in range(dim):
                    s = 0.0
                    for b in range(dim):
                        s += C0[i, a, b] * g[b]
                    gc[a] = s
            else:
                for a in range(dim):
                    gc[a] = g[a]
            for a in range(dim):
                dy = V0[j] * (y[j, a] - y[i, a])
                for b in range(dim):
                    G[a, b] += dy * gc[b]
        if identity_pad:
            for d in range(dim, 3):
                G[d, d] = 1.0
        for a in range(3):
            for b in range(3):
                out[i, a, b] = G[a, b]


@njit(cache=True, parallel=True)
def tl_velocity_gradient(F, Fdot, n_owned, L):
    """``L = dF/dt F^-1`` for the owned rows (thesis ch. 8, Eq. 8.11); 0 where ``F`` is
    singular (the caller reports ``det F <= 0``)."""
    for i in prange(n_owned):
        if np.linalg.det(F[i]) > 0.0:
            L[i] = Fdot[i] @ np.linalg.inv(F[i])
        else:
            L[i] = 0.0


@njit(cache=True, parallel=True)
def tl_nominal_stress(F, stress, n_owned, P, J):
    r"""Nominal stress :math:`P = J F^{-1}\sigma` (Eq. 8.14) and :math:`J = \det F`."""
    for i in prange(n_owned):
        s = np.empty((3, 3))
        for a in range(3):
            for b in range(3):
                s[a, b] = stress[i, _va(a, b)]
        Ji = np.linalg.det(F[i])
        J[i] = Ji
        if Ji > 0.0:
            P[i] = Ji * (np.linalg.inv(F[i]) @ s)
        else:
            P[i] = 0.0


@njit(cache=True, parallel=True)
def tl_momentum(X, x, v, m, rho0, h0, rho, c, P, offsets, idx, n_owned, dim, kind, hrule,
                alpha, beta, corrected, C0, force, dedt):
    r"""Total-Lagrangian momentum equation (thesis Eq. 8.18):

    .. math:: f_i^a = \sum_j m_i m_j \left(\frac{P_i^{ba}}{\rho_{0i}^2}\tilde\nabla^b_{X,i}
              + \frac{P_j^{ba}}{\rho_{0j}^2}\tilde\nabla^b_{X,j} - \Pi_{ij}\nabla^a_X\right)
              W(X_i - X_j)

    with the reference kernel gradient (built once on the reference positions ``X``) and
    Monaghan's viscosity :math:`\Pi_{ij}` evaluated with the current relative position and
    velocity and the current densities ``rho``. Outputs as :func:`momentum`.
    """
    for i in prange(n_owned):
        fi = np.zeros(3)
        de = 0.0
        g = np.zeros(3)
        gi = np.zeros(3)
        gj = np.zeros(3)
        ri2 = 1.0 / (rho0[i] * rho0[i])
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            if j == i:
                continue
            r2 = 0.0
            for d in range(dim):
                dX = X[i, d] - X[j, d]
                r2 += dX * dX
            r = np.sqrt(r2)
            if r == 0.0:
                continue
            hij = pair_h(hrule, h0[i], h0[j])
            w = kernel_dw(kind, dim, r, hij) / r
            for d in range(dim):
                g[d] = w * (X[i, d] - X[j, d])
            if corrected:
                for a in range(dim):
                    si = 0.0
                    sj = 0.0
                    for b in range(dim):
                        si += C0[i, a, b] * g[b]
                        sj += C0[j, a, b] * g[b]
                    gi[a] = si
                    gj[a] = sj
            else:
                for a in range(dim):
                    gi[a] = g[a]
                    gj[a] = g[a]
            # viscosity in the current configuration
            cr2 = 0.0
            vx = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                cr2 += dx * dx
                vx += (v[i, d] - v[j, d]) * dx
            pi = 0.0
            if vx < 0.0:
                mu = hij * vx / (cr2 + 0.01 * hij * hij)
                pi = ((-alpha * 0.5 * (c[i] + c[j]) * mu + beta * mu * mu)
                      / (0.5 * (rho[i] + rho[j])))
            rj2 = 1.0 / (rho0[j] * rho0[j])
            # the viscous term uses rho0^2/rho^2 scaling so that Pi acts like a pressure
            sc = 0.5 * (rho[i] + rho[j]) / (0.5 * (rho0[i] + rho0[j]))
            sc = sc * sc
            mj = m[j]
            vg = 0.0
            for a in range(dim):
                acc = -pi * sc * g[a]
                for b in range(dim):
                    acc += P[i, b, a] * ri2 * gi[b] + P[j, b, a] * rj2 * gj[b]
                fi[a] += mj * acc
                vg += (v[i, a] - v[j, a]) * g[a]
            de += 0.5 * mj * pi * sc * vg
        for a in range(dim):
            force[i, a] = m[i] * fi[a]
        dedt[i] = de


@njit(cache=True, parallel=True, error_model="numpy")
def critical_dt(h, c, v, a, n_owned, dim, courant):
    r"""``min_i courant * h_i / (c_i + |v_i|)`` and ``0.25 sqrt(h_i/|a_i|)`` (s).

    The second limit as ``0.25 (min_i h_i^2/|a_i|^2)^(1/4)`` (the same minimum: the
    fourth root is monotone; ``|a| = 0`` gives inf): no branch and no square root of it
    per particle, so the loop vectorises. NaN if any ``h, c, v, a`` is not finite (a
    minimum would skip it: ``x - x`` is 0 for every finite ``x``)."""
    dt1 = np.inf
    q2 = np.inf
    bad = 0.0
    for i in prange(n_owned):
        vv = 0.0
        aa = 0.0
        for d in range(dim):
            vv += v[i, d] * v[i, d]
            aa += a[i, d] * a[i, d]
        dt1 = min(dt1, courant * h[i] / (c[i] + np.sqrt(vv) + 1e-300))
        q2 = min(q2, h[i] * h[i] / aa)
        bad += (vv - vv) + (aa - aa) + (c[i] - c[i]) + (h[i] - h[i])
    if bad != 0.0:
        return np.nan
    return min(dt1, 0.25 * np.sqrt(np.sqrt(q2)))


# ---------------------------------------------------------------------------------------
# pair-once versions: every pair evaluated once and added to both particles. The owned rows
# are split into ``nchunk`` contiguous chunks of about equal pair work, one per thread; each
# chunk scatters into its own buffer, and the buffers are summed afterwards (race-free,
# style.md principle 4). A chunk only writes rows from its own first row on (``j > i``), so
# each buffer is zeroed and reduced only from there. The loops are compiled once per
# dimension (``dim`` is a literal inside ``_sr_rows``/``_mom_rows``), so the 2D loops carry
# no third component.
# ---------------------------------------------------------------------------------------
@njit(cache=True, inline="always", fastmath={"contract"})
def _fw_pair(kind, dim, r2, hij):
    """``(dW/dr)/r`` (1/m^(dim+2)) of a pair at squared distance ``r2 > 0`` with pair
    smoothing length ``hij``, with one division: ``dd = 1/(r h)`` gives ``1/h = r dd``,
    ``q = r^2 dd`` and ``1/q = h^2 dd``. Continuous to 0 at ``q = 2``; the caller drops
    pairs with ``r2 >= 4 hij^2``."""
    r = np.sqrt(r2)
    dd = 1.0 / (r * hij)
    ih = r * dd
    q = r2 * dd
    ih2 = ih * ih
    if kind == 0:
        if dim == 1:
            s = 2.0 / 3.0 * ih2 * ih
        elif dim == 2:
            s = 10.0 / (7.0 * np.pi) * ih2 * ih2
        else:
            s = 1.0 / np.pi * ih2 * ih2 * ih
        t = 2.0 - q
        inner = -3.0 + 2.25 * q
        outer = -0.75 * t * t * (hij * hij * dd)
        return s * (inner if q < 1.0 else outer)
    t = 1.0 - 0.5 * q
    if dim == 1:
        return -15.0 / 8.0 * ih2 * ih * t * t
    if dim == 2:
        return -35.0 / (4.0 * np.pi) * ih2 * ih2 * t * t * t
    return -105.0 / (16.0 * np.pi) * ih2 * ih2 * ih * t * t * t


@njit(cache=True)
def pair_chunks(offsets, idx, n_owned, nchunk):
    """Row bounds (nchunk + 1,) splitting the owned rows into ``nchunk`` contiguous chunks
    of about equal numbers of pairs ``j > i`` (the work of the pair-once loops)."""
    cum = np.empty(n_owned + 1, dtype=np.int64)
    cum[0] = 0
    for i in range(n_owned):
        c = 0
        for p in range(offsets[i], offsets[i + 1]):
            if idx[p] > i:
                c += 1
        cum[i + 1] = cum[i] + c + 1     # + 1: the per-row work
    bounds = np.empty(nchunk + 1, dtype=np.int64)
    bounds[0] = 0
    for t in range(1, nchunk):
        bounds[t] = np.searchsorted(cum, cum[n_owned] * t // nchunk)
    bounds[nchunk] = n_owned
    for t in range(1, nchunk + 1):
        bounds[t] = min(max(bounds[t], bounds[t - 1]), n_owned)
    return bounds


@njit(cache=True)
def half_chunks(offsets, n_owned, nchunk):
    """:func:`pair_chunks` of a half list (every entry ``j > i``, as
    :func:`half_neighbours_sorted` builds it): the row work is ``offsets[i + 1] -
    offsets[i] + 1``, so the bounds are binary searches of ``offsets[i] + i`` (no pass
    over the entries)."""
    bounds = np.empty(nchunk + 1, dtype=np.int64)
    bounds[0] = 0
    total = offsets[n_owned] + n_owned
    for t in range(1, nchunk):
        target = total * t // nchunk
        lo = 0
        hi = n_owned
        while lo < hi:                  # the first row i with offsets[i] + i >= target
            mid = (lo + hi) // 2
            if offsets[mid] + mid < target:
                lo = mid + 1
            else:
                hi = mid
        bounds[t] = max(lo, bounds[t - 1])
    bounds[nchunk] = n_owned
    return bounds


@njit(cache=True, parallel=True)
def inverse_permutation(perm):
    """``inv[perm[q]] = q``: the row -> position map of :func:`half_neighbours_sorted`'s
    position -> row ``order`` (the pair loops' ``row_pos``; made once per list build)."""
    inv = np.empty(perm.shape[0], dtype=np.int64)
    for q in prange(perm.shape[0]):
        inv[perm[q]] = q
    return inv


@njit(cache=True, inline="always")
def _row_xv(P, i, dim):
    """Position and velocity of the packed row ``i`` (``x`` at columns ``0..dim``, ``v``
    after it), zero-padded to 3 components: the row side of the pair loops."""
    return (P[i, 0], P[i, 1] if dim > 1 else 0.0, P[i, 2] if dim > 2 else 0.0,
            P[i, dim], P[i, dim + 1] if dim > 1 else 0.0, P[i, dim + 2] if dim > 2 else 0.0)


# The vector stage of the pair loops: a row's forward neighbours are first gathered into
# contiguous scratch columns (one per packed field), then the kernel term of all of them is
# evaluated in one branch-free loop over those columns, which LLVM vectorises (sqrt and
# division 4 at a time; a loop that reads its neighbours through the index, as the gather
# kernels above do, cannot be, nor can any loop with a division under numba's default
# error model, where every division is a possible early exit: these compile with numpy's),
# then the row's sums are formed and the neighbours updated in a scalar loop. The gathered
# count is padded to a multiple of _VEC with copies of the row itself (r = 0: dropped by the
# cutoff select like the skin band), so the vector loop runs without its scalar remainder.
_VEC = 4


@njit(cache=True, inline="always")
def _row_cap(offsets, lo, hi):
    """The scratch length of the rows ``lo <= i < hi``: the longest row plus the padding."""
    mx = 0
    for i in range(lo, hi):
        mx = max(mx, offsets[i + 1] - offsets[i])
    return mx + _VEC


@njit(cache=True, inline="always")
def _padded(nk):
    """``nk`` rounded up to a multiple of ``_VEC``."""
    return (nk + _VEC - 1) // _VEC * _VEC


@njit(cache=True, inline="always")
def _xvh_scratch(dim, cap):
    """The vector stage's columns of the neighbours' ``x``, ``v`` (zero-padded to 3
    components: unused ones alias the first) and ``h``, ``cap`` long, with the
    neighbour indices and one output column."""
    G = np.empty((2 * dim + 1, cap))
    return (np.empty(cap, dtype=np.int64), np.empty(cap), G[0], G[1 if dim > 1 else 0],
            G[2 if dim > 2 else 0], G[dim], G[dim + 1 if dim > 1 else dim],
            G[dim + 2 if dim > 2 else dim], G[2 * dim])


@njit(cache=True, inline="always")
def _gather_xvh(P, offsets, idx, i, dim, J, gx0, gx1, gx2, gv0, gv1, gv2, gh):
    """Row ``i``'s neighbours ``j > i`` (a half list has no others) into the columns of
    :func:`_xvh_scratch` (every entry written, kept when ``j > i``), then padded to a
    multiple of ``_VEC`` with the row itself (``r = 0``: dropped). Returns the count and
    the padded count."""
    nk = 0
    for p in range(offsets[i], offsets[i + 1]):
        j = idx[p]
        J[nk] = j
        gx0[nk] = P[j, 0]
        gv0[nk] = P[j, dim]
        if dim > 1:
            gx1[nk] = P[j, 1]
            gv1[nk] = P[j, dim + 1]
        if dim > 2:
            gx2[nk] = P[j, 2]
            gv2[nk] = P[j, dim + 2]
        gh[nk] = P[j, 2 * dim]
        nk += 1 if j > i else 0
    npad = _padded(nk)
    for k in range(nk, npad):
        gx0[k] = P[i, 0]
        gv0[k] = P[i, dim]
        if dim > 1:
            gx1[k] = P[i, 1]
            gv1[k] = P[i, dim + 1]
        if dim > 2:
            gx2[k] = P[i, 2]
            gv2[k] = P[i, dim + 2]
        gh[k] = P[i, 2 * dim]
    return nk, npad


@njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _sr_rows(P, offsets, idx, lo, hi, n_owned, dim, kind, hrule, B):
    """Strain-rate pair loop over the rows ``lo <= i < hi`` into ``B`` ((n_owned, dim^2 +
    1): ``L[a, b]`` at ``a dim + b``, the continuity rate last). ``P`` packs every row's
    ``x, v, h, V = m/rho, m`` (one cache line per neighbour instead of five arrays).
    ``dim`` is a literal at every call site, so the loop is specialised per dimension.
    Vector stage (see ``_VEC``): the kernel factor ``(dW/dr)/r`` of every gathered pair,
    then the tensor sums in the scalar loop."""
    nl = dim * dim
    J, Q, gx0, gx1, gx2, gv0, gv1, gv2, gh = _xvh_scratch(dim, _row_cap(offsets, lo, hi))
    for i in range(lo, hi):
        xi0, xi1, xi2, vi0, vi1, vi2 = _row_xv(P, i, dim)
        hi_ = P[i, 2 * dim]
        Vi = P[i, 2 * dim + 1]
        mi = P[i, 2 * dim + 2]
        nk, npad = _gather_xvh(P, offsets, idx, i, dim, J, gx0, gx1, gx2, gv0, gv1, gv2, gh)
        for k in range(npad):
            dx0 = xi0 - gx0[k]
            r2 = dx0 * dx0
            if dim > 1:
                dx1 = xi1 - gx1[k]
                r2 += dx1 * dx1
            if dim > 2:
                dx2 = xi2 - gx2[k]
                r2 += dx2 * dx2
            hij = pair_h(hrule, hi_, gh[k])
            drop = (r2 >= 4.0 * hij * hij) | (r2 == 0.0)
            fw = _fw_pair(kind, dim, r2, hij)
            Q[k] = 0.0 if drop else fw
        l00 = l01 = l02 = l10 = l11 = l12 = l20 = l21 = l22 = 0.0
        dr = 0.0
        for k in range(nk):
            j = J[k]
            fw = Q[k]
            g0 = fw * (xi0 - gx0[k])
            dv0 = gv0[k] - vi0
            vg = dv0 * g0
            t00 = dv0 * g0
            g1 = g2 = dv1 = dv2 = 0.0
            t01 = t10 = t11 = t02 = t12 = t20 = t21 = t22 = 0.0
            if dim > 1:
                g1 = fw * (xi1 - gx1[k])
                dv1 = gv1[k] - vi1
                vg += dv1 * g1
                t01 = dv0 * g1
                t10 = dv1 * g0
                t11 = dv1 * g1
            if dim > 2:
                g2 = fw * (xi2 - gx2[k])
                dv2 = gv2[k] - vi2
                vg += dv2 * g2
                t02 = dv0 * g2
                t12 = dv1 * g2
                t20 = dv2 * g0
                t21 = dv2 * g1
                t22 = dv2 * g2
            Vj = P[j, 2 * dim + 1]
            l00 += Vj * t00
            dr -= P[j, 2 * dim + 2] * vg
            if dim > 1:
                l01 += Vj * t01
                l10 += Vj * t10
                l11 += Vj * t11
            if dim > 2:
                l02 += Vj * t02
                l12 += Vj * t12
                l20 += Vj * t20
                l21 += Vj * t21
                l22 += Vj * t22
            if j < n_owned:
                B[j, 0] += Vi * t00
                B[j, nl] -= mi * vg
                if dim == 2:
                    B[j, 1] += Vi * t01
                    B[j, 2] += Vi * t10
                    B[j, 3] += Vi * t11
                if dim == 3:
                    B[j, 1] += Vi * t01
                    B[j, 2] += Vi * t02
                    B[j, 3] += Vi * t10
                    B[j, 4] += Vi * t11
                    B[j, 5] += Vi * t12
                    B[j, 6] += Vi * t20
                    B[j, 7] += Vi * t21
                    B[j, 8] += Vi * t22
        B[i, 0] += l00
        B[i, nl] += dr
        if dim == 2:
            B[i, 1] += l01
            B[i, 2] += l10
            B[i, 3] += l11
        if dim == 3:
            B[i, 1] += l01
            B[i, 2] += l02
            B[i, 3] += l10
            B[i, 4] += l11
            B[i, 5] += l12
            B[i, 6] += l20
            B[i, 7] += l21
            B[i, 8] += l22


# one compiled function per dimension (and pressure form): each is compiled once, when first
# used, whatever the signature of the loop that calls it (the loops inlined into every
# signature of their caller cost 10-20 s of compilation each)
@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _sr_rows_1(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _sr_rows(P, offsets, idx, lo, hi, n_owned, 1, kind, hrule, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _sr_rows_2(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _sr_rows(P, offsets, idx, lo, hi, n_owned, 2, kind, hrule, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _sr_rows_3(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _sr_rows(P, offsets, idx, lo, hi, n_owned, 3, kind, hrule, B)


@njit(cache=True, parallel=True)
def _pack_rows(x, v, m, rho, h, pos, dim):
    """Every row's ``x, v, h, V = m/rho, m`` packed at its position ``pos[row]``: (n,
    2 dim + 3), one cache line per neighbour in the pair loops instead of five arrays."""
    n = x.shape[0]
    P = np.empty((n, 2 * dim + 3))
    for j in prange(n):          # rows in order (sequential reads), one scattered write
        q = pos[j]
        for k in range(dim):
            P[q, k] = x[j, k]
            P[q, dim + k] = v[j, k]
        P[q, 2 * dim] = h[j]
        P[q, 2 * dim + 1] = m[j] / rho[j]
        P[q, 2 * dim + 2] = m[j]
    return P


@njit(cache=True, parallel=True, fastmath={"contract"}, error_model="numpy")
def strain_rate_pairs(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, nchunk, L,
                      drho, D, W, bounds=None, row_pos=None):
    r""":func:`strain_rate` (plain gradient) evaluating each pair once, and the split
    ``D = (L + L^T)/2``, ``W = (L - L^T)/2`` (Eq. 2.152).

    For a pair of owned particles ``i < j`` the kernel gradient is computed once and both
    rows are updated (:math:`\nabla_j W_{ji} = -\nabla_i W_{ij}`); a ghost neighbour only
    updates the owned row. The same sums as the gather kernel up to round-off, half the
    pair work. Only the entries ``j > i`` of the list are used, so a half list (see
    :func:`half_list`) gives the same result with half the index traffic. ``nchunk``
    per-thread buffers of (n_owned, dim^2 + 1) doubles; ``bounds`` (nchunk + 1,) are the
    chunks' row bounds (default :func:`pair_chunks`). With ``row_pos`` (n,) (row ->
    position: :func:`inverse_permutation` of :func:`half_neighbours_sorted`'s ``order``)
    the list, the chunks and the loops are in positions: row ``r`` is at position
    ``row_pos[r]`` (owned rows at positions below ``n_owned``), and the results go to the
    rows.
    """
    n = x.shape[0]
    pos = np.arange(n) if row_pos is None else row_pos
    P = _pack_rows(x, v, m, rho, h, pos, dim)
    if bounds is None:
        bnd = pair_chunks(offsets, idx, n_owned, nchunk)
    else:
        bnd = bounds
    nb = dim * dim + 1
    buf = np.empty((nchunk, n_owned, nb))
    for t in prange(nchunk):
        B = buf[t]
        for i in range(bnd[t], n_owned):
            for k in range(nb):
                B[i, k] = 0.0
        if dim == 1:
            _sr_rows_1(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
        elif dim == 2:
            _sr_rows_2(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
        else:
            _sr_rows_3(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
    # the rows in order, each reading its position's buffers (sequential writes of the
    # 27 doubles of L, D, W; scattered reads of nb)
    for r in prange(n_owned):
        i = pos[r]
        acc = np.zeros(10)
        for t in range(nchunk):
            if bnd[t] > i:
                break
            for k in range(nb):
                acc[k] += buf[t, i, k]
        for a in range(3):
            for b in range(3):
                lab = acc[a * dim + b] if (a < dim and b < dim) else 0.0
                lba = acc[b * dim + a] if (a < dim and b < dim) else 0.0
                L[r, a, b] = lab
                D[r, a, b] = 0.5 * (lab + lba)
                W[r, a, b] = 0.5 * (lab - lba)
        drho[r] = acc[nb - 1]


@njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _div_rows(P, offsets, idx, lo, hi, n_owned, dim, kind, hrule, B):
    """:func:`_sr_rows` for the trace only: ``B`` (n_owned, 2) gets ``tr L`` and the
    continuity rate. ``dim`` is a literal at every call site. Vector stage: see
    ``_VEC``."""
    J, Q, gx0, gx1, gx2, gv0, gv1, gv2, gh = _xvh_scratch(dim, _row_cap(offsets, lo, hi))
    for i in range(lo, hi):
        xi0, xi1, xi2, vi0, vi1, vi2 = _row_xv(P, i, dim)
        hi_ = P[i, 2 * dim]
        Vi = P[i, 2 * dim + 1]
        mi = P[i, 2 * dim + 2]
        nk, npad = _gather_xvh(P, offsets, idx, i, dim, J, gx0, gx1, gx2, gv0, gv1, gv2, gh)
        # the kernel term of every gathered pair, branch-free
        for k in range(npad):
            dx0 = xi0 - gx0[k]
            r2 = dx0 * dx0
            dvx = (gv0[k] - vi0) * dx0
            if dim > 1:
                dx1 = xi1 - gx1[k]
                r2 += dx1 * dx1
                dvx += (gv1[k] - vi1) * dx1
            if dim > 2:
                dx2 = xi2 - gx2[k]
                r2 += dx2 * dx2
                dvx += (gv2[k] - vi2) * dx2
            hij = pair_h(hrule, hi_, gh[k])
            drop = (r2 >= 4.0 * hij * hij) | (r2 == 0.0)
            vg = _fw_pair(kind, dim, r2, hij) * dvx
            Q[k] = 0.0 if drop else vg
        tr = 0.0
        dr = 0.0
        for k in range(nk):
            j = J[k]
            vg = Q[k]
            tr += P[j, 2 * dim + 1] * vg
            dr -= P[j, 2 * dim + 2] * vg
            if j < n_owned:
                B[j, 0] += Vi * vg
                B[j, 1] -= mi * vg
        B[i, 0] += tr
        B[i, 1] += dr


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _div_rows_1(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _div_rows(P, offsets, idx, lo, hi, n_owned, 1, kind, hrule, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _div_rows_2(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _div_rows(P, offsets, idx, lo, hi, n_owned, 2, kind, hrule, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _div_rows_3(P, offsets, idx, lo, hi, n_owned, kind, hrule, B):
    _div_rows(P, offsets, idx, lo, hi, n_owned, 3, kind, hrule, B)


@njit(cache=True, parallel=True, fastmath={"contract"}, error_model="numpy")
def divergence_pairs(x, v, m, rho, h, offsets, idx, n_owned, dim, kind, hrule, nchunk, L,
                     drho, D, W, bounds=None, row_pos=None):
    r""":func:`strain_rate_pairs` for a material whose update reads only the trace of
    ``D`` (an inviscid fluid): the same continuity rate ``drho`` and ``tr L`` (to
    round-off), and ``L = D = (tr L / dim) I`` (the ``dim`` x ``dim`` block), ``W = 0``.
    Two sums per pair instead of ``dim^2 + 1`` (the continuity equation alone, as WCSPH
    codes such as PySPH evaluate it). Arguments as :func:`strain_rate_pairs`; only the
    ``dim`` diagonal entries of ``L`` and ``D`` are written: the caller keeps the other
    entries and ``W`` at zero (a tenth of the stores)."""
    n = x.shape[0]
    pos = np.arange(n) if row_pos is None else row_pos
    P = _pack_rows(x, v, m, rho, h, pos, dim)
    if bounds is None:
        bnd = pair_chunks(offsets, idx, n_owned, nchunk)
    else:
        bnd = bounds
    buf = np.empty((nchunk, n_owned, 2))
    for t in prange(nchunk):
        B = buf[t]
        for i in range(bnd[t], n_owned):
            B[i, 0] = 0.0
            B[i, 1] = 0.0
        if dim == 1:
            _div_rows_1(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
        elif dim == 2:
            _div_rows_2(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
        else:
            _div_rows_3(P, offsets, idx, bnd[t], bnd[t + 1], n_owned, kind, hrule, B)
    for r in prange(n_owned):
        i = pos[r]
        tr = 0.0
        dr = 0.0
        for t in range(nchunk):
            if bnd[t] > i:
                break
            tr += buf[t, i, 0]
            dr += buf[t, i, 1]
        third = tr / dim
        for a in range(dim):
            L[r, a, a] = third
            D[r, a, a] = third
        drho[r] = dr


@njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _mom_rows(P, offsets, idx, lo, hi, n_owned, dim, kind, hrule, alpha, beta, iso, B):
    """Momentum pair loop over the rows ``lo <= i < hi`` into ``B`` ((n_owned, dim + 1):
    the force, then the viscous heating). ``P`` packs every row's ``x, v, h, c, rho, m``
    and ``A = sigma/rho^2`` compactly (1D xx; 2D xx, yy, xy; 3D Voigt; with ``iso`` the
    pressure term ``-p/rho^2`` alone) from column ``2 dim + 4`` (one or two cache lines per
    neighbour instead of seven arrays). ``dim`` and ``iso`` are literals at every call
    site. Vector stage: see ``_VEC``."""
    na = 1 if (dim == 1 or iso) else (3 if dim == 2 else 6)
    a0 = 2 * dim + 4
    cap = _row_cap(offsets, lo, hi)
    G = np.empty((a0 + na, cap))
    J = np.empty(cap, dtype=np.int64)
    F = np.empty((dim + 1, cap))
    gx0 = G[0]
    gx1 = G[1 if dim > 1 else 0]
    gx2 = G[2 if dim > 2 else 0]
    gv0 = G[dim]
    gv1 = G[dim + 1 if dim > 1 else dim]
    gv2 = G[dim + 2 if dim > 2 else dim]
    gh = G[2 * dim]
    gc = G[2 * dim + 1]
    gr = G[2 * dim + 2]
    gm = G[2 * dim + 3]
    ga0 = G[a0]
    ga1 = G[a0 + 1 if na > 1 else a0]
    ga2 = G[a0 + 2 if na > 1 else a0]
    ga3 = G[a0 + 3 if na > 3 else a0]
    ga4 = G[a0 + 4 if na > 3 else a0]
    ga5 = G[a0 + 5 if na > 3 else a0]
    o0 = F[0]
    o1 = F[1 if dim > 1 else 0]
    o2 = F[2 if dim > 2 else 0]
    oh = F[dim]
    for i in range(lo, hi):
        xi0, xi1, xi2, vi0, vi1, vi2 = _row_xv(P, i, dim)
        sxx = P[i, a0]
        syy = sxy = szz = syz = szx = 0.0
        if not iso:
            syy = P[i, a0 + 1] if dim > 1 else 0.0
            sxy = (P[i, a0 + 2] if dim == 2 else (P[i, a0 + 3] if dim == 3 else 0.0))
            szz = P[i, a0 + 2] if dim == 3 else 0.0
            syz = P[i, a0 + 4] if dim == 3 else 0.0
            szx = P[i, a0 + 5] if dim == 3 else 0.0
        hi_ = P[i, 2 * dim]
        ci = P[i, 2 * dim + 1]
        rhoi = P[i, 2 * dim + 2]
        mi = P[i, 2 * dim + 3]
        # gather the neighbours j > i (a half list has no others), then pad with the row
        # (its own gather, not _gather_xvh and a second pass over J for the other
        # fields: that was 4% slower in the pressure form, 2.46 vs 2.37 ms)
        nk = 0
        for p in range(offsets[i], offsets[i + 1]):
            j = idx[p]
            J[nk] = j
            gx0[nk] = P[j, 0]
            gv0[nk] = P[j, dim]
            if dim > 1:
                gx1[nk] = P[j, 1]
                gv1[nk] = P[j, dim + 1]
            if dim > 2:
                gx2[nk] = P[j, 2]
                gv2[nk] = P[j, dim + 2]
            gh[nk] = P[j, 2 * dim]
            gc[nk] = P[j, 2 * dim + 1]
            gr[nk] = P[j, 2 * dim + 2]
            gm[nk] = P[j, 2 * dim + 3]
            ga0[nk] = P[j, a0]
            if na > 1:
                ga1[nk] = P[j, a0 + 1]
                ga2[nk] = P[j, a0 + 2]
            if na > 3:
                ga3[nk] = P[j, a0 + 3]
                ga4[nk] = P[j, a0 + 4]
                ga5[nk] = P[j, a0 + 5]
            nk += 1 if j > i else 0
        npad = _padded(nk)
        for k in range(nk, npad):
            for col in range(a0 + na):
                G[col, k] = P[i, col]
        # the pair force and heating of every gathered pair, branch-free
        for k in range(npad):
            dx0 = xi0 - gx0[k]
            dv0 = vi0 - gv0[k]
            r2 = dx0 * dx0
            vx = dv0 * dx0
            dx1 = dx2 = dv1 = dv2 = 0.0
            if dim > 1:
                dx1 = xi1 - gx1[k]
                dv1 = vi1 - gv1[k]
                r2 += dx1 * dx1
                vx += dv1 * dx1
            if dim > 2:
                dx2 = xi2 - gx2[k]
                dv2 = vi2 - gv2[k]
                r2 += dx2 * dx2
                vx += dv2 * dx2
            hij = pair_h(hrule, hi_, gh[k])
            drop = (r2 >= 4.0 * hij * hij) | (r2 == 0.0)
            fw = _fw_pair(kind, dim, r2, hij)
            # Pi_ij = (-alpha c_ij mu + beta mu^2)/rho_ij with mu = h v.x/(r^2 + 0.01 h^2)
            # when approaching: as (-alpha c_ij + beta rho_ij mu') mu', mu' = mu/rho_ij, with
            # one division and no branch (mu' = 0 when receding)
            rij = 0.5 * (rhoi + gr[k])
            mu = hij * min(vx, 0.0) / ((r2 + 0.01 * hij * hij) * rij)
            pi = (-alpha * 0.5 * (ci + gc[k]) + beta * rij * mu) * mu
            mm = mi * gm[k]
            axx = sxx + ga0[k] - pi
            hv = 0.5 * pi * (fw * vx)
            p1 = p2 = 0.0
            if dim == 1:
                p0 = mm * (axx * (fw * dx0))
            elif iso:
                # sigma = -p I: the pair force is a scalar times the kernel gradient
                s = mm * axx * fw
                p0 = s * dx0
                p1 = s * dx1
                if dim == 3:
                    p2 = s * dx2
            elif dim == 2:
                g0 = fw * dx0
                g1 = fw * dx1
                ayy = syy + ga1[k] - pi
                axy = sxy + ga2[k]
                p0 = mm * (axx * g0 + axy * g1)
                p1 = mm * (axy * g0 + ayy * g1)
            else:
                g0 = fw * dx0
                g1 = fw * dx1
                g2 = fw * dx2
                ayy = syy + ga1[k] - pi
                azz = szz + ga2[k] - pi
                axy = sxy + ga3[k]
                ayz = syz + ga4[k]
                azx = szx + ga5[k]
                p0 = mm * (axx * g0 + axy * g1 + azx * g2)
                p1 = mm * (axy * g0 + ayy * g1 + ayz * g2)
                p2 = mm * (azx * g0 + ayz * g1 + azz * g2)
            o0[k] = 0.0 if drop else p0
            if dim > 1:
                o1[k] = 0.0 if drop else p1
            if dim > 2:
                o2[k] = 0.0 if drop else p2
            oh[k] = 0.0 if drop else hv
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        de = 0.0
        for k in range(nk):
            j = J[k]
            p0 = o0[k]
            hv = oh[k]
            f0 += p0
            de += gm[k] * hv
            if dim > 1:
                f1 += o1[k]
            if dim > 2:
                f2 += o2[k]
            if j < n_owned:
                B[j, 0] -= p0
                B[j, dim] += mi * hv
                if dim > 1:
                    B[j, 1] -= o1[k]
                if dim > 2:
                    B[j, 2] -= o2[k]
        B[i, 0] += f0
        B[i, dim] += de
        if dim > 1:
            B[i, 1] += f1
        if dim > 2:
            B[i, 2] += f2


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _mom_rows_1(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B):
    _mom_rows(P, offsets, idx, lo, hi, n_owned, 1, kind, hrule, alpha, beta, False, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _mom_rows_2(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B):
    _mom_rows(P, offsets, idx, lo, hi, n_owned, 2, kind, hrule, alpha, beta, False, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _mom_rows_2p(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B):
    _mom_rows(P, offsets, idx, lo, hi, n_owned, 2, kind, hrule, alpha, beta, True, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _mom_rows_3(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B):
    _mom_rows(P, offsets, idx, lo, hi, n_owned, 3, kind, hrule, alpha, beta, False, B)


@njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _mom_rows_3p(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B):
    _mom_rows(P, offsets, idx, lo, hi, n_owned, 3, kind, hrule, alpha, beta, True, B)


@njit(cache=True, parallel=True, fastmath={"contract"}, error_model="numpy")
def momentum_pairs(x, v, m, rho, h, c, stress, offsets, idx, n_owned, dim, kind, hrule,
                   alpha, beta, nchunk, force, dedt, bounds=None, row_pos=None, iso=False):
    r""":func:`momentum` (plain gradient) evaluating each pair once: the pair force is
    added to ``i`` and subtracted from ``j`` (momentum conserved exactly per pair). Only
    the entries ``j > i`` of the list are used (a half list is enough). ``nchunk``
    per-thread buffers of (n_owned, dim + 1) doubles; ``bounds`` and ``row_pos`` as in
    :func:`strain_rate_pairs`. ``iso``: every stress is a pressure, ``-p I`` (an inviscid
    fluid; only ``stress[:, 0]`` is read): the pressure force, the same to round-off with
    a third (2D) or a sixth (3D) of the stress data per neighbour."""
    n = x.shape[0]
    na = 1 if (dim == 1 or iso) else (3 if dim == 2 else 6)
    a0 = 2 * dim + 4
    P = np.empty((n, a0 + na))
    pos = np.arange(n) if row_pos is None else row_pos
    for j in prange(n):          # rows in order (sequential reads), one scattered write
        q = pos[j]
        for k in range(dim):
            P[q, k] = x[j, k]
            P[q, dim + k] = v[j, k]
        P[q, 2 * dim] = h[j]
        P[q, 2 * dim + 1] = c[j]
        P[q, 2 * dim + 2] = rho[j]
        P[q, 2 * dim + 3] = m[j]
        rj2 = 1.0 / (rho[j] * rho[j])
        if dim == 1 or iso:
            P[q, a0] = stress[j, 0] * rj2
        elif dim == 2:
            P[q, a0] = stress[j, 0] * rj2
            P[q, a0 + 1] = stress[j, 1] * rj2
            P[q, a0 + 2] = stress[j, 3] * rj2
        else:
            for k in range(6):
                P[q, a0 + k] = stress[j, k] * rj2
    if bounds is None:
        bnd = pair_chunks(offsets, idx, n_owned, nchunk)
    else:
        bnd = bounds
    nb = dim + 1
    buf = np.empty((nchunk, n_owned, nb))
    for t in prange(nchunk):
        B = buf[t]
        for i in range(bnd[t], n_owned):
            for k in range(nb):
                B[i, k] = 0.0
        lo, hi = bnd[t], bnd[t + 1]
        if dim == 1:
            _mom_rows_1(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B)
        elif dim == 2 and iso:
            _mom_rows_2p(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B)
        elif dim == 2:
            _mom_rows_2(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B)
        elif iso:
            _mom_rows_3p(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B)
        else:
            _mom_rows_3(P, offsets, idx, lo, hi, n_owned, kind, hrule, alpha, beta, B)
    for r in prange(n_owned):
        i = pos[r]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for t in range(nchunk):
            if bnd[t] > i:
                break
            a0 += buf[t, i, 0]
            a3 += buf[t, i, dim]
            if dim > 1:
                a1 += buf[t, i, 1]
            if dim > 2:
                a2 += buf[t, i, 2]
        force[r, 0] = a0
        if dim > 1:
            force[r, 1] = a1
        if dim > 2:
            force[r, 2] = a2
        dedt[r] = a3


@njit(cache=True, parallel=True)
def half_list(offsets, idx):
    """The entries ``j > i`` of every row of a CSR list (query ``i`` = source ``i``): the
    input of the pair-once loops, half the index traffic of the full list.

    Returns ``(offsets, idx)`` of the half list (int64, int32)."""
    nq = offsets.shape[0] - 1
    cnt = np.zeros(nq + 1, dtype=np.int64)
    for i in prange(nq):
        c = 0
        for p in range(offsets[i], offsets[i + 1]):
            if idx[p] > i:
                c += 1
        cnt[i + 1] = c
    for i in range(nq):
        cnt[i + 1] += cnt[i]
    out = np.empty(cnt[nq], dtype=np.int32)
    for i in prange(nq):
        q = cnt[i]
        for p in range(offsets[i], offsets[i + 1]):
            if idx[p] > i:
                out[q] = idx[p]
                q += 1
    return cnt, out


@njit(cache=True, parallel=True)
def ghost_stress(stress, src, A, dim, out):
    """Voigt stress of mirror ghosts, ``A sigma_src A^T`` (A the dim x dim mirror map).

    Args:
        stress: (n, 6) Voigt stress of the owned particles, Pa.
        src: (ng,) source particle of every ghost.
        A: (ng, dim, dim) the reflection of every ghost.
        dim: space dimension.
        out: (ng, 6) output, Pa.
    """
    for g in prange(src.shape[0]):
        s = stress[src[g]]
        t = np.empty((3, 3))
        t[0, 0], t[1, 1], t[2, 2] = s[0], s[1], s[2]
        t[0, 1] = t[1, 0] = s[3]
        t[1, 2] = t[2, 1] = s[4]
        t[0, 2] = t[2, 0] = s[5]
        B = np.eye(3)
        for a in range(dim):
            for b in range(dim):
                B[a, b] = A[g, a, b]
        r = np.zeros((3, 3))
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for k in range(3):
                    for m in range(3):
                        acc += B[a, k] * t[k, m] * B[b, m]
                r[a, b] = acc
        out[g, 0], out[g, 1], out[g, 2] = r[0, 0], r[1, 1], r[2, 2]
        out[g, 3], out[g, 4], out[g, 5] = r[0, 1], r[1, 2], r[0, 2]


# ---------------------------------------------------------------------------------------
# per-particle glue of a step: one pass each instead of several NumPy temporaries, in
# parallel where a pass touches every particle (on the 2D dam break the serial glue was a
# tenth of a 2-thread step once the pair loops were vectorised: drift, heat and gravity in
# parallel took it 0.12 -> 0.07 ms); the short searches stay serial
# ---------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def half_step_positions(x, v, dt, out):
    """``out = x - dt/2 v`` (m): the positions at the half step."""
    d = x.shape[1]
    for i in prange(x.shape[0]):
        for k in range(d):
            out[i, k] = x[i, k] - 0.5 * dt * v[i, k]


@njit(cache=True, parallel=True)
def verlet_valid(x, x_build, h, h_build, skin):
    """True while a Verlet list built at ``x_build`` with ``2 h_ij (1 + skin)`` still holds
    every pair within ``2 h_ij``: every particle satisfies
    ``|x - x_build| + 2 max(h - h_build, 0) <= skin h_build``.

    Why that suffices (for both pair rules, ``h_ij`` the mean or the max of ``h_i, h_j``):
    a pair's distance shrank by at most ``d_i + d_j`` (the two displacements) and its
    ``2 h_ij`` grew by at most ``2 max(g_i, g_j) <= 2 g_i + 2 g_j`` (``g`` the growth of
    h, >= 0), so a pair within ``2 h_ij`` now was within ``2 h_ij^build + d_i + d_j + 2 g_i
    + 2 g_j <= 2 h_ij^build + skin (h_i^build + h_j^build) <= 2 h_ij^build (1 + skin)`` at
    the build. With a constant h a particle may move ``skin h`` (the whole skin, shared by
    the two particles of a pair) before a rebuild. Mirror ghosts move with their sources
    and the halo is built with the list's reach, so the same bound covers their pairs.
    """
    n = x.shape[0]
    d = x.shape[1]
    bad = 0
    for i in prange(n):
        r2 = 0.0
        for k in range(d):
            dx = x[i, k] - x_build[i, k]
            r2 += dx * dx
        hb = h_build[i]
        dh = h[i] - hb
        # written so that a NaN position or h counts as moved (the rebuild then reports it)
        if not (np.sqrt(r2) + 2.0 * max(dh, 0.0) <= skin * hb and dh == dh):
            bad += 1
    return bad == 0


@njit(cache=True, parallel=True)
def first_nonfinite(a):
    """The first row of ``a`` (1D, or 2D by rows) with a non-finite entry, -1 if none.

    Each of 64 blocks first counts its non-finite entries in one branch-free pass (which
    vectorises), and only a block that has some is searched row by row."""
    n = a.shape[0]
    if n == 0 or a.size == 0:     # (reshape(0, -1) divides by zero under parallel=True)
        return -1
    f = a.reshape(n, -1)
    flat = a.reshape(-1)
    k = f.shape[1]
    nb = 64
    size = (n + nb - 1) // nb
    first = np.full(nb, -1, dtype=np.int64)
    for b in prange(nb):
        lo = b * size
        hi = min((b + 1) * size, n)
        cnt = 0
        for q in range(lo * k, hi * k):
            y = flat[q]
            cnt += 1 if y - y != 0.0 else 0      # NaN and +-inf; no branch
        if cnt == 0:
            continue
        for i in range(lo, hi):
            bad = False
            for c in range(k):
                if not np.isfinite(f[i, c]):
                    bad = True
            if bad:
                first[b] = i
                break
    for b in range(nb):
        if first[b] >= 0:
            return first[b]
    return -1


@njit(cache=True, parallel=True)
def continuity_step(rho, drho, dt, n):
    """``rho[:n] += dt drho[:n]`` (kg/m^3); returns whether every new density is finite
    and positive (one pass instead of an update and two checks)."""
    bad = 0
    for i in prange(n):
        r = rho[i] + dt * drho[i]
        rho[i] = r
        bad += 0 if r > 0.0 and np.isfinite(r) else 1
    return bad == 0


@njit(cache=True)
def first_outside(x, n, lo, hi):
    """The first of the rows ``x[:n]`` (n, d) outside the box ``[lo, hi]`` (or not finite:
    NaN compares false), -1 if none."""
    d = x.shape[1]
    for i in range(n):
        for c in range(d):
            if not (lo[c] <= x[i, c] <= hi[c]):
                return i
    return -1


@njit(cache=True)
def first_nonpositive(a):
    """The first index with ``a[i] <= 0`` (or NaN), -1 if none."""
    for i in range(a.shape[0]):
        if not a[i] > 0.0:
            return i
    return -1


@njit(cache=True, parallel=True)
def add_body_force(force, m, g, n):
    """``force[i] += m_i g`` for the rows ``i < n`` (gravity), N."""
    d = force.shape[1]
    for i in prange(n):
        for k in range(d):
            force[i, k] += m[i] * g[k]


@njit(cache=True, parallel=True)
def kick(force, m, a, v, dt, n):
    """``a = f/m`` and ``v += dt a`` for the rows ``i < n`` (m/s^2, m/s)."""
    d = force.shape[1]
    for i in prange(n):
        for k in range(d):
            ak = force[i, k] / m[i]
            a[i, k] = ak
            v[i, k] += dt * ak


@njit(cache=True, parallel=True)
def drift(x, vx, m, g, dt, n):
    """``x += dt vx`` for the rows ``i < n``; returns the work of the body force ``g``
    (m/s^2) over the move, ``sum_i m_i g . dx_i`` (J)."""
    d = x.shape[1]
    w = 0.0
    for i in prange(n):
        wi = 0.0
        for k in range(d):
            dx = dt * vx[i, k]
            x[i, k] += dx
            wi += g[k] * dx
        w += m[i] * wi
    return w


@njit(cache=True, parallel=True)
def heat(e, dedt, m, dt, n):
    """``e += dt dedt`` (J/kg) for the rows ``i < n``; returns ``dt sum_i m_i dedt_i`` (J)."""
    w = 0.0
    for i in prange(n):
        e[i] += dt * dedt[i]
        w += m[i] * dedt[i]
    return dt * w


@njit(cache=True)
def prescribe_rows(v, rows, val):
    """``v[rows, c] = val[c]`` for every component ``c`` whose ``val[c]`` is not NaN
    (a prescribed velocity, m/s; NaN leaves the component free)."""
    d = v.shape[1]
    for k in range(rows.shape[0]):
        i = rows[k]
        for c in range(d):
            if not np.isnan(val[c]):
                v[i, c] = val[c]
