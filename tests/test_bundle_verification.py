"""The 3D bundle against its exact-as-possible 1D counterpart.

With lateral-free grips and the non-isochoric fibre stretch, the bonded 19-fibre
bundle equals the lumped multi-Hill model plus the matrix in parallel to a few 1e-3;
the source configuration's gap (clamped grips, isochoric stretch, about -3.5 % at
p = 0.3) is therefore the clamps' and the isochoric stretch's, not the bundle's.
"""
import pytest

from fullfem.bundle import bundle_specimen, bundle_surrogate
from fullfem.protocols import Specimen
from homogenize.extract import window_velocity
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle


def velocity(df, t_a=0.02, t_b=0.05):
    return window_velocity(df, t_a, t_b)


def test_free_grip_bundle_equals_multi_hill_with_matrix():
    ps = load_parameter_set()
    ref = bundle_specimen(preset="coarse")
    hb = bundle_surrogate(ref, per="type")
    sp = Specimen(ref.mesh, ref.fibre_params, fibre_of=ref.problem.fib_of, group_of=ref.group_of,
                  fibre_stretch="full", grips="free")
    one_d = HillBundle(hb.units, hb.phi, names=hb.names, matrix=ps.matrix)
    assert sp.isometric_state() == pytest.approx(one_d.isometric_stress(), rel=1e-9)
    for p in (0.1, 0.6):
        v3 = velocity(sp.load_clamp(p, duration_s=0.05))
        v1 = velocity(one_d.load_clamp(p, duration_s=0.05, dt_s=1e-4))
        assert v3 == pytest.approx(v1, rel=5e-3), p
