"""Rigid bodies: finite rotations compose as quaternions, rigid motion stays stress-free, and
bad rigid input fails with a clear one-line error."""
from __future__ import annotations

import numpy as np
import pytest

import febkit
from febkit.febio.document import FebDocument
from febkit.febio.errors import FebError
from febkit.mechanics.rigid import (quat_from_cayley, quat_from_rotvec, quat_mul, quat_to_matrix,
                                    quat_to_rotvec)

HALF_PI = np.pi / 2


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_quaternion_algebra():
    qx, qy = quat_from_rotvec([HALF_PI, 0, 0]), quat_from_rotvec([0, HALF_PI, 0])
    np.testing.assert_allclose(quat_to_matrix(qx), rot_x(HALF_PI), atol=1e-15)
    np.testing.assert_allclose(quat_to_matrix(quat_mul(qy, qx)), rot_y(HALF_PI) @ rot_x(HALF_PI),
                               atol=1e-15)
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(quat_to_rotvec(quat_from_rotvec(v)), v, rtol=1e-14)
    # Cayley increment: angle 2 atan(|v|/2)
    c = quat_from_cayley([2.0, 0, 0])
    assert quat_to_rotvec(c)[0] == pytest.approx(2 * np.arctan(1.0))


MODEL = """<?xml version="1.0" encoding="ISO-8859-1"?>
<febio_spec version="4.0">
	<Module type="solid"/>
	<Material>
		<material id="1" name="block" type="neo-Hookean"><E>1</E><v>0.3</v></material>
		<material id="2" name="A" type="rigid body"><density>1</density></material>
		<material id="3" name="B" type="rigid body"><center_of_mass>0.5,0.5,0</center_of_mass></material>
	</Material>
	<Mesh>
		<Nodes name="all">
			<node id="1">0,0,0</node><node id="2">1,0,0</node><node id="3">1,1,0</node><node id="4">0,1,0</node>
			<node id="5">0,0,1</node><node id="6">1,0,1</node><node id="7">1,1,1</node><node id="8">0,1,1</node>
			<node id="9">0,0,2</node><node id="10">1,0,2</node><node id="11">1,1,2</node><node id="12">0,1,2</node>
		</Nodes>
		<Elements type="hex8" name="block"><elem id="1">1,2,3,4,5,6,7,8</elem></Elements>
		<Elements type="hex8" name="plate"><elem id="2">5,6,7,8,9,10,11,12</elem></Elements>
		<NodeSet name="bottom">1,2,3,4</NodeSet>
	</Mesh>
	<MeshDomains>
		<SolidDomain name="block" mat="block"/>
		<SolidDomain name="plate" mat="A"/>
	</MeshDomains>
	<Boundary>
		<bc name="attach" node_set="bottom" type="rigid"><rb>B</rb></bc>
	</Boundary>
	<Rigid>
		<rigid_bc name="fixA" type="rigid_fixed"><rb>A</rb><Rx_dof>1</Rx_dof><Ry_dof>1</Ry_dof><Rz_dof>1</Rz_dof></rigid_bc>
		<rigid_bc name="ru" type="rigid_rotation"><rb>A</rb><dof>Ru</dof><value lc="1">1</value></rigid_bc>
		<rigid_bc name="rv" type="rigid_rotation"><rb>A</rb><dof>Rv</dof><value lc="2">1</value></rigid_bc>
		<rigid_bc name="rw" type="rigid_rotation"><rb>A</rb><dof>Rw</dof><value lc="3">1</value></rigid_bc>
	</Rigid>
	<LoadData>
		<load_controller id="1" type="loadcurve"><points><pt>0,0</pt><pt>1,{a1}</pt><pt>2,{b1}</pt></points></load_controller>
		<load_controller id="2" type="loadcurve"><points><pt>0,0</pt><pt>1,0</pt><pt>2,{b2}</pt></points></load_controller>
		<load_controller id="3" type="loadcurve"><points><pt>0,0</pt><pt>1,0</pt><pt>2,{b3}</pt></points></load_controller>
	</LoadData>
	<Step>
		<step id="1"><Control><time_steps>10</time_steps><step_size>0.1</step_size>
			<solver type="solid"><dtol>1e-9</dtol><etol>1e-12</etol><rtol>1e-14</rtol></solver></Control></step>
		<step id="2"><Control><time_steps>10</time_steps><step_size>0.1</step_size>
			<solver type="solid"><dtol>1e-9</dtol><etol>1e-12</etol><rtol>1e-14</rtol></solver></Control></step>
	</Step>
</febio_spec>
"""


def composed_rotation_model():
    final = quat_to_rotvec(quat_mul(quat_from_rotvec([0, HALF_PI, 0]), quat_from_rotvec([HALF_PI, 0, 0])))
    text = MODEL.format(a1=HALF_PI, b1=final[0], b2=final[1], b3=final[2])
    return FebDocument.from_bytes(text.encode(), "rot.feb").to_model()


def test_rotation_90_x_then_90_y_composes_and_stays_stress_free():
    model = composed_rotation_model()
    res = febkit.solve(model)
    assert res.termination == "normal", res.error
    R_expected = rot_y(HALF_PI) @ rot_x(HALF_PI)
    rb = res.final.rigid
    A = next(r for r in rb if r["material_name"] == "A")
    B = next(r for r in rb if r["material_name"] == "B")
    np.testing.assert_allclose(A["R"], R_expected, atol=1e-12)
    # the free body B (attached only through the deformable block) followed: same rotation
    np.testing.assert_allclose(B["R"], R_expected, atol=1e-7)
    # every node moved rigidly about A's centre of mass (0.5, 0.5, 1.5)
    X = model.mesh.coords
    c = np.array([0.5, 0.5, 1.5])
    x = X + res.final.u
    np.testing.assert_allclose(x, (X - c) @ R_expected.T + c, atol=1e-7)
    # objectivity: no stress from a rigid motion
    assert np.abs(res.final.element_stress([1])).max() < 1e-7
    # half way (after step 1) it is a 90 degree rotation about x
    s1 = res.states[10]
    np.testing.assert_allclose(next(r for r in s1.rigid if r["material_name"] == "A")["R"],
                               rot_x(HALF_PI), atol=1e-12)


def load(text):
    return FebDocument.from_bytes(text.encode(), "bad.feb").to_model()


def test_mixed_prescribed_and_free_rotation_is_an_error():
    text = MODEL.format(a1=1, b1=1, b2=0, b3=0).replace(
        '<rigid_bc name="rv" type="rigid_rotation"><rb>A</rb><dof>Rv</dof><value lc="2">1</value></rigid_bc>', "")
    with pytest.raises(FebError, match=r"rigid body 'A': rotations cannot mix prescribed and free "
                                       r"components \(Rv free\)"):
        febkit.solve(load(text))


def test_rigid_interface_on_prescribed_node_is_an_error():
    text = MODEL.format(a1=1, b1=1, b2=0, b3=0).replace(
        "</Boundary>", '<bc name="p" node_set="bottom" type="prescribed displacement"><dof>x</dof>'
                       '<value>0.1</value></bc>\n\t</Boundary>')
    with pytest.raises(FebError, match=r"node 1 has a prescribed displacement but moves with "
                                       r"rigid body 'B'"):
        febkit.solve(load(text))


def test_rigid_constraint_naming_missing_material():
    text = MODEL.format(a1=1, b1=1, b2=0, b3=0).replace("<rb>A</rb><dof>Ru</dof>", "<rb>femur</rb><dof>Ru</dof>")
    with pytest.raises(FebError) as exc:
        load(text)
    msg = str(exc.value)
    assert "material 'femur' is not defined" in msg
    assert "rigid_bc[name=ru]" in msg and msg.startswith("bad.feb:")


def test_rb_must_be_rigid_material():
    text = MODEL.format(a1=1, b1=1, b2=0, b3=0).replace("<rb>A</rb><dof>Ru</dof>", "<rb>block</rb><dof>Ru</dof>")
    with pytest.raises(FebError, match=r"rb 'block' is material 'block' of type 'neo-Hookean'"):
        load(text)


BODY_LOAD = """<?xml version="1.0" encoding="ISO-8859-1"?>
<febio_spec version="4.0">
	<Module type="solid"/>
	<Material>
		<material id="1" name="block" type="neo-Hookean"><density>1</density><E>1</E><v>0.3</v></material>
		<material id="2" name="R" type="rigid body"><density>2</density><center_of_mass>{com}</center_of_mass></material>
	</Material>
	<Mesh>
		<Nodes name="all">
			<node id="1">0,0,0</node><node id="2">1,0,0</node><node id="3">1,1,0</node><node id="4">0,1,0</node>
			<node id="5">0,0,1</node><node id="6">1,0,1</node><node id="7">1,1,1</node><node id="8">0,1,1</node>
			<node id="9">3,0,0</node><node id="10">4,0,0</node><node id="11">4,1,0</node><node id="12">3,1,0</node>
			<node id="13">3,0,1</node><node id="14">4,0,1</node><node id="15">4,1,1</node><node id="16">3,1,1</node>
		</Nodes>
		<Elements type="hex8" name="block"><elem id="1">1,2,3,4,5,6,7,8</elem></Elements>
		<Elements type="hex8" name="rigid"><elem id="2">9,10,11,12,13,14,15,16</elem></Elements>
		<NodeSet name="bottom">1,2,3,4</NodeSet>
	</Mesh>
	<MeshDomains>
		<SolidDomain name="block" mat="block"/>
		<SolidDomain name="rigid" mat="R"/>
	</MeshDomains>
	<Boundary>
		<bc name="fix" node_set="bottom" type="zero displacement"><x_dof>1</x_dof><y_dof>1</y_dof><z_dof>1</z_dof></bc>
	</Boundary>
	<Rigid>
		<rigid_bc name="fixR" type="rigid_fixed"><rb>R</rb><Rx_dof>1</Rx_dof><Ry_dof>1</Ry_dof><Rz_dof>1</Rz_dof><Ru_dof>1</Ru_dof><Rv_dof>1</Rv_dof><Rw_dof>1</Rw_dof></rigid_bc>
	</Rigid>
	<Loads>
		<body_load type="const"><x>0</x><y>0</y><z lc="1">0.1</z></body_load>
	</Loads>
	<LoadData>
		<load_controller id="1" type="loadcurve"><points><pt>0,0</pt><pt>1,1</pt></points></load_controller>
	</LoadData>
	<Step>
		<step id="1"><Control><time_steps>2</time_steps><step_size>0.5</step_size></Control></step>
	</Step>
</febio_spec>
"""


@pytest.mark.parametrize("com", ["3.5,0.5,0.5", "3,0,0"])
def test_body_load_acts_on_rigid_elements_and_shows_in_the_reaction(com):
    """A body load also loads a rigid body's own elements (FEBio: co36's fixed rigid shell
    reports its weight): the fixed body's reaction is ρ V b, with the moment of that load about
    the centre of mass (the element's centroid is at (3.5, 0.5, 0.5))."""
    model = FebDocument.from_bytes(BODY_LOAD.format(com=com).encode(), "bl.feb").to_model()
    res = febkit.solve(model)
    assert res.termination == "normal", res.error
    rb = res.final.rigid[0]
    np.testing.assert_allclose(rb["F"], [0.0, 0.0, 2.0 * 0.1], atol=1e-12)
    a = np.array([3.5, 0.5, 0.5]) - np.array([float(v) for v in com.split(",")])
    np.testing.assert_allclose(rb["M"], np.cross(a, [0.0, 0.0, 0.2]), atol=1e-12)


def test_rigid_touching_blocks_are_condensed_onto_their_generalised_dofs():
    """An element with nodes on rigid bodies reaches the free node DOFs and each body's six
    DOFs: its matrix is condensed to those (tet4 with three nodes on one body: 3 + 6 = 9
    columns, not 4 per node DOF), and equals the dense Tᵀ K T of the full map."""
    from febkit.solver.dofs import BlockMap, DofMap

    nn, nb = 7, 2
    node_body = np.array([-1, 0, 0, 0, -1, 1, 1])
    ng = 3 * nn + 6 * nb
    fixed = np.zeros(ng, bool)
    fixed[3 * 4 + 2] = True                       # a fixed free-node DOF: not an equation
    dm = DofMap(nn, nb, node_body, fixed, np.zeros(ng, bool))
    rng = np.random.default_rng(4)
    x = rng.standard_normal((nn, 3))
    C = dm.coefficients(x, rng.standard_normal((nb, 3)))
    conn = np.array([[0, 1, 2, 3], [4, 0, 5, 6], [1, 2, 5, 3], [0, 4, -1, -1]])
    lm = np.where(conn[:, :, None] >= 0, 3 * conn[:, :, None] + np.arange(3), -1).reshape(4, -1)
    bm = BlockMap(lm, dm)
    assert list(bm.pure) == [3] and list(bm.rig) == [0, 1, 2]
    # element 0: 3 free DOFs + body 0; element 1: 6 free + body 1; element 2: both bodies
    assert bm.W == 12 and list((bm.g_rig >= 0).sum(axis=1)) == [9, 12, 12]
    K = rng.standard_normal((4, 12, 12))
    K = K + K.transpose(0, 2, 1)
    (Kp, rows), (Kr, _) = bm.matrices(K, C)
    assert Kp is K and list(rows) == [3]
    gi = bm.generalised_indices()[1]
    for r, e in enumerate(bm.rig):
        T = np.zeros((12, ng))                    # node DOF i = Σ_g T[i, g] generalised g
        for i, d in enumerate(lm[e]):
            if d >= 0:
                for p in range(4):
                    if dm.G[d, p] >= 0:
                        T[i, dm.G[d, p]] += C[d, p]
        ref = T.T @ K[e] @ T
        got = np.zeros((ng, ng))
        m = gi[r] >= 0
        got[np.ix_(gi[r][m], gi[r][m])] = Kr[r][np.ix_(m, m)]
        np.testing.assert_allclose(got, ref, atol=1e-12)
        assert np.count_nonzero(m) == len(np.unique(np.nonzero(T)[1]))
    Rg = np.zeros(ng)
    fe = rng.standard_normal((4, 12))
    bm.add_vector(Rg, fe, C)
    ref = np.zeros(ng)
    for e in range(4):
        for i, d in enumerate(lm[e]):
            if d >= 0:
                for p in range(4):
                    if dm.G[d, p] >= 0:
                        ref[dm.G[d, p]] += C[d, p] * fe[e, i]
    np.testing.assert_allclose(Rg, ref, atol=1e-12)
    # the transform of other coefficients (bodies moved) through the placements found once
    C2 = dm.coefficients(x + 0.1, rng.standard_normal((nb, 3)))
    T2 = bm.rig_transform(C2)
    for r, e in enumerate(bm.rig):
        for i, d in enumerate(lm[e]):
            want = np.zeros(bm.W)
            if d >= 0:
                for p in range(4):
                    if dm.G[d, p] >= 0:
                        want[list(bm.g_rig[r]).index(dm.G[d, p])] = C2[d, p]
            np.testing.assert_array_equal(T2[r, i], want)


def test_compiled_condensation_equals_the_dense_products_for_any_matrix(monkeypatch):
    """Tᵀ K T by the compiled kernel (T's at most 4 entries per row) equals the dense batched
    products for unsymmetric matrices (frictional contact blocks) too, and the numpy path
    gives the dense result when the kernels are off."""
    from febkit.mechanics import kernels
    from febkit.solver.dofs import BlockMap, DofMap

    if not kernels.available():
        pytest.skip("numba kernels unavailable")
    nn, nb = 9, 2
    node_body = np.array([-1, 0, 0, 0, -1, 1, 1, -1, 1])
    ng = 3 * nn + 6 * nb
    fixed = np.zeros(ng, bool)
    fixed[[3 * 4 + 2, 3 * 7]] = True
    dm = DofMap(nn, nb, node_body, fixed, np.zeros(ng, bool))
    rng = np.random.default_rng(7)
    C = dm.coefficients(rng.standard_normal((nn, 3)), rng.standard_normal((nb, 3)))
    conn = rng.integers(0, nn, (300, 4))
    conn[::7, 3] = -1                                            # padded rows
    lm = np.where(conn[:, :, None] >= 0, 3 * conn[:, :, None] + np.arange(3), -1).reshape(300, -1)
    bm = BlockMap(lm, dm)
    assert len(bm.rig) > 250
    K = rng.standard_normal((300, 12, 12))                      # not symmetric
    got = bm.rig_matrix(K, C)
    ref = bm.rig_matrix_dense(K, C)
    assert got.shape == ref.shape == (len(bm.rig), bm.W, bm.W)
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    monkeypatch.setitem(kernels._STATE, "ok", False)
    np.testing.assert_array_equal(bm.rig_matrix(K, C), ref)
