"""Solid element domains: internal forces, tangent stiffness and Gauss-point stresses of one
block of elements (one material, one element type), vectorised over elements × Gauss points.

Two formulations, as FEBio chooses them (semantics §2.2):

* :class:`ElasticSolidDomain` — standard displacement formulation; the material's pointwise
  ``stress`` / ``tangent`` at every Gauss point (FEBio ``elastic-solid``).
* :class:`ThreeFieldSolidDomain` — Simo–Taylor mean dilatation (Q1/P0) for uncoupled
  materials (FEBio ``three-field-solid``; Simo, Taylor & Pister 1985, CMAME 51; Simo & Taylor
  1991, CMAME 85, 273–310): per element J̄ = v/V and a constant pressure
  p̄ = λ h'(J̄) + U'(J̄) (h = ln J) replace the pointwise pressure; σ = σ̃(F) + p̄ I.

Conventions
-----------
* Coordinates ``X`` (reference) and ``x`` (current) have shape (ne, nn, 3) in the model's
  length unit; element DOFs are ordered node-major: index 3a + i is node a, direction i.
* ``fe`` (ne, 3nn) is the *internal* force ∫ Bᵀσ dv (force units). FEBio's residual is
  R = F_ext − F_int, so the caller subtracts it. ``Ke`` (ne, 3nn, 3nn) is the tangent
  ∂fe/∂x (material + geometric [+ dilatational]), symmetric.
* Gauss-point arrays are (ne, nqp, ...). FEBio's element stress output is the unweighted mean
  over the Gauss points (:func:`average_over_points`).

Stiffness evaluation contracts K_ab,ik = Σ_q Σ_jl ∇N_a,j (c_ijkl + δ_ik σ_jl) ∇N_b,l dv_q
(Bonet & Wood 2nd ed., eq. 9.35 and 9.44) without forming B matrices: the Voigt tangent is
gathered into (j,i,k | l) order, contracted with ∇N_b by a batched matmul, and the sum over
(q, j) with ∇N_a is one BLAS matmul per element. Elements are processed in chunks so that the
temporaries stay in cache.

This numpy code is the reference implementation. When numba is installed, ``evaluate`` runs
the fused compiled kernel of :mod:`febkit.mechanics.kernels` instead for the materials that
have one (same results to round-off); ``domain.use_kernels = False`` (or the environment
variable ``FEBKIT_KERNELS=numpy``) forces the numpy path.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .elements import ELEMENTS, ElementType
from .materials.base import ElasticMaterial, UncoupledMaterial
from .materials.tensors import EYE3, IoI, IxI, VOIGT_INDEX, inv3

__all__ = [
    "NegativeJacobian",
    "DomainResult",
    "ElasticSolidDomain",
    "ThreeFieldSolidDomain",
    "make_domain",
    "uses_three_field",
    "average_over_points",
    "element_volumes",
]

#: elements of a block processed together (temporaries ~ chunk × nqp × 81 doubles)
DEFAULT_CHUNK = 256

# index maps gathering a Voigt tangent D (6, 6) into C[(j, i, k), l] = c_ijkl
_VJ = np.empty((3, 3, 3, 3), dtype=np.intp)
_VK = np.empty((3, 3, 3, 3), dtype=np.intp)
for _j in range(3):
    for _i in range(3):
        for _k in range(3):
            for _l in range(3):
                _VJ[_j, _i, _k, _l] = VOIGT_INDEX[_i, _j]
                _VK[_j, _i, _k, _l] = VOIGT_INDEX[_k, _l]
_VJ = _VJ.reshape(27, 3)
_VK = _VK.reshape(27, 3)
# rows (j, i, k) of that layout with i == k, for adding the geometric term δ_ik σ_jl
_ROWS_IK = np.array([j * 9 + i * 3 + i for j in range(3) for i in range(3)])
_ROWS_J = np.repeat(np.arange(3), 3)


class NegativeJacobian(ArithmeticError):
    """An element's Jacobian is ≤ 0 at some integration point.

    Attributes: ``elements`` (sorted indices within the block), ``points`` (ne_bad, nqp) mask
    of the offending points, ``configuration`` ("reference" or "current"), ``values`` (the
    minimum Jacobian determinant per offending element).
    """

    def __init__(self, elements, configuration="current", values=None, points=None):
        self.elements = np.asarray(elements, dtype=int)
        self.configuration = configuration
        self.values = None if values is None else np.asarray(values)
        self.points = points
        shown = ", ".join(str(e) for e in self.elements[:10])
        more = "" if len(self.elements) <= 10 else f" … ({len(self.elements)} in all)"
        super().__init__(f"negative Jacobian in the {configuration} configuration of "
                         f"element(s) {shown}{more} (indices within the domain)")


@dataclass
class DomainResult:
    """Element arrays of one evaluation.

    fe    (ne, 3nn)        internal force ∫ Bᵀσ dv
    Ke    (ne, 3nn, 3nn)   tangent stiffness, or None if not requested
    sigma (ne, nqp, 3, 3)  Cauchy stress at the Gauss points
    J     (ne, nqp)        det F at the Gauss points
    Jbar  (ne,)            v/V (three-field domain only, else None)
    p     (ne,)            element pressure p̄ (three-field domain only, else None)
    """

    fe: np.ndarray
    Ke: np.ndarray | None
    sigma: np.ndarray
    J: np.ndarray
    Jbar: np.ndarray | None = None
    p: np.ndarray | None = None


def average_over_points(values: np.ndarray) -> np.ndarray:
    """FEBio's element value: the unweighted mean over the Gauss points (axis 1)."""
    return values.mean(axis=1)


def _mm33(A, B):
    """A @ B for stacks of 3×3 matrices."""
    return np.matmul(A, B)


def _jacobian(coords, dN):
    """dx/dξ at the points: (n, nn, 3) × (nqp, nn, 3) → (n, nqp, 3, 3)."""
    Jt = np.tensordot(coords, dN, axes=([1], [1]))         # (n, 3, nq, 3)
    return Jt.transpose(0, 2, 1, 3)


def _grad(dN, Jinv):
    """Shape-function gradients dN/dξ · (dx/dξ)^{-1}: (nqp, nn, 3) × (n, nqp, 3, 3) →
    (n, nqp, nn, 3)."""
    return np.matmul(dN, Jinv)


def element_volumes(element_type: ElementType, coords: np.ndarray) -> np.ndarray:
    """Element volumes Σ_q det(dx/dξ) w_q for coordinates (ne, nn, 3) → (ne,)."""
    et = ELEMENTS[element_type] if isinstance(element_type, str) else element_type
    _, det = inv3(_jacobian(np.asarray(coords, dtype=float), et.dN))
    return det @ et.weights


class ElasticSolidDomain:
    """Standard displacement-based domain (FEBio ``elastic-solid``).

    Parameters
    ----------
    material : ElasticMaterial (coupled or uncoupled; uncoupled ones use the pointwise
        total stress/tangent σ̃ + U'(J) I).
    element_type : ElementType or FEBio name ("hex8", ...).
    X : (ne, nn, 3) reference nodal coordinates of the block.
    a0 : fibre directions in the reference configuration, (ne, nqp, 3), (ne, 3) or (3,);
        only for materials with ``has_fiber`` (normalised here).
    chunk : elements per vectorised batch.

    Raises :class:`NegativeJacobian` (configuration "reference") for inverted elements.
    """

    three_field = False
    name = "elastic-solid"
    #: use the fused numba kernel (febkit.mechanics.kernels) when it supports the material:
    #: None = automatic, False = always the numpy reference implementation below
    use_kernels = None
    #: keep one array per kernel output (fe, Ke, σ, J) and overwrite it at every evaluation
    #: (the returned arrays are then only valid until the next call). The solver sets it: an
    #: evaluation no longer allocates and first-touches fresh arrays — on the 100k-element
    #: hex8 benchmark the kernel otherwise spent 12 % of its time in the OS zeroing pages of
    #: the new σ (57 MB) and fe (19 MB), and a reformation a new 0.46 GB Ke.
    reuse_output_buffers = False
    _buffers = None

    def __init__(self, material: ElasticMaterial, element_type: ElementType | str,
                 X: np.ndarray, a0: np.ndarray | None = None, chunk: int = DEFAULT_CHUNK):
        et = ELEMENTS[element_type] if isinstance(element_type, str) else element_type
        if not et.is_solid:
            raise ValueError(f"{et.name} is not a solid element")
        X = np.ascontiguousarray(X, dtype=float)
        if X.ndim != 3 or X.shape[1:] != (et.nn, 3):
            raise ValueError(f"X must have shape (ne, {et.nn}, 3), got {X.shape}")
        self.material = material
        self.element_type = et
        self.X = X
        self.ne = X.shape[0]
        self.chunk = int(chunk)
        J0 = _jacobian(X, et.dN)
        self.J0inv, self.detJ0 = inv3(J0)                  # (ne, nq, 3, 3), (ne, nq)
        bad = np.nonzero((self.detJ0 <= 0.0).any(axis=1))[0]
        if len(bad):
            raise NegativeJacobian(bad, "reference", self.detJ0[bad].min(axis=1),
                                   self.detJ0[bad] <= 0.0)
        self.dV = self.detJ0 * et.weights                  # (ne, nq) reference volume weights
        self.V = self.dV.sum(axis=1)                       # (ne,) reference volumes
        self.a0 = self._fibres(a0)

    # ------------------------------------------------------------------------------------
    @property
    def ndof(self) -> int:
        """DOFs per element (3 nn)."""
        return 3 * self.element_type.nn

    def _fibres(self, a0):
        if a0 is None or not getattr(self.material, "has_fiber", False):
            return None
        a0 = np.asarray(a0, dtype=float)
        nq = self.element_type.nqp
        if a0.shape == (3,):
            a0 = np.broadcast_to(a0, (self.ne, nq, 3))
        elif a0.shape == (self.ne, 3):
            a0 = np.broadcast_to(a0[:, None, :], (self.ne, nq, 3))
        elif a0.shape != (self.ne, nq, 3):
            raise ValueError(f"a0 must have shape (3,), ({self.ne}, 3) or ({self.ne}, {nq}, 3)")
        nrm = np.linalg.norm(a0, axis=-1, keepdims=True)
        if (nrm == 0).any():
            raise ValueError("zero fibre direction")
        return np.ascontiguousarray(a0 / nrm)

    def _kinematics(self, x, sl):
        """F, J, spatial gradients G (n, nq, nn, 3) and dv (n, nq) for elements ``sl``."""
        et = self.element_type
        Jt = _jacobian(x[sl], et.dN)
        Jtinv, detJt = inv3(Jt)
        G = _grad(et.dN, Jtinv)
        F = _mm33(Jt, self.J0inv[sl])
        J = detJt / self.detJ0[sl]
        dv = detJt * et.weights
        return F, J, G, dv

    def _material(self, F, sl):
        """σ (n, nq, 3, 3) and D (n, nq, 6, 6) — the pointwise material response."""
        a0 = None if self.a0 is None else self.a0[sl]
        return self.material.stress_tangent(F, a0)

    def _material_stress(self, F, sl):
        a0 = None if self.a0 is None else self.a0[sl]
        return self.material.stress(F, a0)

    # ------------------------------------------------------------------------------------
    def evaluate(self, x: np.ndarray, stiffness: bool = True, assemble=None) -> DomainResult:
        """Internal forces, (optionally) stiffness and Gauss-point stresses at ``x``
        (ne, nn, 3). Raises :class:`NegativeJacobian` if det F ≤ 0 at any point.

        ``assemble`` (an :class:`febkit.solver.assembly.UpperTarget`, only where
        :meth:`can_assemble`): the stiffness goes straight into that matrix storage, and
        ``Ke`` of the result holds only the target's kept elements."""
        x = np.asarray(x, dtype=float)
        if x.shape != self.X.shape:
            raise ValueError(f"x must have shape {self.X.shape}, got {x.shape}")
        spec = self._kernel_spec()
        if assemble is not None and (spec is None or not stiffness):
            raise ValueError("direct assembly needs the compiled kernel and stiffness=True")
        if spec is not None:
            return self._evaluate_kernel(x, stiffness, spec, assemble)
        ne, nq, nn = self.ne, self.element_type.nqp, self.element_type.nn
        fe = np.empty((ne, 3 * nn))
        Ke = np.empty((ne, 3 * nn, 3 * nn)) if stiffness else None
        sigma = np.empty((ne, nq, 3, 3))
        Jall = np.empty((ne, nq))
        extra = self._begin(ne)
        with np.errstate(invalid="ignore", divide="ignore"):
            for s in range(0, ne, self.chunk):
                sl = slice(s, min(s + self.chunk, ne))
                F, J, G, dv = self._kinematics(x, sl)
                Jall[sl] = J
                sig, D, kdil, g = self._point_response(F, J, G, dv, sl, stiffness, extra)
                sigma[sl] = sig
                n = F.shape[0]
                # Σ_q Σ_j ∇N_a,j σ_ji dv as one matmul: (n, nn, nq·3) @ (n, nq·3, 3)
                Gt = G.transpose(0, 2, 1, 3).reshape(n, nn, nq * 3)
                fe[sl] = (Gt @ (sig * dv[..., None, None]).reshape(n, nq * 3, 3)).reshape(n, -1)
                if stiffness:
                    self._stiffness_chunk(Ke[sl], D, sig, G, Gt, dv)
                    if kdil is not None:
                        Ke[sl] += kdil[:, None, None] * g[:, :, None] * g[:, None, :]
        bad = np.nonzero(~(Jall > 0.0).all(axis=1))[0]
        if len(bad):
            raise NegativeJacobian(bad, "current", np.nanmin(Jall[bad], axis=1),
                                   ~(Jall[bad] > 0.0))
        return self._finish(DomainResult(fe, Ke, sigma, Jall), extra)

    def can_assemble(self) -> bool:
        """Whether :meth:`evaluate` can add its stiffness straight into a matrix (the
        compiled kernel serves this domain)."""
        return self._kernel_spec() is not None

    def _kernel_spec(self):
        """(code, params) of the fused kernel for this domain, or None (numpy path)."""
        if self.use_kernels is False:
            return None
        from . import kernels
        if not kernels.available():
            return None
        # the parameters are read at every call, as the numpy path does
        s = kernels.material_spec(self.material)
        if s is None or not (s[2] or not self.three_field):
            return None
        return s[:2]

    def _evaluate_kernel(self, x, stiffness, spec, assemble=None):
        from . import kernels
        code, params = spec
        et = self.element_type
        a0 = self.a0
        if a0 is None and getattr(self.material, "has_fiber", False):
            a0 = np.asarray(self.material.fiber, dtype=float).reshape(1, 1, 3)
        lam = self.lam if self.three_field else self.V
        reuse = self.reuse_output_buffers
        if reuse and self._buffers is None:
            self._buffers = {}
        fe, Ke, sigma, J, Jbar, p = kernels.evaluate_block(
            code, params, et.dN, et.weights, self.J0inv, self.detJ0, self.V,
            np.ascontiguousarray(x), a0, lam, self.three_field, stiffness,
            buffers=self._buffers if reuse else None, assemble=assemble)
        bad = np.nonzero(~(J > 0.0).all(axis=1))[0]
        if len(bad):
            raise NegativeJacobian(bad, "current", np.fmin.reduce(J[bad], axis=1), ~(J[bad] > 0.0))
        res = DomainResult(fe, Ke, sigma, J)
        if self.three_field:
            return self._finish(res, {"Jbar": Jbar, "p": p})
        return res

    def internal_force(self, x: np.ndarray) -> np.ndarray:
        """fe (ne, 3nn) = ∫ Bᵀσ dv."""
        return self.evaluate(x, stiffness=False).fe

    def stiffness(self, x: np.ndarray) -> np.ndarray:
        """Ke (ne, 3nn, 3nn)."""
        return self.evaluate(x, stiffness=True).Ke

    def stresses(self, x: np.ndarray) -> np.ndarray:
        """Cauchy stresses at the Gauss points (ne, nqp, 3, 3)."""
        return self.evaluate(x, stiffness=False).sigma

    def element_stress(self, x: np.ndarray) -> np.ndarray:
        """FEBio's element stress output: mean over the Gauss points, (ne, 3, 3)."""
        return average_over_points(self.stresses(x))

    def volumes(self, x: np.ndarray | None = None) -> np.ndarray:
        """Element volumes (ne,) in the reference (x None) or given configuration."""
        return self.V.copy() if x is None else element_volumes(self.element_type, x)

    def deformation_gradient(self, x: np.ndarray) -> np.ndarray:
        """F at the Gauss points, (ne, nqp, 3, 3)."""
        return _mm33(_jacobian(np.asarray(x, float), self.element_type.dN), self.J0inv)

    def mass_matrix(self, density: float | None = None) -> np.ndarray:
        """Consistent mass matrix ∫ ρ N_a N_b dV ⊗ I, (ne, 3nn, 3nn); ρ defaults to the
        material's density."""
        rho = self.material.density if density is None else density
        N = self.element_type.N
        m = rho * np.einsum("qa,qb,eq->eab", N, N, self.dV)
        nn = N.shape[1]
        M = np.zeros((self.ne, nn, 3, nn, 3))
        for i in range(3):
            M[:, :, i, :, i] = m
        return M.reshape(self.ne, 3 * nn, 3 * nn)

    # --- hooks for the three-field domain ------------------------------------------------
    def _begin(self, ne):
        return None

    def _finish(self, result, extra):
        return result

    def _point_response(self, F, J, G, dv, sl, stiffness, extra):
        if stiffness:
            sig, D = self._material(F, sl)
        else:
            sig, D = self._material_stress(F, sl), None
        return sig, D, None, None

    # --- stiffness kernel ----------------------------------------------------------------
    @staticmethod
    def _stiffness_chunk(out, D, sig, G, Gt, dv):
        """Material + geometric stiffness of a chunk written into ``out`` (n, 3nn, 3nn).

        C[(j,i,k), l] = c_ijkl + δ_ik σ_jl (weighted by dv); DB[(j,i,k), b] = Σ_l C ∇N_b,l;
        K[a, (i,k,b)] = Σ_{q,j} ∇N_a,j DB — the last as one matmul per element.
        """
        n, nq, nn, _ = G.shape
        C = D[..., _VJ, _VK]                                   # (n, nq, 27, 3)
        C[..., _ROWS_IK, :] += sig[..., _ROWS_J, :]
        C *= dv[..., None, None]
        DB = C @ np.swapaxes(G, -1, -2)                         # (n, nq, 27, nn)
        K = Gt @ DB.reshape(n, nq * 3, 9 * nn)                  # (n, nn, 9 nn) = [a, i, k, b]
        out.reshape(n, nn, 3, nn, 3)[...] = K.reshape(n, nn, 3, 3, nn).transpose(0, 1, 2, 4, 3)


class ThreeFieldSolidDomain(ElasticSolidDomain):
    """Mean-dilatation (three-field, Q1/P0) domain for uncoupled materials (FEBio
    ``three-field-solid``, semantics §2.2).

    Per element e: V_e = Σ_q detJ₀ w, v_e = Σ_q detJ w, J̄ = v_e/V_e,
    p̄ = λ_e h'(J̄) + U'(J̄) with h(J) = ln J;

    * Gauss-point stress σ = σ̃(F_q) + p̄ I (pointwise F for the deviatoric part),
    * material tangent D = c̃(F_q) + p̄ (I⊗I − 2 I⊙I), geometric term with the full σ,
    * dilatational stiffness (U''(J̄) + λ_e h''(J̄))/V_e · g gᵀ, g = ∫ ∇ₓN dv.

    Augmented Lagrangian (``laugon``): multipliers ``lam`` (ne,) start at 0 and are updated
    by :meth:`augment` (FEBio's algorithm, penalty = the material's k).

    Extra parameters: ``laugon`` (bool, default False), ``atol`` (0.01), ``minaug`` (0),
    ``maxaug`` (0 = unlimited).
    """

    three_field = True
    name = "three-field-solid"

    def __init__(self, material: UncoupledMaterial, element_type, X, a0=None,
                 chunk: int = DEFAULT_CHUNK, laugon: bool = False, atol: float = 0.01,
                 minaug: int = 0, maxaug: int = 0):
        if not getattr(material, "uncoupled", False):
            raise TypeError(f"the three-field domain needs an uncoupled material, got "
                            f"{type(material).__name__}")
        super().__init__(material, element_type, X, a0, chunk)
        self.laugon = bool(laugon)
        self.atol = float(atol)
        self.minaug = int(minaug)
        self.maxaug = int(maxaug)
        self.lam = np.zeros(self.ne)     # augmented Lagrangian multipliers λ_e
        self.Jbar = np.ones(self.ne)     # J̄ of the last evaluation
        self.p = np.zeros(self.ne)       # p̄ of the last evaluation (or augmentation)

    def _dev(self, F, sl, stiffness):
        a0 = None if self.a0 is None else self.a0[sl]
        if stiffness:
            return self.material.dev_stress_tangent(F, a0)
        return self.material.dev_stress(F, a0), None

    def jbar(self, x: np.ndarray) -> np.ndarray:
        """J̄ = v/V per element, (ne,)."""
        return element_volumes(self.element_type, x) / self.V

    def pressure(self, Jbar: np.ndarray) -> np.ndarray:
        """p̄ = λ h'(J̄) + U'(J̄), (ne,)."""
        return self.lam / Jbar + self.material.dU(Jbar)

    def _begin(self, ne):
        return {"Jbar": np.empty(ne), "p": np.empty(ne)}

    def _point_response(self, F, J, G, dv, sl, stiffness, extra):
        Jb = dv.sum(axis=1) / self.V[sl]
        lam = self.lam[sl]
        mat = self.material
        p = lam / Jb + mat.dU(Jb)
        extra["Jbar"][sl] = Jb
        extra["p"][sl] = p
        sdev, cdev = self._dev(F, sl, stiffness)
        sig = sdev + p[:, None, None, None] * EYE3
        if not stiffness:
            return sig, None, None, None
        D = cdev + p[:, None, None, None] * (IxI - 2.0 * IoI)
        kdil = (mat.d2U(Jb) - lam / Jb ** 2) / self.V[sl]
        g = (G * dv[..., None, None]).sum(axis=1).reshape(F.shape[0], -1)   # (n, 3nn)
        return sig, D, kdil, g

    def _finish(self, result, extra):
        result.Jbar = extra["Jbar"]
        result.p = extra["p"]
        self.Jbar = extra["Jbar"].copy()
        self.p = extra["p"].copy()
        return result

    def augment(self, x: np.ndarray, naug: int) -> bool:
        """One augmentation of the incompressibility multipliers (FEBio's
        ``FE3FieldElasticSolidDomain::Augment``, semantics §1.4).

        ``naug`` is the number of augmentations already done in this time step. Returns True
        when converged (or laugon is off); otherwise updates ``lam`` (λ_e += k ln J̄_e) and
        returns False, and the caller re-solves the time step's equilibrium.
        """
        if not self.laugon:
            return True
        k = self.material.k
        Jb = self.jbar(x)
        L1 = self.lam + k * np.log(Jb)
        normL0 = np.linalg.norm(self.lam)
        normL1 = np.linalg.norm(L1)
        pctn = abs(normL1 - normL0) / normL1 if normL1 > 1e-10 else 0.0
        self.last_augmentation = {"normL0": normL0, "normL1": normL1, "pctn": pctn}
        converged = (pctn < self.atol and naug >= self.minaug) or \
            (self.maxaug > 0 and naug >= self.maxaug)
        if not converged:
            self.lam = L1
            # FEBio stores this pressure here (it hard-codes pressure model 0); the next
            # evaluation recomputes p̄ = λ h' + U'.
            self.p = self.lam / Jb + k * np.log(Jb) / Jb
        return converged

    def reset_augmentation(self) -> None:
        """λ_e = 0 for all elements."""
        self.lam[:] = 0.0


#: element types that FEBio gives the three-field formulation by default (m_b3field_hex)
THREE_FIELD_DEFAULT = {("hex8", "HEX8G8"), ("penta6", "PENTA6G6")}
#: element types on which febkit's mean-dilatation kernel is valid at all
_LINEAR_SOLIDS = {"hex8", "penta6", "tet4"}


def uses_three_field(material, element_type: ElementType | str,
                     three_field: bool | None = None) -> bool:
    """Whether FEBio uses ``three-field-solid`` for this material / element pair.

    Uncoupled materials on hex8 (HEX8G8) and penta6 get it by default; ``three_field`` (the
    domain's ``three_field="on|off"`` or Control ``use_three_field_hex/tet``) overrides.
    Coupled materials always use the standard domain.
    """
    et = ELEMENTS[element_type] if isinstance(element_type, str) else element_type
    if not getattr(material, "uncoupled", False):
        return False
    if three_field is None:
        return (et.name, et.rule) in THREE_FIELD_DEFAULT
    return bool(three_field)


def make_domain(material, element_type: ElementType | str, X: np.ndarray,
                three_field: bool | None = None, a0: np.ndarray | None = None,
                chunk: int = DEFAULT_CHUNK, **three_field_params) -> ElasticSolidDomain:
    """The domain FEBio would create for one block of elements.

    ``three_field_params`` (laugon, atol, minaug, maxaug) go to the three-field domain and
    are ignored otherwise (FEBio only defines them there).
    """
    et = ELEMENTS[element_type] if isinstance(element_type, str) else element_type
    if uses_three_field(material, et, three_field):
        if et.name not in _LINEAR_SOLIDS:
            raise NotImplementedError(
                f"three-field formulation on {et.name} elements is not implemented")
        return ThreeFieldSolidDomain(material, et, X, a0, chunk, **three_field_params)
    return ElasticSolidDomain(material, et, X, a0, chunk)
