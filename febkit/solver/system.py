"""The nonlinear system of one time increment (the interface of febkit.solver.nonlinear).

Unknowns are the free generalised DOFs (node DOFs, then rigid-body DOFs; febkit.solver.dofs).
``residual(du)`` sets the trial state "increment start + du" with the prescribed values of
t_n+1 imposed — node displacements, rigid COM displacements, absolute rigid rotations — and
moves rigid nodes with their bodies (x = r + R a). Free rigid rotations compose as FEBio does:
q = q(du − base)·q(base)·q_start with Cayley increments, ``base`` being the increment accepted at
the previous iteration (semantics §4.4).
"""
from __future__ import annotations

import time

import numpy as np

from ..mechanics.loads import body_force, facet_dofs, pressure_force
from ..mechanics.rigid import quat_from_cayley, quat_from_rotvec, quat_mul, quat_to_matrix, \
    quat_to_rotvec
from .assembly import SparsePattern
from .dofs import BlockMap, DofMap
from .linear import make_linear_solver
from .nonlinear import StepFailed
from .problem import Problem, StepBCs, _num, evaluate_block


def symmetric_storage(Ke: np.ndarray, symmetric_tangent: bool, symmetric_solver: bool):
    """The element matrices to assemble for the linear solver.

    FEBio's symmetric global matrix stores the *lower* triangle of the assembled element
    matrices (``CompactSymmMatrix``: K[I, J] for I ≥ J); febkit's symmetric solvers read the
    upper one (:func:`febkit.solver.linear.symmetric_triangle`). For a symmetric tangent the
    two are the same; a tangent that is not (sliding-elastic, tied-elastic:
    ``symmetric = False``) is therefore entered transposed, so that the solver sees FEBio's
    matrix: co52/co53 then reproduce FEBio's iterates with the exact tied-elastic tangent, and
    co07's first step takes FEBio's 5 iterations (10 otherwise). Only the factored matrix is
    affected: the prescribed-displacement loads F_d use the element matrices as they are."""
    if symmetric_solver and not symmetric_tangent:
        return np.ascontiguousarray(np.swapaxes(Ke, -1, -2))
    return Ke


class MechanicsSystem:
    def __init__(self, problem: Problem, bcs: StepBCs, cache: dict, t: float,
                 symmetric: bool = True):
        self.p = problem
        self.bcs = bcs
        self.t = t
        nn, nb = problem.nn, len(problem.bodies)
        self.nn, self.nb = nn, nb
        self.ng = 3 * nn + 6 * nb
        presc = bcs.presc_mask(self.ng)
        for bi, k, _, _ in bcs.rigid_trans:
            presc[3 * nn + 6 * bi + k] = True
        for bi, comps in bcs.rigid_rot.items():
            presc[3 * nn + 6 * bi + 3 + np.array(list(comps))] = True
        # a surface load with symmetric_stiffness = 0 makes FEBio solve with the full
        # non-symmetric matrix (checked on oi11: the first iterate matches only that way)
        symmetric = symmetric and all(sym for _, _, linear, sym in bcs.pressure if not linear)
        self.contacts = list(problem.active_contacts)
        key = (bcs.fixed.tobytes(), presc.tobytes(), bcs.node_body.tobytes(), symmetric)
        if cache.get("key") != key:
            dm = DofMap(nn, nb, bcs.node_body, bcs.fixed, presc)
            maps = [BlockMap(b.lm, dm) for b in problem.blocks]
            maps += [BlockMap(facet_dofs(fb.conn), dm) for fb in self._pressure_facets()]
            cache.update(key=key, dm=dm, maps=maps, contact_maps=None, pattern=None,
                         pattern_grown=None,
                         solver=make_linear_solver(problem.linear_solver_name,
                                                   symmetric=symmetric))
        self.cache = cache
        self.dm: DofMap = cache["dm"]
        self.maps = cache["maps"]
        self.neq = self.dm.neq
        self.iteration = 0
        x0 = problem.X + problem.u
        for c in self.contacts:
            c.begin_increment(x0, t)
        # increment-start state
        self.u0 = problem.u.reshape(-1).copy()
        self.body_start = [b.copy_state() for b in problem.bodies]
        self.base = np.zeros(self.neq)
        # prescribed targets at t
        self.presc_dofs = (np.concatenate([d for d, _, _ in bcs.prescribed]) if bcs.prescribed
                           else np.zeros(0, np.int64))
        vals = [problem.curves.value(v, t) + off for _, v, off in bcs.prescribed]
        self.presc_vals = (np.concatenate([np.broadcast_to(np.asarray(v, float), (len(d),))
                                           for (d, _, _), v in zip(bcs.prescribed, vals)])
                           if bcs.prescribed else np.zeros(0))
        self.rigid_trans_target = [(bi, k, problem.bodies[bi].r0[k] + problem.curves.value(v, t) + off)
                                   for bi, k, v, off in bcs.rigid_trans]
        self.rigid_rot_target = {}
        for bi, comps in bcs.rigid_rot.items():
            vec = np.zeros(3)
            for k, (v, off) in comps.items():
                vec[k] = problem.curves.value(v, t) + off
            self.rigid_rot_target[bi] = quat_from_rotvec(vec)
        self.fext_nodal = self._nodal_forces(t)
        self.u_trial = self.u0.copy()
        self.results = None
        self.reactions = None
        self.direct = None

    # -------------------------------------------------------------- sparsity
    def _contact_maps(self):
        """BlockMaps of the contact interfaces' current DOF blocks (rebuilt when they change)."""
        if self.cache.get("contact_maps") is None:
            self.cache["contact_maps"] = [BlockMap(b, self.dm) for c in self.contacts
                                          for b in c.dof_blocks()]
            self.cache.pop("pattern", None)
        return self.cache["contact_maps"]

    def _pattern(self):
        """The sparse pattern: element and load blocks (built once), then the current contact
        blocks. The structure only grows: when the contact couplings change, the new ones are
        looked up in the current structure and, only if some are missing, added to it
        (:meth:`SparsePattern.union`). Stale couplings stay as explicit zeros, so once a
        contact zone has been swept the structure — and PARDISO's symbolic factorisation —
        is reused instead of being rebuilt at every change of the contact set."""
        cmaps = self._contact_maps()
        if self.cache.get("pattern") is None:
            base = [pb for m in self.maps for pb in m.pattern_blocks()]
            contact = [pb for m in cmaps for pb in m.pattern_blocks()]
            grown = self.cache.get("pattern_grown")
            if grown is None:
                grown = SparsePattern.from_elements(base, n=self.dm.neq)
            p = grown.with_blocks(len(base), contact)
            if p is None:
                grown = grown.with_blocks(len(base)).union(
                    pairs=grown.missing_couplings(contact))
                p = grown.with_blocks(len(base), contact)
            self.cache["pattern"] = self.cache["pattern_grown"] = p
        return self.cache["pattern"]

    # -------------------------------------------------------------- loads
    def _pressure_facets(self):
        return [fb for surf, _, linear, _ in self.bcs.pressure if not linear for fb in surf.blocks]

    def _nodal_forces(self, t):
        f = np.zeros(3 * self.nn)
        for nodes, comp, val in self.bcs.nodal:
            v = self.p.curves.value(val, t)
            if comp is None:
                f.reshape(-1, 3)[nodes] += np.asarray(v, float)
            else:
                f[3 * nodes + comp] += float(v)
        return f

    def _surface_loads(self, x, stiffness):
        """External nodal forces of pressure loads (3nn,) and their stiffness blocks."""
        f = np.zeros(3 * self.nn)
        kblocks = []
        for surf, pval, linear, sym in self.bcs.pressure:
            p = self.p.curves.value(pval, self.t)
            for fb in surf.blocks:
                xs = (self.p.X if linear else x)[fb.conn]
                fe, Kf = pressure_force(fb.type, xs, p, stiffness and not linear, sym)
                np.add.at(f, facet_dofs(fb.conn).ravel(), fe.ravel())
                if Kf is not None:
                    kblocks.append(Kf)
        return f, kblocks

    def _body_loads(self):
        """Nodal forces of the body loads on every element, rigid ones included (FEBio loads a
        rigid body's own elements too: co36's fixed rigid shell reports its weight in its
        reaction). Also kept as ``self.fbody`` for the rigid reactions."""
        f = np.zeros(3 * self.nn)
        for c in self.bcs.body:
            b = np.array([self.p.curves.value(c.params.get(k), self.t) for k in ("x", "y", "z")])
            for blk in list(self.p.blocks) + list(self.p.rigid_blocks):
                rho = _num(self.p.model.materials[blk.material_name].params.get("density"), 1.0)
                fe = body_force(blk.etype, self.p.X[blk.conn], rho, b)
                lm = blk.lm if blk.lm is not None else (      # rigid blocks have none
                    3 * blk.conn[:, :, None] + np.arange(3)).reshape(len(blk.conn), -1)
                np.add.at(f, lm.ravel(), fe.ravel())
        self.fbody = f
        return f

    def _rigid_loads(self, Rg):
        t0, t1 = self.bcs.t_start, self.bcs.t_end
        for bi, k, v, lt, F0, rel in self.bcs.rigid_forces:
            val = self.p.curves.value(v, self.t)
            g = 3 * self.nn + 6 * bi
            if lt == 0:          # LOAD: fixed global direction
                Rg[g + k] += val + (F0 if rel else 0.0)
            elif lt == 1:        # FOLLOW: rotates with the body, no stiffness
                e = np.zeros(3)
                e[k] = val
                Rg[g:g + 3] += quat_to_matrix(self.p.bodies[bi].q) @ e
            else:                # TARGET: ramp from the step-start reaction to the value
                s = (self.t - t0) / (t1 - t0) if t1 > t0 else 1.0
                Rg[g + k] += F0 + (val - F0) * s

    # -------------------------------------------------------------- state
    def _set_trial(self, du, prescribed: bool):
        ug = np.zeros(self.ng)
        ug[self.dm.free_index] = du
        u = self.u0 + ug[:3 * self.nn]
        if prescribed and len(self.presc_dofs):
            u[self.presc_dofs] = self.presc_vals
        bases = np.zeros(self.ng)
        bases[self.dm.free_index] = self.base
        for b, (r0, q0) in zip(self.p.bodies, self.body_start):
            g = 3 * self.nn + 6 * b.index
            b.r = r0 + ug[g:g + 3]
            if prescribed and b.index in self.rigid_rot_target:
                b.q = self.rigid_rot_target[b.index]
            else:
                inc, base = ug[g + 3:g + 6], bases[g + 3:g + 6]
                b.q = quat_mul(quat_mul(quat_from_cayley(inc - base), quat_from_cayley(base)), q0)
        if prescribed:
            for bi, k, target in self.rigid_trans_target:
                self.p.bodies[bi].r[k] = target
        rn = self.dm.rigid_nodes
        if len(rn):
            U = u.reshape(-1, 3)
            for b in self.p.bodies:
                sel = rn[self.dm.node_body[rn] == b.index]
                if len(sel):
                    U[sel] = b.r + self.p.node_offset[sel] @ b.R.T - self.p.X[sel]
        self.u_trial = u
        return u

    def _residual_at(self, u, stiffness=False):
        x = self.p.X + u.reshape(-1, 3)
        # contact: search/projection on FEBio's schedule (before the domains: a direct
        # assembly needs the pattern, which follows the contact couplings)
        contact = []
        for c in self.contacts:
            if c.update(x, self.iteration):
                self.cache["contact_maps"] = None
            contact.append((c, list(zip(c.dof_blocks(), c.evaluate(x, stiffness)))))
        self.C = (self.dm.coefficients(x, np.array([b.r for b in self.p.bodies]))
                  if self.dm.has_rigid else None)
        self.direct = self._direct_assembly() if stiffness else None
        if self.direct is None:
            res = self.p.evaluate(x, stiffness)
        else:
            res = self._evaluate_assembling(x)
        fint = np.zeros(3 * self.nn)
        for b, r in zip(self.p.blocks, res):
            np.add.at(fint, b.lm.ravel(), r.fe.ravel())
        # the contact forces as internal forces
        kcontact, ksym = [], []
        for c, blocks in contact:
            for lm, (fe, Ke) in blocks:
                m = lm >= 0
                np.add.at(fint, lm[m], fe[m])
                kcontact.append(Ke)
                ksym.append(bool(c.symmetric))
        self.kcontact, self.kcontact_sym = kcontact, ksym
        fsurf, kpress = self._surface_loads(x, stiffness)
        fext = self.fext_nodal + fsurf + (self._body_loads() if self.bcs.body else 0.0)
        self.results, self.kpress, self.fint, self.fext, self.x = res, kpress, fint, fext, x
        Rg = self._to_generalised(fext - fint)
        self._rigid_loads(Rg)
        if not np.all(np.isfinite(Rg)):
            raise StepFailed("NaN in the residual")
        return Rg

    def _to_generalised(self, f_node):
        Rg = np.zeros(self.ng)
        if self.C is None:
            Rg[:3 * self.nn] = f_node
            return Rg
        G, C = self.dm.G, self.C
        m = G >= 0
        np.add.at(Rg, G[m], (C * f_node[:, None])[m])
        return Rg

    # -------------------------------------------------------------- nonlinear interface
    def initial_residual(self):
        u = self._set_trial(np.zeros(self.neq), prescribed=False)
        return self._residual_at(u)[self.dm.free_index]

    def residual(self, du):
        u = self._set_trial(du, prescribed=True)
        return self._residual_at(u)[self.dm.free_index]

    def set_base(self, Ui):
        """The increment accepted at this iteration (for FEBio's rotation composition)."""
        self.base = Ui.copy()
        self.iteration += 1

    #: element blocks at least this large are assembled by the compiled kernel straight into
    #: the symmetric solver's upper-triangle storage (the size from which they are coloured
    #: for a parallel scatter anyway, SparsePattern.PARALLEL_MIN_ELEMENTS)
    DIRECT_MIN_ELEMENTS = SparsePattern.PARALLEL_MIN_ELEMENTS

    def _direct_assembly(self):
        """The plan of a reformation that assembles the symmetric solver's upper triangle
        directly (:class:`febkit.solver.assembly.UpperLayout`): its storage, and per element
        block either a target the compiled kernel adds the block's stiffness into —
        blocks without rigid nodes, with the kernel, large enough; only the matrices of
        elements with prescribed DOFs are kept (for F_d) — or None (the block's element
        matrices are scattered as soon as it is evaluated). The blocks are evaluated and
        assembled in order (:meth:`_evaluate_assembling`), so every entry sums the same
        terms in the same order as the assembly of the full matrix did. None for an
        unsymmetric solver."""
        if not self.cache["solver"].symmetric:
            return None
        pattern = self._pattern()
        layout = pattern.upper_layout()
        data = layout.zeros()
        presc = np.zeros(self.ng + 1, dtype=bool)            # the last slot: no DOF (−1)
        presc[self.presc_dofs] = True
        targets, first = [], []
        j = 0                                                # the block's pattern block
        for m, b in zip(self.maps, self.p.blocks):
            t = None
            if m.all_pure and m.n >= self.DIRECT_MIN_ELEMENTS and b.domain.can_assemble():
                t = layout.target(j, data, np.flatnonzero(presc[m.g_pure].any(axis=1)))
            targets.append(t)
            first.append(j)
            j += len(m.pattern_blocks())
        return _Direct(layout, data, targets, first, j)

    def _evaluate_assembling(self, x):
        """The element blocks' results at x, each block's stiffness added into the direct
        plan's storage in block order: by the kernel, or from its element matrices right
        after its evaluation."""
        d = self.direct
        res = []
        for k, (m, b) in enumerate(zip(self.maps, self.p.blocks)):
            t = d.targets[k]
            r = evaluate_block(b, x[b.conn], True, t)
            if t is None:
                mats = m.matrices(r.Ke, self.C)        # condensed once, kept for F_d
                for i, (Kb, rows) in enumerate(mats):
                    d.layout.assemble_matrix(d.first[k] + i, Kb, d.data, rows=rows)
                d.matrices[k] = mats
            res.append(r)
        return res

    def _stiffness_blocks(self):
        """((matrices, rows), generalised index) pairs aligned with the pattern's blocks (the
        block's element matrices are ``matrices[rows]``, rows None = all), and per block
        whether its tangent is symmetric."""
        out, sym = [], []
        nb = len(self.p.blocks)
        for k, (m, r) in enumerate(zip(self.maps[:nb], self.results)):
            t = self.direct.targets[k] if self.direct is not None else None
            if t is not None:   # assembled by the kernel; Ke holds the kept elements' matrices
                out.append(((r.Ke, None), m.g_pure[t.kept]))
                continue
            mats = self.direct.matrices.get(k) if self.direct is not None else None
            if mats is None:
                mats = m.matrices(r.Ke, self.C)
            out += list(zip(mats, m.generalised_indices()))
        for m, Kf in zip(self.maps[nb:], self.kpress):
            out += list(zip(m.matrices(Kf, self.C), m.generalised_indices()))
        sym += [True] * len(out)
        for m, Kc, s in zip(self._contact_maps(), self.kcontact, self.kcontact_sym):
            new = list(zip(m.matrices(Kc, self.C), m.generalised_indices()))
            out += new
            sym += [s] * len(new)
        return out, sym

    def reform(self):
        """Factor K at the current trial state; return F_d = −K_fp·Δu_p (free equations)."""
        self._residual_at(self.u_trial, stiffness=True)
        blocks, sym = self._stiffness_blocks()
        pattern = self._pattern()
        solver_sym = self.cache["solver"].symmetric
        if self.direct is not None:
            # the element blocks are in already (_evaluate_assembling); loads and contact
            layout, data, done = self.direct.layout, self.direct.data, self.direct.done
            for k, (((Kb, rows), _), s) in enumerate(zip(blocks, sym)):
                if k >= done:
                    layout.assemble_matrix(k, symmetric_storage(Kb, s, solver_sym), data,
                                           rows=rows)
            K = layout.csr(data)
        else:
            data = pattern.zeros()
            for k, (((Kb, rows), _), s) in enumerate(zip(blocks, sym)):
                pattern.assemble_matrix(k, symmetric_storage(Kb, s, solver_sym), out=data,
                                        rows=rows)
            K = pattern.csr(data)
        try:
            self._linear("factor", K)
        except Exception as e:   # a factorisation failure ends the increment
            raise StepFailed(f"linear solver failed: {e}") from None
        dg = self._prescribed_increment()
        Fd = np.zeros(self.ng)
        if np.any(dg != 0):
            for (Kb, rows), gi in blocks:
                due = np.where(gi >= 0, dg[np.where(gi >= 0, gi, 0)], 0.0)
                sel = np.flatnonzero(np.any(due != 0, axis=1))
                if len(sel):
                    Ks = Kb[sel] if rows is None else Kb[rows[sel]]
                    fe = np.einsum("eij,ej->ei", Ks, due[sel])
                    g = gi[sel]
                    m = g >= 0
                    np.add.at(Fd, g[m], -fe[m])
        return Fd[self.dm.free_index]

    def _prescribed_increment(self):
        """Generalised increments still to apply to prescribed DOFs (ng,)."""
        dg = np.zeros(self.ng)
        u = self.u_trial
        if len(self.presc_dofs):
            dg[self.presc_dofs] = self.presc_vals - u[self.presc_dofs]
        for bi, k, target in self.rigid_trans_target:
            dg[3 * self.nn + 6 * bi + k] = target - self.p.bodies[bi].r[k]
        for bi, qt in self.rigid_rot_target.items():
            q = self.p.bodies[bi].q
            qinv = np.array([q[0], -q[1], -q[2], -q[3]])
            dg[3 * self.nn + 6 * bi + 3:3 * self.nn + 6 * bi + 6] = quat_to_rotvec(quat_mul(qt, qinv))
        return dg

    def _linear(self, method, arg):
        """Call the linear solver's ``method``, adding its wall time to the problem's
        ``linear_solver_time`` (the log's "Time in linear solver")."""
        t0 = time.perf_counter()
        try:
            return getattr(self.cache["solver"], method)(arg)
        finally:
            self.p.linear_solver_time += time.perf_counter() - t0

    def solve(self, b):
        return self._linear("solve", b)

    def solve_transpose(self, b):
        """Kᵀ x = b with the current factorisation (Broyden's updates need it)."""
        return self._linear("solve_transpose", b)

    #: where augmentation reports go (an object with ``augmentation(n, blocks)``, the main log)
    log = None

    def augment(self, stats) -> bool:
        """Three-field and contact augmented-Lagrangian passes (True: not converged, iterate
        again). The contact interfaces' norms go to the log as FEBio prints them."""
        changed = False
        for b in self.p.blocks:
            if getattr(b.domain, "laugon", False):
                changed |= not b.domain.augment(self.x[b.conn], stats.augmentations)
        blocks = []
        for k, c in enumerate(self.contacts, 1):
            changed |= not c.augment(self.x, stats.augmentations)
            rows = augmentation_rows(c)
            if rows:
                blocks.append((k, rows))
        if self.log is not None and blocks:
            self.log.augmentation(stats.augmentations + 1, blocks)
        return changed

    def accept(self, du):
        u = self._set_trial(du, prescribed=True)
        self.p.u = u.reshape(-1, 3).copy()
        self._residual_at(u)
        # FEBio reports nodal reactions at prescribed DOFs only (fixed ones read 0, §6.2)
        r = np.zeros(3 * self.nn)
        r[self.presc_dofs] = (self.fint - self.fext)[self.presc_dofs]
        self.reactions = r.reshape(-1, 3)
        # rigid reactions: the internal forces at a body's nodes, moments about its COM (§4.7)
        reac = np.zeros((self.nb, 6))
        rn = self.dm.rigid_nodes
        if len(rn):
            # element and contact forces at the body's nodes, and the body loads on its own
            # elements (external: they count with the opposite sign)
            fb = self.fbody if self.bcs.body else 0.0
            f = (self.fint - fb).reshape(-1, 3)[rn]
            bi = self.dm.node_body[rn]
            a = self.x[rn] - np.array([b.r for b in self.p.bodies])[bi]
            np.add.at(reac[:, :3], bi, f)
            np.add.at(reac[:, 3:], bi, np.cross(a, f))
        self.p.body_reactions = reac
        for c in self.contacts:
            c.accept(self.x)


class _Direct:
    """A reformation's direct assembly (:meth:`MechanicsSystem._direct_assembly`): the
    storage, per element block its kernel target or None and its first pattern block, the
    number of pattern blocks the element blocks make up (assembled during the evaluation),
    and the condensed matrices of the blocks assembled from element matrices."""

    def __init__(self, layout, data, targets, first, done):
        self.layout, self.data, self.targets = layout, data, targets
        self.first, self.done = first, done
        self.matrices = {}        # block -> its (matrices, rows) as assembled


def augmentation_rows(c) -> list:
    """The rows FEBio prints for contact interface ``c`` after an augmentation, as (label,
    current, required or None for ``***``), from the norms of its last ``augment`` (empty when
    it does not augment). Sliding node-on-facet and facet-on-facet: the relative change of
    the multiplier norm and the gap norm; sliding-elastic and tied-elastic: the same change
    ("D multiplier") and the largest gap (their FEBio logs, co16, co44, co52)."""
    a = getattr(c, "last_augment", None)
    if getattr(c, "laugon", 0) != 1 or not a:
        return []
    gaptol = float(c.num("gaptol")) if c.param("gaptol") is not None else 0.0
    req = gaptol if gaptol > 0 else None
    tol = c.num("tolerance")
    if "gnorm" in a:
        return [("normal force", a["lnorm"], tol), ("gap function", a["gnorm"], req)]
    if "maxgap" in a:
        return [("D multiplier", a.get("lnorm", a.get("pctn")), tol),
                ("maximum gap ", a["maxgap"], req)]
    return []
