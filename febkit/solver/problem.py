"""The discretised problem built from a Model: element domains, rigid bodies, load curves, the
converged state, and the boundary conditions and loads active in each analysis step.

A :class:`Problem` owns the state (displacements u, rigid-body positions and rotations,
augmentation multipliers); :mod:`febkit.solver.system` builds from it, per time increment, the
system the nonlinear solver iterates on. Node DOFs are ``3·node + component``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..febio.errors import FebError, UnsupportedFeature
from ..mechanics import elements as E
from ..mechanics.loadcurves import LoadCurve as CurveEval
from ..mechanics.materials import create_material
from ..mechanics.rigid import build_rigid_bodies, quat_to_rotvec
from ..model import Model, Value
from .nonlinear import StepFailed

DOF_INDEX = {"x": 0, "y": 1, "z": 2}
RIGID_TRANS = {"x": 0, "y": 1, "z": 2, "Rx": 0, "Ry": 1, "Rz": 2}
RIGID_ROT = {"Ru": 0, "Rv": 1, "Rw": 2}
RIGID_FIXED = ("Rx_dof", "Ry_dof", "Rz_dof", "Ru_dof", "Rv_dof", "Rw_dof")
LOAD_TYPES = {"LOAD": 0, "0": 0, "FOLLOW": 1, "1": 1, "TARGET": 2, "2": 2}


class NegativeJacobianFailure(StepFailed):
    """A negative Jacobian in ``count`` elements (FEBio reports the count in the log)."""

    def __init__(self, reason: str, count: int = 1):
        super().__init__(reason)
        self.count = int(count)


def _num(p, default=0.0):
    if p is None:
        return default
    if isinstance(p, Value):
        p = p.value
    if isinstance(p, str):
        s = p.strip().lower()
        if s in ("true", "yes", "on"):
            return 1.0
        if s in ("false", "no", "off"):
            return 0.0
        return float(p)
    return float(p)


@dataclass
class Block:
    """An element block ready for evaluation: connectivity, domain kernel, fibre directions."""

    name: str
    etype: str
    ids: np.ndarray
    conn: np.ndarray
    material_name: str
    material_id: int
    domain: object
    a0: np.ndarray | None = None
    lm: np.ndarray | None = None  # (ne, 3nn) global DOF numbers (before equation mapping)


class Curves:
    """Load curves of a model, evaluated by id."""

    def __init__(self, model: Model):
        self.curves = {i: CurveEval(c.points, c.interpolate, c.extend)
                       for i, c in model.load_curves.items()}

    def __call__(self, lc, t):
        return 1.0 if lc is None else float(self.curves[lc](t))

    def value(self, p: Value, t: float, default=0.0):
        """A parameter's value at time t (value × lc(t))."""
        if p is None:
            return default
        v = p.value
        scale = self(p.lc, t)
        if isinstance(v, tuple):
            return np.array(v, dtype=float) * scale
        return _num(v) * scale


class Problem:
    """Everything fixed over the analysis: mesh, domains, curves."""

    def __init__(self, model: Model, linear_solver: str = "auto", exact_projection: bool = False):
        self.model = model
        #: sliding-node-on-facet: the exact closest point instead of FEBio's lagged
        #: re-projection of paired nodes (SlidingNodeOnFacet.lagged_projection)
        self.exact_projection = bool(exact_projection)
        self.mesh = model.mesh
        self.X = np.asarray(model.mesh.coords, dtype=float)
        self.nn = len(self.X)
        self.u = np.zeros((self.nn, 3))
        self.curves = Curves(model)
        self.linear_solver_name = linear_solver
        #: wall time spent factoring and solving (seconds; FEBio's "Time in linear solver")
        self.linear_solver_time = 0.0
        self._check_supported()
        self.bodies, self.element_node_body, self.material_body = build_rigid_bodies(model, self.X)
        # body-frame offsets of nodes that move with a body (rigid elements: X − r0)
        self.node_offset = np.zeros((self.nn, 3))
        for b in self.bodies:
            self.node_offset[b.element_nodes] = self.X[b.element_nodes] - b.r0
        self.node_body = self.element_node_body.copy()
        self.body_reactions = np.zeros((len(self.bodies), 6))
        self.blocks = self._make_blocks()
        # rigid element blocks: no stiffness, but contact facets may lie on them (auto-penalty)
        self.rigid_blocks = [Block(b.name, b.type, b.ids, b.conn, b.material,
                                   model.materials[b.material].id, None)
                             for b in self.mesh.blocks
                             if model.materials[b.material].type == "rigid body"]
        self.contacts = {}            # id(component) -> contact interface (kept across steps)
        self.active_contacts = []     # interfaces active in the current analysis step
        self.t = 0.0

    # ------------------------------------------------------------------ set up
    def _check_supported(self):
        model = self.model
        for m in model.materials.values():
            if "mat_axis" in m.params:
                raise UnsupportedFeature(f"mat_axis on material '{m.name}' is not supported yet",
                                         file=model.source)
        for c in model.all_components():
            if c.section == "Initial":
                raise UnsupportedFeature(f"{c.tag} '{c.type}' is not supported by febkit's "
                                         "solver yet", file=model.source)

    def _make_blocks(self):
        from ..mechanics.domains import NegativeJacobian, make_domain
        blocks = []
        for b in self.mesh.blocks:
            mat = self.model.materials[b.material]
            if mat.type == "rigid body":
                continue
            params = {k: (v.value if isinstance(v, Value) else v) for k, v in mat.params.items()
                      if k not in ("fiber", "mat_axis", "density")}
            try:
                material = create_material(mat.type, params, where=f"material '{mat.name}'")
            except FebError as e:
                raise e.located(file=self.model.source)
            three = b.domain.get("@three_field")
            three_field = None if three is None else str(three.value).lower() in ("on", "1", "true", "yes")
            et = E.get_element(b.type)
            a0 = self._fibers(mat, b.conn, et)
            aug = {}
            if "laugon" in b.domain:
                aug["laugon"] = _num(b.domain["laugon"]) != 0
                for key, cast in (("atol", float), ("minaug", int), ("maxaug", int)):
                    if key in b.domain:
                        aug[key] = cast(_num(b.domain[key]))
            try:
                domain = make_domain(material, et, self.X[b.conn], three_field=three_field,
                                     a0=a0, **aug)
                # the system uses each result at once (fe summed, Ke assembled and condensed
                # before the next evaluation), so one set of buffers suffices
                domain.reuse_output_buffers = True
            except NegativeJacobian as e:
                eid = int(b.ids[e.elements[0]])
                raise FebError(f"element {eid} of domain '{b.name}' is inverted or degenerate "
                               f"in the reference configuration (det J = {e.values[0]:.3g})",
                               file=self.model.source,
                               expected="elements with positive volume (check node order)") from None
            blk = Block(b.name, b.type, b.ids, b.conn, mat.name, mat.id, domain, a0)
            nn = b.conn.shape[1]
            blk.lm = (3 * b.conn[:, :, None] + np.arange(3)).reshape(len(b.conn), 3 * nn)
            blocks.append(blk)
        return blocks

    def _fibers(self, mat, conn, et):
        fib = mat.params.get("fiber")
        if fib is None:
            return None
        Xe = self.X[conn]                        # (ne, nn, 3)
        ne, nqp = len(conn), et.nqp
        if isinstance(fib, Value):               # <fiber type="vector">1,0,0</fiber>
            ftype, params = fib.attrs.get("type", "vector"), {"vector": fib}
        else:
            ftype, params = fib.type or "vector", fib.params
        if ftype == "vector":
            v = np.asarray(params["vector"].value, dtype=float)
            a = np.broadcast_to(v / np.linalg.norm(v), (ne, nqp, 3)).copy()
        elif ftype == "local":
            n = [int(x) - 1 for x in np.atleast_1d(params["local"].value)]
            d = Xe[:, n[1]] - Xe[:, n[0]]
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            a = np.repeat(d[:, None, :], nqp, axis=1)
        elif ftype == "spherical":
            c = np.asarray(params["center"].value, dtype=float)
            Xq = np.einsum("qa,ead->eqd", et.N, Xe)
            d = Xq - c
            a = d / np.linalg.norm(d, axis=2, keepdims=True)
        else:
            raise UnsupportedFeature(f"fiber type '{ftype}' on material '{mat.name}'",
                                     file=self.model.source)
        return a

    # ------------------------------------------------------------------ state
    def save_state(self):
        """Converged state for a retry: displacements, time, bodies, augmentation multipliers."""
        return (self.u.copy(), self.t, [getattr(b.domain, "lam", None) is not None
                                        and b.domain.lam.copy() for b in self.blocks],
                [b.copy_state() for b in self.bodies], self.body_reactions.copy())

    def restore_state(self, state):
        self.u, self.t, doms = state[0].copy(), state[1], state[2]
        for b, lam in zip(self.blocks, doms):
            if lam is not False and lam is not None:
                b.domain.lam = lam.copy()
        for b, s in zip(self.bodies, state[3]):
            b.set_state(s)
        self.body_reactions = state[4].copy()

    def rigid_output(self):
        """Per rigid *material*: id, name, COM position, rotation, reaction (semantics §4.7)."""
        out = []
        for m in self.model.rigid_materials():
            b = self.bodies[self.material_body[m.name]]
            out.append({"material_id": m.id, "material_name": m.name, "r": b.r.copy(),
                        "q": b.q.copy(), "rotvec": quat_to_rotvec(b.q), "R": b.R,
                        "F": self.body_reactions[b.index, :3].copy(),
                        "M": self.body_reactions[b.index, 3:].copy()})
        return out

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, x, stiffness: bool):
        """Element force vectors (and stiffness) of every block at current positions x (nn, 3)."""
        out = []
        for b in self.blocks:
            out.append(evaluate_block(b, x[b.conn], stiffness))
        return out

    def element_kinematics(self):
        """Per block: dict of (ne,) Gauss-point means of J, F components and the strain
        energy density ``sed`` (FEBio's element_data J, Fxx … Fzz, sed)."""
        x = self.X + self.u
        out = []
        for b in self.blocks:
            F = b.domain.deformation_gradient(x[b.conn])          # (ne, nqp, 3, 3)
            d = {"J": np.linalg.det(F).mean(axis=1)}
            for i, a in enumerate("xyz"):
                for j, c in enumerate("xyz"):
                    d[f"F{a}{c}"] = F[:, :, i, j].mean(axis=1)
            a0 = getattr(b.domain, "a0", None)
            d["sed"] = b.domain.material.strain_energy(F, a0).mean(axis=1)
            out.append(d)
        return out

    def element_stresses(self):
        """Per block: (ne, 6) mean Gauss-point Cauchy stress (xx,yy,zz,xy,yz,xz)."""
        x = self.X + self.u
        res = []
        for b in self.blocks:
            r = evaluate_block(b, x[b.conn], False)
            s = r.stress.mean(axis=1)
            res.append(np.stack([s[:, 0, 0], s[:, 1, 1], s[:, 2, 2], s[:, 0, 1], s[:, 1, 2],
                                 s[:, 0, 2]], axis=1))
        return res


@dataclass
class BlockResult:
    fe: np.ndarray
    Ke: np.ndarray | None
    stress: np.ndarray


def evaluate_block(b: Block, x, stiffness: bool, assemble=None) -> BlockResult:
    """The one place that calls the domain kernels (febkit.mechanics.domains). ``assemble``:
    an :class:`febkit.solver.assembly.UpperTarget` the block's stiffness goes straight into
    (the result's Ke then holds only the target's kept elements)."""
    from ..mechanics.domains import NegativeJacobian
    try:
        r = (b.domain.evaluate(x, stiffness=stiffness) if assemble is None else
             b.domain.evaluate(x, stiffness=stiffness, assemble=assemble))
    except NegativeJacobian as e:
        bad = np.atleast_1d(getattr(e, "elements", [0]))
        ids = b.ids[bad[:3]]
        raise NegativeJacobianFailure(
            f"negative jacobian in element {', '.join(str(int(i)) for i in ids)} "
            f"(domain {b.name})", count=len(bad)) from None
    return BlockResult(r.fe, r.Ke if stiffness else None, r.sigma)


@dataclass
class StepBCs:
    """Boundary conditions and loads active in one analysis step.

    Generalised DOFs: 3·nn node DOFs, then 6 per rigid body (see febkit.solver.dofs).
    """

    fixed: np.ndarray                                  # (ng,) bool
    prescribed: list = field(default_factory=list)     # node: (dofs, Value, offset array)
    nodal: list = field(default_factory=list)          # (nodes, component or None, Value)
    pressure: list = field(default_factory=list)       # (surface, Value, linear, symmetric)
    body: list = field(default_factory=list)           # body_load components
    rigid_trans: list = field(default_factory=list)    # (body, comp, Value, offset)
    rigid_rot: dict = field(default_factory=dict)      # body -> {comp: (Value, offset)}
    rigid_forces: list = field(default_factory=list)   # (body, comp 0-5, Value, type, F0)
    node_body: np.ndarray | None = None                # (nn,) body of every node, or −1
    t_start: float = 0.0
    t_end: float = 1.0

    def presc_mask(self, ng):
        m = np.zeros(ng, dtype=bool)
        for dofs, _, _ in self.prescribed:
            m[dofs] = True
        return m


def node_set_indices(model: Model, ref: str) -> np.ndarray:
    mesh = model.mesh
    if ref.startswith("@surface:"):
        return mesh.surfaces[ref[9:]].node_indices()
    return mesh.node_sets[ref]


def _rigid_dof(c, table, what):
    d = str(c.get("dof")).strip()
    if d not in table:
        raise FebError(f"{c.tag} '{c.name or c.type}': dof '{d}' is not a {what} DOF",
                       expected="one of " + ", ".join(table))
    return table[d]


def step_bcs(problem: Problem, comps, t_start: float = 0.0, t_end: float = 1.0) -> StepBCs:
    """Collect the components active in a step; attach rigid interfaces (at activation)."""
    model = problem.model
    nn, nb = problem.nn, len(problem.bodies)
    ng = 3 * nn + 6 * nb
    fixed = np.zeros(ng, dtype=bool)
    bcs = StepBCs(fixed, t_start=t_start, t_end=t_end)
    node_body = problem.element_node_body.copy()
    src = model.source

    def body_of(c):
        return problem.bodies[problem.material_body[c.get("rb")]]

    active = []
    for c in comps:
        if c.section == "Contact":
            iface = problem.contacts.get(id(c))
            if iface is None:
                try:
                    from ..mechanics.contact import make_contact
                except ImportError:
                    raise UnsupportedFeature(f"contact interface '{c.name or c.type}' ({c.type})"
                                             " is not supported by febkit's solver yet",
                                             file=src) from None
                iface = problem.contacts[id(c)] = make_contact(c, model, problem)
                if problem.exact_projection and hasattr(iface, "lagged_projection"):
                    iface.lagged_projection = False
            active.append(iface)
        elif c.tag == "bc" and c.type == "zero displacement":
            nodes = node_set_indices(model, c.refs["node_set"])
            for k, name in enumerate(("x_dof", "y_dof", "z_dof")):
                if _num(c.params.get(name), 0) != 0:
                    fixed[3 * nodes + k] = True
        elif c.tag == "bc" and c.type == "prescribed displacement":
            nodes = node_set_indices(model, c.refs["node_set"])
            comp = DOF_INDEX[str(c.get("dof")).strip()]
            dofs = 3 * nodes + comp
            rel = _num(c.params.get("relative"), 0) != 0
            offset = problem.u.reshape(-1)[dofs].copy() if rel else np.zeros(len(dofs))
            bcs.prescribed.append((dofs, c.params["value"], offset))
        elif c.tag == "bc" and c.type == "rigid":
            nodes = node_set_indices(model, c.refs["node_set"])
            b = body_of(c)
            node_body[nodes] = b.index
            x = problem.X[nodes] + problem.u[nodes]
            problem.node_offset[nodes] = (x - b.r) @ b.R      # R^T (x − r), row-wise
        elif c.tag == "nodal_load":
            nodes = node_set_indices(model, c.refs["node_set"])
            if c.type == "nodal_force":
                bcs.nodal.append((nodes, None, c.params["value"]))
            else:
                comp = DOF_INDEX[str(c.get("dof")).strip()]
                bcs.nodal.append((nodes, comp, c.params["scale"]))
        elif c.tag == "surface_load" and c.type == "pressure":
            surf = model.mesh.surfaces[c.refs["surface"]]
            bcs.pressure.append((surf, c.params["pressure"],
                                 _num(c.params.get("linear"), 0) != 0,
                                 _num(c.params.get("symmetric_stiffness"), 1) != 0))
        elif c.tag == "body_load" and c.type == "const":
            bcs.body.append(c)
        elif c.tag == "rigid_bc" and c.type == "rigid_fixed":
            b = body_of(c)
            for k, name in enumerate(RIGID_FIXED):
                if _num(c.params.get(name), 0) != 0:
                    fixed[3 * nn + 6 * b.index + k] = True
        elif c.tag == "rigid_bc" and c.type == "rigid_displacement":
            b = body_of(c)
            k = _rigid_dof(c, DOF_INDEX, "translational")
            rel = _num(c.params.get("relative"), 0) != 0
            off = (b.r[k] - b.r0[k]) if rel else 0.0
            bcs.rigid_trans.append((b.index, k, c.params["value"], off))
        elif c.tag == "rigid_bc" and c.type == "rigid_rotation":
            b = body_of(c)
            k = _rigid_dof(c, RIGID_ROT, "rotational")
            rel = _num(c.params.get("relative"), 0) != 0
            off = quat_to_rotvec(b.q)[k] if rel else 0.0
            bcs.rigid_rot.setdefault(b.index, {})[k] = (c.params["value"], off)
        elif c.tag == "rigid_load" and c.type in ("rigid_force", "rigid_moment"):
            b = body_of(c)
            if c.type == "rigid_force":
                k = _rigid_dof(c, RIGID_TRANS, "translational")
                lt = LOAD_TYPES.get(str(c.get("load_type", "LOAD")).strip().upper())
                if lt is None:
                    raise FebError(f"rigid_force '{c.name}': unknown load_type "
                                   f"'{c.get('load_type')}'", file=src,
                                   expected="LOAD, FOLLOW or TARGET")
            else:
                k = 3 + _rigid_dof(c, RIGID_ROT, "rotational")
                lt = 0
            rel = _num(c.params.get("relative"), 0) != 0
            F0 = problem.body_reactions[b.index, k] if (rel or lt == 2) else 0.0
            bcs.rigid_forces.append((b.index, k, c.params["value"], lt, F0, rel))
        else:
            raise UnsupportedFeature(f"{c.tag} type '{c.type}' is not supported by the solver yet",
                                     file=src)
    # prescribed wins over fixed (nodes and bodies)
    for dofs, _, _ in bcs.prescribed:
        fixed[dofs] = False
    for bi, k, _, _ in bcs.rigid_trans:
        fixed[3 * nn + 6 * bi + k] = False
    for bi, comps_ in bcs.rigid_rot.items():
        body = problem.bodies[bi]
        rot_dofs = 3 * nn + 6 * bi + 3 + np.arange(3)
        for k in comps_:
            fixed[rot_dofs[k]] = False
        free_rot = [k for k in range(3) if k not in comps_ and not fixed[rot_dofs[k]]]
        if free_rot:
            names = ", ".join("Ru Rv Rw".split()[k] for k in free_rot)
            raise FebError(f"rigid body '{body.name}': rotations cannot mix prescribed and free "
                           f"components ({names} free)", file=src,
                           expected="all of Ru, Rv, Rw prescribed or fixed")
    # node BCs on nodes that move with a rigid body
    rigid_dof = np.repeat(node_body >= 0, 3)
    for dofs, _, _ in bcs.prescribed:
        bad = dofs[rigid_dof[dofs]]
        if len(bad):
            n = int(bad[0]) // 3
            raise FebError(f"node {int(model.mesh.node_ids[n])} has a prescribed displacement "
                           f"but moves with rigid body '{problem.bodies[node_body[n]].name}'",
                           file=src, expected="prescribe the rigid body instead")
    fixed[:3 * nn][rigid_dof] = False
    bcs.node_body = node_body
    problem.node_body = node_body
    problem.active_contacts = active
    return bcs
