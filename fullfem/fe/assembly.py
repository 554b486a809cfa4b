"""Sparse assembly with a CSR pattern built once per mesh and dof map.

The pattern (``indptr``, ``indices``) lives on equations (see :mod:`fullfem.fe.dofs`);
``elem_map[e, r, c]`` is the position in ``data`` of element e's entry (r, c)
(element dof r = 3 a + i). Every Newton iteration the element kernel adds each element
matrix straight into ``data`` (:func:`fullfem.fe.element.element_scatter_loop`): the elements
are cut into contiguous chunks, coloured so that chunks of one colour share no node and no
rigid-section equation (:func:`scatter_chunks`); the chunks of a colour run in parallel
without races, each in element order (cache locality of ``data``). No COO build and sort,
no element-matrix buffer.

Examples
--------
>>> import numpy as np
>>> from fullfem.mesh.hexmesh import block_mesh
>>> m = block_mesh(1, 1, 2, 1, 1, 2)
>>> nd2eq = np.arange(3 * m.n_nodes)
>>> pat = SparsityPattern(m.hexes, nd2eq, nd2eq.size)
>>> pat.nnz          # node pairs sharing an element: 4*8*2 + 4*12 = 112, x 9
1008
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _csr_of_groups(group, n_groups):
    """CSR listing, for each group id g, the items i with group[i] == g."""
    ptr = np.zeros(n_groups + 1, np.int64)
    for i in range(group.size):
        ptr[group[i] + 1] += 1
    for g in range(n_groups):
        ptr[g + 1] += ptr[g]
    fill = ptr[:-1].copy()
    items = np.empty(group.size, np.int64)
    for i in range(group.size):
        g = group[i]
        items[fill[g]] = i
        fill[g] += 1
    return ptr, items


@njit(cache=True)
def _pattern(conn, nd2eq, neq, n_nodes):
    """Row pointers and column indices (unsorted within a row) of the equation-level stiffness
    pattern (:class:`SparsityPattern` sorts them: numba's sort would add a second of compile)."""
    # node -> elements
    n2e_ptr, n2e = _csr_of_groups(conn.ravel(), n_nodes)
    # equation -> node dofs
    q2d_ptr, q2d = _csr_of_groups(nd2eq, neq)
    marker = np.full(neq, -1, np.int64)
    nmark = np.full(n_nodes, -1, np.int64)
    counts = np.zeros(neq + 1, np.int64)
    for sweep in range(2):
        if sweep == 1:
            for r in range(neq):
                counts[r + 1] += counts[r]
            indices = np.empty(counts[neq], np.int64)
            marker[:] = -1
            nmark[:] = -1
        else:
            indices = np.empty(0, np.int64)
        for r in range(neq):
            pos = counts[r] if sweep == 1 else 0
            nn = 0
            for t in range(q2d_ptr[r], q2d_ptr[r + 1]):
                node = q2d[t] // 3
                for s in range(n2e_ptr[node], n2e_ptr[node + 1]):
                    e = n2e[s] // 8
                    for a in range(8):
                        nb = conn[e, a]
                        if nmark[nb] == r:
                            continue
                        nmark[nb] = r
                        for c in range(3):
                            col = nd2eq[3 * nb + c]
                            if marker[col] != r:
                                marker[col] = r
                                if sweep == 1:
                                    indices[pos] = col
                                    pos += 1
                                else:
                                    nn += 1
            if sweep == 0:
                counts[r + 1] = nn
            # reset node marks for this row lazily: nmark compares with r
    return counts, indices


@njit(cache=True)
def _elem_map(conn, nd2eq, indptr, indices, out):
    """out[e, r, c] = data position of (eq(dof r), eq(dof c)) by binary search."""
    m = conn.shape[0]
    eqs = np.empty(24, np.int64)
    for e in range(m):
        for a in range(8):
            for i in range(3):
                eqs[3 * a + i] = nd2eq[3 * conn[e, a] + i]
        for r in range(24):
            row = eqs[r]
            lo0 = indptr[row]
            hi0 = indptr[row + 1]
            for c in range(24):
                col = eqs[c]
                lo = lo0
                hi = hi0 - 1
                while lo < hi:
                    mid = (lo + hi) // 2
                    if indices[mid] < col:
                        lo = mid + 1
                    else:
                        hi = mid
                out[e, r, c] = lo


def scatter_chunks(conn, n_nodes, shared_eq=None, n_chunks=16):
    """Element chunks and their colouring for :func:`fullfem.fe.element.element_scatter_loop`.

    The elements are cut, in their order, into ``n_chunks`` contiguous ranges; two chunks
    conflict where they share a node or an equation of ``shared_eq`` (element -> equations of
    several nodes, e.g. a rigid section's, as an (m, k) array, -1 padded), and are coloured
    greedily so that chunks of one colour never write the same matrix entry. Element orders
    with locality (layers, as every mesh generator here makes) give two or three colours.

    Returns ``(chunk_ptr, chunks, colour_ptr)``: chunk c holds elements
    ``chunk_ptr[c]:chunk_ptr[c + 1]``; ``chunks[colour_ptr[g]:colour_ptr[g + 1]]`` are those of
    colour g.

    >>> from fullfem.mesh.hexmesh import block_mesh
    >>> m = block_mesh(1, 1, 4, 2, 2, 8)                  # 8 layers of 4 elements
    >>> ptr, chunks, cptr = scatter_chunks(m.hexes, m.n_nodes, n_chunks=4)
    >>> ptr.tolist(), chunks.tolist(), cptr.tolist()      # slabs of two layers, alternating
    ([0, 8, 16, 24, 32], [0, 2, 1, 3], [0, 2, 4])
    """
    conn = np.asarray(conn, np.int64)
    m = conn.shape[0]
    n_chunks = max(1, min(int(n_chunks), m))
    chunk_ptr = np.linspace(0, m, n_chunks + 1).round().astype(np.int64)
    chunk_of = np.repeat(np.arange(n_chunks), np.diff(chunk_ptr))
    res = conn
    if shared_eq is not None and shared_eq.size:
        res = np.hstack([conn, np.where(shared_eq >= 0, n_nodes + shared_eq, -1)])
    pairs = np.unique(res * n_chunks + chunk_of[:, None])
    pairs = pairs[pairs >= 0]
    r, c = pairs // n_chunks, pairs % n_chunks
    colour = np.full(n_chunks, -1, np.int64)
    by_chunk = np.argsort(c, kind="stable")
    ptr = np.searchsorted(c[by_chunk], np.arange(n_chunks + 1))
    for ch in range(n_chunks):
        mine = r[by_chunk[ptr[ch]:ptr[ch + 1]]]
        near = np.unique(c[np.isin(r, mine)])
        used = set(colour[near[near != ch]].tolist())
        colour[ch] = next(k for k in range(n_chunks + 1) if k not in used)
    chunks = np.argsort(colour, kind="stable").astype(np.int64)
    colour_ptr = np.searchsorted(colour[chunks], np.arange(colour.max() + 2)).astype(np.int64)
    return chunk_ptr, chunks, colour_ptr


def residual_chunks(n_elements: int, n_tasks: int, lanes: int):
    """Chunks of one colour for a residual-only :func:`fullfem.fe.element.element_scatter_loop`:
    ``n_tasks`` contiguous ranges of whole groups of ``lanes`` elements (the last one partial),
    as ``(chunk_ptr, chunks, colour_ptr)`` of :func:`scatter_chunks`.

    >>> [a.tolist() for a in residual_chunks(100, 3, 32)]
    [[0, 32, 64, 100], [0, 1, 2], [0, 3]]
    """
    n_groups = -(-int(n_elements) // int(lanes))
    n_tasks = max(1, min(int(n_tasks), n_groups))
    groups = np.arange(n_tasks + 1, dtype=np.int64) * n_groups // n_tasks
    chunk_ptr = np.minimum(groups * lanes, n_elements).astype(np.int64)
    return chunk_ptr, np.arange(n_tasks, dtype=np.int64), np.array([0, n_tasks], np.int64)


@njit(cache=True)
def scatter_vector(fe, conn, f_node):
    """Nodal forces f_node (n,3) = sum of element vectors fe (m,24)."""
    f_node[:, :] = 0.0
    for e in range(conn.shape[0]):
        for a in range(8):
            nd = conn[e, a]
            for i in range(3):
                f_node[nd, i] += fe[e, 3 * a + i]


def _sort_rows(indptr, indices):
    """Sort the column indices of every CSR row in place (scipy's per-row sort)."""
    import scipy.sparse as sp
    a = sp.csr_matrix((np.zeros(indices.size, np.int8), indices, indptr), shape=(indptr.size - 1, indptr.size - 1))
    a.has_sorted_indices = False
    a.sort_indices()
    indices[:] = a.indices


class SparsityPattern:
    """CSR pattern of the equation-level stiffness and the element -> data map.

    Parameters
    ----------
    conn : (m, 8) element node ids
    nd2eq : (3 n,) equation of every node dof (node-major, 3 node + component)
    neq : number of equations
    """

    def __init__(self, conn, nd2eq, neq):
        conn = np.ascontiguousarray(conn, dtype=np.int64)
        nd2eq = np.ascontiguousarray(nd2eq, dtype=np.int64)
        self.neq = int(neq)
        self.indptr, self.indices = _pattern(conn, nd2eq, self.neq, nd2eq.size // 3)
        if self.indices.size >= 2 ** 31:
            raise MemoryError(f"stiffness pattern has {self.indices.size} entries (> 2^31)")
        _sort_rows(self.indptr, self.indices)
        self.elem_map = np.empty((conn.shape[0], 24, 24), np.int32)
        _elem_map(conn, nd2eq, self.indptr, self.indices, self.elem_map)
        self.indices32 = self.indices.astype(np.int32)
        self.indptr32 = self.indptr.astype(np.int32)

    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    def matrix(self, data):
        """A scipy CSR matrix sharing ``data`` (length nnz)."""
        import scipy.sparse as sp
        return sp.csr_matrix((data, self.indices32, self.indptr32), shape=(self.neq, self.neq))

    def submatrix_map(self, rows, cols=None):
        """Pattern of ``K[rows][:, cols]`` (cols default rows) and the positions in ``data`` of its entries.

        Returns ``(indptr, indices, take)`` with ``sub.data = data[take]``.
        """
        cols = rows if cols is None else cols
        import scipy.sparse as sp
        pos = sp.csr_matrix((np.arange(1, self.nnz + 1, dtype=np.float64), self.indices32, self.indptr32),
                            shape=(self.neq, self.neq))
        sub = pos[rows][:, cols].tocsr()
        sub.sort_indices()
        return sub.indptr, sub.indices, (sub.data - 1).astype(np.int64)


ZERO_FILL_PARTS = 64        # parts of :func:`zero_fill` (threads take them in turn)


@njit(parallel=True, cache=True)
def zero_fill(buf):
    """``buf[:] = 0`` in parallel, in :data:`ZERO_FILL_PARTS` contiguous parts: the tangent buffer
    is refilled before every assembly (the source bundle's 47 MB), and one thread's memset does
    not saturate the memory bus (20 x 20 x 52 block, 5.1M entries, 2 threads: 1.9-2.2 ms against
    numpy's 4.6-4.7 ms).

    Examples
    --------
    >>> b = np.ones(5); zero_fill(b); b.tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0]
    """
    n = buf.size
    for t in prange(ZERO_FILL_PARTS):
        buf[n * t // ZERO_FILL_PARTS:n * (t + 1) // ZERO_FILL_PARTS] = 0.0
