"""element_loop (32 elements at once through element_lanes, a partial last lane group, a
sub-range) against element_one (one lane), element by element: the lanes' gather, padding,
failed lanes and scatter. The arithmetic itself is checked against central differences and
analytic solutions in test_fe_element.py and the patch tests."""
import numpy as np
import pytest

from fullfem.fe.element import element_loop, element_one
from fullfem.fe.material import mooney_rivlin, neo_hookean, spec_matrix
from fullfem.mesh.hex8 import DN_GAUSS
from fullfem.mesh.hexmesh import block_mesh
from surrogate.hill import isometric_equilibrium
from surrogate.params import load_fibre_params

FIBRES = load_fibre_params()
FP = np.stack([FIBRES["fast"].packed(), FIBRES["slow"].packed()])
MATS = [spec_matrix(), mooney_rivlin(1.25, 0.4, 1000.0), neo_hookean(2.5, 995.0)]


def mixed_block(seed=0):
    """A distorted 2 x 2 x 20 block (80 elements; 77 from element 3: three lane groups of 32, the
    last one partial) with
    every law, fibre and no fibre, varied activation, and element 9 (with parts of its
    neighbours) inverted."""
    m = block_mesh(20.0, 20.0, 200.0, 2, 2, 20)
    rng = np.random.default_rng(seed)
    X = m.nodes + rng.uniform(-1.0, 1.0, m.nodes.shape)
    u = rng.uniform(-0.5, 0.5, X.shape)
    u[:, 2] += 0.03 * X[:, 2]
    ne = m.n_elements
    u[m.hexes[9, 4:], 2] -= 25.0                 # crush element 9 through itself: J < 0
    n0 = rng.normal(size=(ne, 3)) * 0.2 + [0.0, 0.0, 1.0]
    n0 /= np.linalg.norm(n0, axis=1)[:, None]
    lm = np.repeat(np.array([isometric_equilibrium(FP[0])[0], isometric_equilibrium(FP[1])[0]])[rng.integers(0, 2, ne)][:, None], 8, 1)
    lm = lm * (1.0 + 0.01 * rng.standard_normal((ne, 8)))
    return dict(X=X, conn=m.hexes, u=u, mat_of=rng.integers(0, 3, ne), fib_of=rng.integers(-1, 2, ne),
                n0=n0, act=rng.uniform(0.0, 1.0, ne), lm=lm)


@pytest.mark.parametrize("fib_mode, vol_mode", [(2, 0), (1, 0), (2, 1)])
@pytest.mark.parametrize("want_K", [True, False])
def test_lanes_equal_element_one(fib_mode, vol_mode, want_K):
    b = mixed_block()
    ne = b["conn"].shape[0]
    e0, e1 = 3, ne                               # a sub-range: Ke is indexed e - e0
    W = 32                                       # lanes: three groups, the last one partial
    assert (e1 - e0) % W != 0
    law = np.array([m.law for m in MATS])
    par = np.stack([m.params for m in MATS])
    fe, Ke = np.full((ne, 24), 7.0), np.full((e1 - e0, 24, 24), 7.0)
    lm_new, gp = b["lm"].copy(), np.full((ne, 8, 3), 7.0)
    st, th = np.full(ne, -1, np.int64), np.zeros(ne)
    dt = 1e-3
    element_loop(b["X"], b["conn"], b["u"], DN_GAUSS, e0, e1, b["mat_of"], law, par, b["fib_of"], FP, b["n0"],
                 b["act"], b["lm"], dt, want_K, fe, Ke, lm_new, gp, st, th, fib_mode, vol_mode, 0, W)
    assert st[9] == 1 and (st[e0:e1] == 0).sum() > W        # failed and sound elements share lanes
    for e in range(e0, e1):
        fe1, Ke1, gp1 = np.zeros(24), np.zeros((24, 24)), np.full((8, 3), 7.0)
        lm1 = b["lm"][e].copy()
        f = b["fib_of"][e]
        s1, th1 = element_one(b["X"][b["conn"][e]], b["u"][b["conn"][e]], DN_GAUSS, law[b["mat_of"][e]],
                              par[b["mat_of"][e]], FP[max(f, 0)], fib_mode if f >= 0 else 0, b["n0"][e],
                              b["act"][e], b["lm"][e], dt, want_K, fe1, Ke1, lm1, gp1, vol_mode)
        assert st[e] == s1 and th[e] == pytest.approx(th1, rel=1e-14), e
        scale = np.abs(fe1).max() + 1e-300
        np.testing.assert_allclose(fe[e], fe1, rtol=0, atol=1e-12 * scale, err_msg=f"fe of element {e}")
        np.testing.assert_allclose(lm_new[e], lm1, rtol=1e-13, err_msg=f"CE state of element {e}")
        np.testing.assert_allclose(gp[e], gp1, rtol=1e-13, err_msg=f"Gauss-point output of element {e}")
        if want_K:
            np.testing.assert_allclose(Ke[e - e0], Ke1, rtol=0, atol=1e-12 * (np.abs(Ke1).max() + 1e-300),
                                       err_msg=f"Ke of element {e}")
    assert (fe[:e0] == 7.0).all()                # outside the range: untouched


@pytest.mark.parametrize("want_K", [True, False])
def test_shipped_model_path_equals_the_general_path_bit_for_bit(want_K):
    """A lane group whose elements all have the shipped matrix, with mean dilatation and the full
    fibre stretch (the shipped model), evaluates its point functions without the per-lane law
    dispatch (``_spec_full_point_lanes``); one element of another law sends the group down the
    general path. All of the shipped matrix law, the call runs the Gauss-point functions compiled
    for the shipped model alone (``gauss_point_lanes_shipped``); with the other law, the general ones. The shipped
    elements' results are the same bit for bit either way (inverted element, fibre and
    fibre-free elements, varied CE states included)."""
    b = mixed_block(1)
    ne = b["conn"].shape[0]
    law = np.array([m.law for m in MATS])
    par = np.stack([m.params for m in MATS])
    out = []
    for first_law in (0, 2):                     # all the shipped law; element 0 neo-Hookean
        mat_of = np.zeros(ne, np.int64)
        mat_of[0] = first_law
        fe, Ke = np.zeros((ne, 24)), np.zeros((ne, 24, 24))
        lm_new, gp = b["lm"].copy(), np.zeros((ne, 8, 3))
        st, th = np.full(ne, -1, np.int64), np.zeros(ne)
        element_loop(b["X"], b["conn"], b["u"], DN_GAUSS, 0, ne, mat_of, law, par, b["fib_of"], FP, b["n0"],
                     b["act"], b["lm"], 1e-3, want_K, fe, Ke, lm_new, gp, st, th, 2, 0, 0, ne)   # one group
        out.append((fe, Ke, lm_new, gp, st, th))
    assert out[0][4][9] == 1 and (out[0][4] == 0).sum() > ne // 2 and (b["fib_of"] < 0).any()
    for name, fast, general in zip(("fe", "Ke", "lm_new", "gp_out", "status", "theta"), *out):
        assert np.array_equal(fast[1:], general[1:]), name


@pytest.mark.parametrize("overlap", ["lm_new is lm_old", "lm_old inside gp_out", "lm_new inside gp_out"])
def test_outputs_that_share_memory_with_an_input_are_refused(overlap):
    """The Gauss-point functions are compiled for arrays that do not overlap where one is written
    (LLVM's noalias): the kernel refuses a CE-state or Gauss-point output that shares memory with
    a float input or with the other, before anything is computed."""
    b = mixed_block()
    ne = b["conn"].shape[0]
    law = np.array([m.law for m in MATS])
    par = np.stack([m.params for m in MATS])
    fe, Ke = np.zeros((ne, 24)), np.zeros((ne, 24, 24))
    lm_old = b["lm"].copy()
    lm_new, gp = b["lm"].copy(), np.zeros((ne, 8, 3))
    if overlap == "lm_new is lm_old":
        lm_new = lm_old
    elif overlap == "lm_old inside gp_out":      # one buffer: lm_old its first third, gp_out all of it
        big = np.zeros(ne * 24)
        lm_old = big[:ne * 8].reshape(ne, 8)
        lm_old[:] = b["lm"]
        gp = big.reshape(ne, 8, 3)
    else:
        gp = np.zeros((ne, 8, 3))
        lm_new = gp.reshape(-1)[:ne * 8].reshape(ne, 8)
    st, th = np.full(ne, -1, np.int64), np.zeros(ne)
    with pytest.raises(ValueError, match="must not share memory"):
        element_loop(b["X"], b["conn"], b["u"], DN_GAUSS, 0, ne, b["mat_of"], law, par, b["fib_of"], FP, b["n0"],
                     b["act"], lm_old, 1e-3, True, fe, Ke, lm_new, gp, st, th, 2, 0)
    assert (fe == 0.0).all() and (st == -1).all()
