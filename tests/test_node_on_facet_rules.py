"""sliding-node-on-facet pairing rules (FEBio's, read off co36): segment updates in iterations
0 … seg_up, a node kept on its facet's extended patch without segment updates, and the facet a
node in the blind zone of an edge is paired with."""
import numpy as np

from contact_helpers import make_setup, two_blocks
from febkit.mechanics.contact import make_contact


def valley(params):
    """Secondary: two quads x ∈ [0, .5] (facet 0) and [.5, 1] (facet 1) forming a valley along
    x = .5 (z = .3 |x − .5|); primary: one quad whose node ``k`` the tests move."""
    X, blocks, prim, sec = two_blocks(n_low=(2, 1, 1), n_up=(1, 1, 1), pen=0.0)
    comp, model, prob = make_setup(X, blocks, prim, sec, "sliding-node-on-facet",
                                   {"penalty": 1.0, "tolerance": 0.1, **params})
    ci = make_contact(comp, model, prob)
    x = X.copy()
    top = np.unique(sec.conn)
    x[top, 2] = 0.3 * np.abs(X[top, 0] - 0.5)
    p = ci.passes[0]
    assert np.all(x[sec.conn[0], 0] <= 0.5) and np.all(x[sec.conn[1], 0] >= 0.5)
    k = 0
    node = p.S.nodes[k]
    others = [n for n in p.S.nodes if n != node]
    x[others, 2] = 5.0                      # the other primary nodes far above: never paired
    ci.begin_increment(x, 1.0)
    return ci, x, node, k


def at(x, node, px, depth):
    """x with the primary node at (px, .5) at ``depth`` below the valley surface."""
    y = x.copy()
    y[node] = [px, 0.5, 0.3 * abs(px - 0.5) - depth]
    return y


def test_seg_up_updates_in_iterations_0_to_seg_up():
    ci, x, node, k = valley({"seg_up": 1})
    p = ci.passes[0]
    ci.update(at(x, node, 0.3, 0.01), 0)
    assert p.facet[k] == 0
    ci.update(at(x, node, 0.7, 0.01), 1)      # iteration 1 = seg_up: still re-pairs
    assert p.facet[k] == 1
    ci.update(at(x, node, 0.3, 0.01), 2)      # iteration 2: no segment update
    assert p.facet[k] == 1


def test_without_segment_updates_a_node_stays_on_the_extended_facet():
    ci, x, node, k = valley({"seg_up": 1})
    p = ci.passes[0]
    ci.update(at(x, node, 0.3, 0.01), 0)
    assert p.facet[k] == 0
    p.lam[k] = 0.25
    y = at(x, node, 0.7, 0.01)               # inside facet 1, outside facet 0 by far
    ci.update(y, 2)
    assert p.facet[k] == 0                   # kept (not released, not re-paired)
    assert p.rs[k, 0] > 1.5                  # natural coordinates extrapolated
    # gap to facet 0's plane z = .3 (.5 − x), along its unit normal (.3, 0, 1)/|.|
    n = np.array([0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0)
    g = -n @ (y[node] - np.array([0.5, 0.5, 0.0]))
    assert np.isclose(p.gap[k], g, rtol=1e-10)
    assert p.lam[k] == 0.25


def test_blind_zone_node_goes_to_the_facet_it_had_at_the_step_start():
    ci, x, node, k = valley({"seg_up": 0})
    p = ci.passes[0]
    ci.update(at(x, node, 0.3, 0.01), 0)
    assert p.facet[k] == 0
    ci.accept(at(x, node, 0.3, 0.01))        # the step ends on facet 0
    ci.begin_increment(x, 1.0)
    ci.update(at(x, node, 0.7, 0.01), 0)
    assert p.facet[k] == 1
    p.lam[k] = 0.25
    y = at(x, node, 0.5, 0.05)               # below the valley: inside neither facet
    ci.update(y, 1)
    assert p.facet[k] == 0                   # back to the step's facet, at the edge
    assert np.isclose(p.rs[k, 0], 1.0) and p.lam[k] == 0.25
    assert p.gap[k] > 0


def test_blind_zone_node_without_a_step_facet_keeps_its_own():
    ci, x, node, k = valley({"seg_up": 0})
    p = ci.passes[0]
    ci.update(at(x, node, 0.7, 0.01), 0)
    assert p.facet[k] == 1
    ci.update(at(x, node, 0.5, 0.05), 1)
    assert p.facet[k] == 1 and np.isclose(p.rs[k, 0], -1.0)
