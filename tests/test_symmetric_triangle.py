"""A non-symmetric tangent in a problem with a symmetric global matrix reaches the solver as
its lower triangle, as in FEBio (CompactSymmMatrix stores K[I, J] for I >= J): the system
enters such tangents transposed (``symmetric_storage``) and the symmetric solvers read the
upper triangle. co52/co53 reproduce FEBio's iterates with the exact tied-elastic tangent only
under this rule; co07's first step takes FEBio's 5 iterations with it, 10 without."""
import numpy as np
import pytest
import scipy.sparse as sp

from febkit.mechanics.contact.sliding_elastic import SlidingElastic
from febkit.mechanics.contact.tied import TiedElastic
from febkit.solver.assembly import SparsePattern
from febkit.solver.linear import (
    available_backends,
    make_linear_solver,
    symmetric_triangle,
)
from febkit.solver.system import symmetric_storage


def _system():
    """Two overlapping 4-dof 'elements': a symmetric one (a solid) and a non-symmetric one
    (an SPD part plus a non-symmetric coupling, like a contact tangent's area-change term)."""
    rng = np.random.default_rng(7)
    lm = np.array([[0, 1, 2, 3], [2, 3, 4, 5]])
    P = SparsePattern.from_elements([lm[:1], lm[1:]], n=6)
    Ke = rng.standard_normal((2, 4, 4))
    Ke = Ke @ Ke.transpose(0, 2, 1) + 6 * np.eye(4)
    Ke[1] += 0.8 * np.outer(rng.standard_normal(4), rng.standard_normal(4))
    return P, Ke[:1], Ke[1:], rng.standard_normal(6)


def _full(P, Ks, Kn):
    return P.csr(P.assemble_matrix(1, Kn, out=P.assemble_matrix(0, Ks))).toarray()


@pytest.mark.parametrize("name", available_backends())
def test_nonsymmetric_tangent_is_solved_with_its_lower_triangle(name):
    P, Ks, Kn, b = _system()
    K = _full(P, Ks, Kn)                     # the matrix as assembled (FEBio's ke)
    assert np.abs(K - K.T).max() > 0.1
    lower = np.tril(K) + np.tril(K, -1).T
    upper = np.triu(K) + np.triu(K, 1).T
    data = P.assemble_matrix(0, symmetric_storage(Ks, True, True))
    P.assemble_matrix(1, symmetric_storage(Kn, False, True), out=data)
    ls = make_linear_solver(name, symmetric=True)
    ls.factor(P.csr(data))
    x = ls.solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(lower, b), rtol=1e-10, atol=1e-12)
    assert np.abs(x - np.linalg.solve(upper, b)).max() > 1e-3
    # a non-symmetric global matrix takes the tangent as it is
    assert symmetric_storage(Kn, False, False) is Kn
    ls = make_linear_solver(name, symmetric=False)
    ls.factor(P.csr(P.assemble_matrix(1, Kn, out=P.assemble_matrix(0, Ks))))
    np.testing.assert_allclose(ls.solve(b), np.linalg.solve(K, b), rtol=1e-10, atol=1e-12)


def test_symmetric_tangents_are_untouched_and_the_interfaces_flag_theirs():
    _, Ks, _, _ = _system()
    assert symmetric_storage(Ks, True, True) is Ks
    # the interfaces whose exact tangent is not symmetric say so (then the rule above applies)
    assert SlidingElastic.symmetric is False and TiedElastic.symmetric is False


@pytest.mark.parametrize("name", available_backends())
def test_symmetric_solvers_read_one_triangle(name):
    P, Ks, Kn, b = _system()
    K = _full(P, Ks, Kn)
    A = sp.csr_matrix(K)
    A.sort_indices()
    upper = np.triu(K) + np.triu(K, 1).T
    ls = make_linear_solver(name, symmetric=True)
    ls.factor(A)
    np.testing.assert_allclose(ls.solve(b), np.linalg.solve(upper, b), rtol=1e-10, atol=1e-12)
    # an upper-triangle input is the triangle itself
    U = sp.csr_matrix(np.triu(K))
    U.sort_indices()
    src, ptr, ind = symmetric_triangle(U)
    assert src is None and ptr is U.indptr and ind is U.indices
    ls = make_linear_solver(name, symmetric=True)
    ls.factor(U)
    np.testing.assert_allclose(ls.solve(b), np.linalg.solve(upper, b), rtol=1e-10, atol=1e-12)
