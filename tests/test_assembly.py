"""Sparse pattern + scatter-map assembly against a dense reference assembly."""
import numpy as np
import pytest
import scipy.sparse as sp

from febkit.solver.assembly import PrescribedEquations, SparsePattern, assemble_vector


def hex_mesh(nx, ny, nz):
    idx = np.arange((nx + 1) * (ny + 1) * (nz + 1)).reshape(nz + 1, ny + 1, nx + 1)
    c = np.stack([idx[:-1, :-1, :-1], idx[:-1, :-1, 1:], idx[:-1, 1:, 1:], idx[:-1, 1:, :-1],
                  idx[1:, :-1, :-1], idx[1:, :-1, 1:], idx[1:, 1:, 1:], idx[1:, 1:, :-1]],
                 -1).reshape(-1, 8)
    return c, idx.size


def equation_ids(nnodes, rng, p_fixed=0.2, ndpn=3):
    """FEBio-style numbering: node by node, dof by dof; fixed -> -1."""
    fixed = rng.random((nnodes, ndpn)) < p_fixed
    ID = np.full((nnodes, ndpn), -1)
    ID[~fixed] = np.arange((~fixed).sum())
    return ID, int((~fixed).sum())


def dense_assembly(n, blocks, kes, pairs=()):
    D = np.zeros((n, n))
    for lm, Ke in zip(blocks, kes):
        for e in range(len(lm)):
            ok = lm[e] >= 0
            # np.add.at: an element may hold the same equation twice (degenerate elements)
            np.add.at(D, np.ix_(lm[e][ok], lm[e][ok]), Ke[e][np.ix_(ok, ok)])
    return D


def dense_structure(n, blocks, pairs=None):
    S = np.zeros((n, n), bool)
    for lm in blocks:
        for e in range(len(lm)):
            ok = lm[e][lm[e] >= 0]
            S[np.ix_(ok, ok)] = True
    if pairs is not None:
        S[pairs[0], pairs[1]] = True
    S[np.arange(n), np.arange(n)] = True
    return S


def check_canonical(P):
    A = P.csr(np.arange(P.nnz, dtype=float) + 1)
    assert A.has_canonical_format
    B = A.copy()
    B.sum_duplicates()
    B.sort_indices()
    np.testing.assert_array_equal(B.indices, A.indices)
    np.testing.assert_array_equal(B.data, A.data)  # nothing reordered or merged


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("layout", ["node", "shuffled"])
def test_matrix_equals_dense_reference(seed, layout):
    rng = np.random.default_rng(seed)
    c, nn = hex_mesh(3, 2, 2)
    c2 = rng.integers(0, nn, size=(7, 4))  # a second block: 4-node elements anywhere
    ID, n = equation_ids(nn, rng)
    lm1 = ID[c].reshape(len(c), -1)
    lm2 = ID[c2].reshape(len(c2), -1)
    if layout == "shuffled":  # not node-structured -> generic path, same result
        lm1 = lm1[:, rng.permutation(lm1.shape[1])]
    P = SparsePattern.from_elements([lm1, lm2], n=n)
    assert P.dofs_per_node == (3 if layout == "node" else 1)
    K1 = rng.standard_normal((len(lm1), 24, 24))
    K2 = rng.standard_normal((len(lm2), 12, 12))
    data = P.assemble_matrix(0, K1)
    P.assemble_matrix(1, K2, out=data)
    np.testing.assert_allclose(P.csr(data).toarray(), dense_assembly(n, [lm1, lm2], [K1, K2]),
                               atol=1e-12)
    # structure: exactly the coupled entries plus the diagonal
    S = P.csr(np.ones(P.nnz)).toarray() != 0
    np.testing.assert_array_equal(S, dense_structure(n, [lm1, lm2]))
    check_canonical(P)


@pytest.mark.parametrize("grow", [False, True])
def test_int32_maps_by_default_same_matrix_as_int64(grow):
    """The scatter maps are int32 by default (half the memory of int64; the same speed) and
    stay int32 when the pattern grows (union) or takes new blocks (with_blocks); the matrix
    is the same as with int64 maps."""
    rng = np.random.default_rng(4)
    c, nn = hex_mesh(3, 3, 2)
    ID, n = equation_ids(nn, rng)
    lm = ID[c].reshape(len(c), -1)
    P32 = SparsePattern.from_elements([lm], n=n)
    P64 = SparsePattern.from_elements([lm], n=n, index_dtype=np.int64)
    extra = rng.integers(-1, n, size=(5, 6))          # contact-like blocks, new couplings
    if grow:
        P32, P64 = P32.union([extra]), P64.union([extra])
        assert P32.with_blocks(1, [extra]).scatter_map(1).dtype == np.int32
    assert all(P32.scatter_map(k).dtype == np.int32 for k in range(1 + grow))
    assert P64.scatter_map(0).dtype == np.int64
    K = rng.standard_normal((len(lm), 24, 24))
    d32, d64 = P32.assemble_matrix(0, K), P64.assemble_matrix(0, K)
    if grow:
        Kx = rng.standard_normal((len(extra), 6, 6))
        P32.assemble_matrix(1, Kx, out=d32)
        P64.assemble_matrix(1, Kx, out=d64)
    np.testing.assert_array_equal(P32.indptr, P64.indptr)
    np.testing.assert_array_equal(d32, d64)


def test_uncoupled_equations_get_a_diagonal():
    rng = np.random.default_rng(5)
    c, nn = hex_mesh(2, 1, 1)
    ID, n = equation_ids(nn, rng, 0.0)
    lm = ID[c].reshape(len(c), -1)
    P = SparsePattern.from_elements([lm], n=n + 4)  # 4 extra equations (e.g. rigid body dofs)
    assert P.n == n + 4
    assert len(P.diagonal_index) == n + 4
    d = P.zeros()
    d[P.diagonal_index] = 1.0
    np.testing.assert_array_equal(P.csr(d).diagonal(), 1.0)


def test_pairs_and_union_remap_keeps_values():
    rng = np.random.default_rng(3)
    c, nn = hex_mesh(3, 3, 1)
    ID, n = equation_ids(nn, rng)
    lm = ID[c].reshape(len(c), -1)
    P0 = SparsePattern.from_elements([lm], n=n)
    Ke = rng.standard_normal((len(lm), 24, 24))
    # contact-like extra block coupling arbitrary equations, plus loose pairs
    lmc = rng.integers(-1, n, size=(6, 9))
    Kc = rng.standard_normal((6, 9, 9))
    pr = rng.integers(0, n, 20), rng.integers(0, n, 20)
    P1 = P0.union(blocks=[lmc], pairs=pr)
    assert P1.nblocks == 2
    d = P1.assemble_matrix(0, Ke)
    P1.assemble_matrix(1, Kc, out=d)
    np.testing.assert_allclose(P1.csr(d).toarray(), dense_assembly(n, [lm, lmc], [Ke, Kc]),
                               atol=1e-12)
    S = P1.csr(np.ones(P1.nnz)).toarray() != 0
    np.testing.assert_array_equal(S, dense_structure(n, [lm, lmc], pr))
    check_canonical(P1)
    # the base pattern is unchanged and still works
    np.testing.assert_allclose(P0.csr(P0.assemble_matrix(0, Ke)).toarray(),
                               dense_assembly(n, [lm], [Ke]), atol=1e-12)
    # loose entries
    v = rng.standard_normal(20)
    dd = P1.assemble_pairs(pr[0], pr[1], v)
    ref = np.zeros((n, n))
    np.add.at(ref, pr, v)
    np.testing.assert_allclose(P1.csr(dd).toarray(), ref)


def test_pairs_in_from_elements_and_upper():
    rng = np.random.default_rng(4)
    c, nn = hex_mesh(2, 2, 2)
    ID, n = equation_ids(nn, rng)
    lm = ID[c].reshape(len(c), -1)
    pr = (np.array([0, n - 1]), np.array([n - 1, 0]))
    P = SparsePattern.from_elements([lm], n=n, pairs=pr)
    Ke = rng.standard_normal((len(lm), 24, 24))
    Ke = Ke + Ke.transpose(0, 2, 1)
    d = P.assemble_matrix(0, Ke)
    K = P.csr(d)
    U = P.upper(d)
    np.testing.assert_allclose(U.toarray(), np.triu(K.toarray()))
    assert U.has_sorted_indices
    # the upper pattern arrays are cached (same objects -> no re-analysis in the solver)
    U2 = P.upper(d * 2)
    assert U2.indices is U.indices and U2.indptr is U.indptr


def test_assemble_vector():
    rng = np.random.default_rng(6)
    lm = np.array([[0, 1, -1], [1, 2, 3]])
    fe = rng.standard_normal((2, 3))
    R = assemble_vector(lm, fe, 5)
    ref = np.zeros(5)
    ref[[0, 1]] += fe[0, :2]
    ref[[1, 2, 3]] += fe[1]
    np.testing.assert_allclose(R, ref)


def test_prescribed_equations_move_coupling_to_rhs():
    rng = np.random.default_rng(7)
    c, nn = hex_mesh(2, 1, 1)
    ID, n = equation_ids(nn, rng, 0.1)
    lm = ID[c].reshape(len(c), -1)
    P = SparsePattern.from_elements([lm], n=n)
    Ke = rng.standard_normal((len(lm), 24, 24))
    d = P.assemble_matrix(0, Ke)
    K = P.csr(d).toarray()
    presc = np.array([2, 5, 11])
    du = np.zeros(n)
    du[presc] = rng.standard_normal(3)
    pe = PrescribedEquations(P, presc)
    Fd = pe.apply(d, du)
    free = np.setdiff1d(np.arange(n), presc)
    ref = np.zeros(n)
    ref[free] = -K[np.ix_(free, presc)] @ du[presc]
    np.testing.assert_allclose(Fd, ref, atol=1e-12)
    Kp = P.csr(d).toarray()
    Kref = K.copy()
    Kref[presc, :] = 0
    Kref[:, presc] = 0
    Kref[presc, presc] = 1
    np.testing.assert_allclose(Kp, Kref)


def test_bad_lm_is_rejected():
    with pytest.raises(ValueError):
        SparsePattern.from_elements([np.array([[0, 5]])], n=3)
    with pytest.raises(ValueError):
        SparsePattern.from_elements([np.array([[0, 1]])]).assemble_matrix(0, np.ones((2, 2, 2)))


def test_pattern_build_is_fast_enough():
    # 27k hex8 (~90k dof): the full-size target is <= 1.5 s for 100k elements on an idle machine
    c, nn = hex_mesh(30, 30, 30)
    lm = (3 * c[:, :, None] + np.arange(3)).reshape(len(c), 24)
    import time
    t0 = time.process_time()
    P = SparsePattern.from_elements([lm])
    t = time.process_time() - t0
    assert P.dofs_per_node == 3
    assert P.nnz == sp.csr_matrix(P.csr(np.ones(P.nnz))).nnz
    assert t < 5.0


def _kernels_or_skip():
    from febkit.mechanics import kernels
    if not kernels.available():
        pytest.skip("numba kernels not available")
    return kernels


def test_chunk_colors_never_share_an_equation():
    kernels = _kernels_or_skip()
    rng = np.random.default_rng(3)
    conn, nn = hex_mesh(18, 16, 15)
    ID, n = equation_ids(nn, rng)
    lm = ID[conn].reshape(len(conn), -1)
    for chunk in (1, 50):
        ch, order, starts = kernels.element_colors(lm, chunk=chunk)
        nch = -(-len(lm) // ch)
        assert ch == chunk and sorted(order) == list(range(nch))
        if chunk == 1:
            assert 8 <= len(starts) - 1 <= 27            # a structured hex mesh: 8..27 colours
        for c in range(len(starts) - 1):
            chunks = order[starts[c]:starts[c + 1]]
            seen = set()
            for k in chunks:                             # chunks of one colour: disjoint eqs
                eqs = lm[k * ch:(k + 1) * ch]
                eqs = set(eqs[eqs >= 0].tolist())
                assert not (eqs & seen)
                seen |= eqs


@pytest.mark.parametrize("subset", [False, True])
def test_parallel_coloured_scatter_equals_bincount(subset):
    """Blocks above PARALLEL_MIN_ELEMENTS are scattered by colour in parallel; same sums as
    the bincount reference (also for a row subset of a larger Ke array, as the solver passes
    the elements without rigid nodes)."""
    _kernels_or_skip()
    rng = np.random.default_rng(4)
    conn, nn = hex_mesh(18, 16, 15)                      # 4320 elements
    ID, n = equation_ids(nn, rng)
    lm = ID[conn].reshape(len(conn), -1)
    Ke = rng.standard_normal((len(lm) + 7, 24, 24))
    rows = rng.permutation(len(Ke))[:len(lm)] if subset else None
    P = SparsePattern.from_elements([lm], n=n)
    assert len(lm) >= P.PARALLEL_MIN_ELEMENTS
    Kb = Ke[rows] if subset else Ke[:len(lm)]
    ref = np.bincount(P.scatter_map(0).ravel(), weights=Kb.ravel(),
                      minlength=P.nnz + 1)[:P.nnz]
    got = P.assemble_matrix(0, Ke if subset else Kb, rows=rows)
    assert P._colors[0] is not None                     # the coloured path ran
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_with_blocks_keeps_the_structure_or_says_none():
    """The solver's growing contact pattern: couplings already in the structure are mapped
    into the very same indptr/indices arrays (the linear solver keeps its analysis);
    a missing coupling gives None, and union then adds it."""
    conn, nn = hex_mesh(3, 2, 2)
    ID, n = equation_ids(nn, np.random.default_rng(5), p_fixed=0.0)
    lm = ID[conn].reshape(len(conn), -1)
    P = SparsePattern.from_elements([lm], n=n)
    inside = np.array([[0, 1, 2, -1]])                # couplings of element 0: present
    outside = np.array([[ID[0, 0], ID[-1, 0]]])       # opposite corners: absent
    Q = P.with_blocks(1, [inside])
    assert Q is not None and Q.indptr is P.indptr and Q.indices is P.indices
    Ke = np.arange(16.0).reshape(1, 4, 4)
    d = Q.assemble_matrix(0, np.ones((len(lm), 24, 24)))
    Q.assemble_matrix(1, Ke, out=d)
    D = dense_assembly(n, [lm, inside], [np.ones((len(lm), 24, 24)), Ke])
    np.testing.assert_allclose(Q.csr(d).toarray(), D)
    assert P.with_blocks(1, [outside]) is None
    U = P.with_blocks(1).union([outside])
    assert U.nblocks == 2 and U.nnz == P.nnz + 2
    assert U.with_blocks(1, [outside]).indices is U.indices


def test_with_blocks_compiled_lookup_equals_the_numpy_one(monkeypatch):
    """The compiled per-row lookup of contact couplings gives the numpy path's maps (negative
    equations → the dump slot) and the same None for a missing coupling."""
    from febkit.mechanics import kernels
    if not kernels.available():
        pytest.skip("numba kernels not available")
    conn, nn = hex_mesh(4, 3, 2)
    rng = np.random.default_rng(11)
    ID, n = equation_ids(nn, rng, p_fixed=0.2)
    lm = ID[conn].reshape(len(conn), -1)
    P = SparsePattern.from_elements([lm], n=n)
    blocks = [lm[rng.integers(0, len(lm), 7)][:, rng.permutation(24)[:10]] for _ in range(3)]
    present = P.csr(P.zeros() + 1.0).toarray() != 0
    r, c = np.argwhere(~present)[0]                    # two equations not coupled
    outside = np.array([[r, c]])
    Q = P.with_blocks(1, blocks)
    assert Q is not None and P.with_blocks(1, blocks + [outside]) is None
    monkeypatch.setattr(kernels, "available", lambda: False)
    R = P.with_blocks(1, blocks)
    assert P.with_blocks(1, blocks + [outside]) is None
    for k in range(1, 4):
        assert (Q.scatter_map(k) == R.scatter_map(k)).all()
        assert Q.scatter_map(k).dtype == R.scatter_map(k).dtype
    assert (Q.scatter_map(1) == P.nnz).any()           # some equations were negative


@pytest.mark.parametrize("compiled", [True, False])
def test_missing_couplings_grow_the_structure_as_a_union_of_the_blocks(monkeypatch, compiled):
    """The solver adds only the couplings a contact block lacks: the grown structure equals
    the union with the whole blocks, and the blocks then map into it."""
    from febkit.mechanics import kernels
    if compiled and not kernels.available():
        pytest.skip("numba kernels not available")
    if not compiled:
        monkeypatch.setattr(kernels, "available", lambda: False)
    conn, nn = hex_mesh(4, 3, 2)
    rng = np.random.default_rng(3)
    ID, n = equation_ids(nn, rng, p_fixed=0.2)
    lm = ID[conn].reshape(len(conn), -1)
    P = SparsePattern.from_elements([lm], n=n)
    blocks = [lm[rng.integers(0, len(lm), 5)][:, rng.permutation(24)[:8]] for _ in range(2)]
    present = P.csr(P.zeros() + 1.0).toarray() != 0
    far = np.argwhere(~present)[:3]
    blocks.append(np.array([[far[0, 0], far[0, 1], -1], [far[1, 0], far[2, 1], far[0, 0]]]))
    assert P.with_blocks(1, blocks) is None
    r, c = P.missing_couplings(blocks)
    keys = r * n + c
    assert len(keys) and (np.diff(keys) > 0).all() and not present[r, c].any()
    assert P.missing_couplings(blocks[:2])[0].size == 0
    G = P.with_blocks(1).union(pairs=(r, c))
    U = P.with_blocks(1).union(blocks)
    assert (G.indptr == U.indptr).all() and (G.indices == U.indices).all()
    Q = G.with_blocks(1, blocks)
    assert Q is not None and Q.indices is G.indices
    Ke = [rng.standard_normal((len(b), b.shape[1], b.shape[1])) for b in blocks]
    d = Q.zeros()
    for k, K in enumerate(Ke):
        Q.assemble_matrix(k + 1, K, out=d)
    np.testing.assert_allclose(Q.csr(d).toarray(), dense_assembly(n, blocks, Ke), atol=1e-12)


def test_with_blocks_reuses_the_positions_of_unchanged_rows():
    """A contact block whose rows mostly keep their couplings: the unchanged rows keep their
    positions, the changed ones are looked up — the maps equal a fresh lookup's, and a changed
    row with a missing coupling still gives None."""
    conn, nn = hex_mesh(4, 3, 2)
    rng = np.random.default_rng(8)
    ID, n = equation_ids(nn, rng, p_fixed=0.2)
    lm = ID[conn].reshape(len(conn), -1)
    P = SparsePattern.from_elements([lm], n=n)
    b0 = lm[rng.integers(0, len(lm), 9)][:, :12]
    Q = P.with_blocks(1, [b0])
    b1 = b0.copy()
    b1[[2, 5]] = lm[rng.integers(0, len(lm), 2)][:, 12:]
    R = Q.with_blocks(1, [b1])
    F = P.with_blocks(1, [b1])
    assert R is not None and (R.scatter_map(1) == F.scatter_map(1)).all()
    present = P.csr(P.zeros() + 1.0).toarray() != 0
    r, c = np.argwhere(~present)[0]
    b2 = b1.copy()
    b2[4, :2] = [r, c]
    assert Q.with_blocks(1, [b2]) is None
