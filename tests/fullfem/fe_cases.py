"""Shared set-ups of the fullfem solver tests: the uniaxial block problem and an active
block's free-free tangent (imported by the test modules beside this file)."""
from fullfem.fe.dofs import DofMap
from fullfem.fe.material import spec_matrix
from fullfem.fe.problem import Problem
from fullfem.mesh.hexmesh import block_mesh
from surrogate.params import load_parameter_set

PS = load_parameter_set()
FAST = PS.fibres["fast"]


def uniaxial_problem(n=(2, 2, 2), size=(20.0, 20.0, 40.0), solver="superlu", stretch="full",
                     volumetric="mean_dilatation"):
    mesh = block_mesh(*size, *n)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(0, 0.0), 0)          # symmetry planes: lateral faces free
    bc.fix(mesh.nodes_where(1, 0.0), 1)
    bc.fix(mesh.nodes_where(2, 0.0), 2)
    grip = bc.rigid_section(mesh.nodes_where(2, size[2]), axis=2, fix_lateral=False)
    prob = Problem(mesh, bc, matrix=spec_matrix(PS.matrix), fibre_params=[FAST], linear_solver=solver,
                   fibre_stretch=stretch, volumetric=volumetric)
    return mesh, prob, grip


def block_tangent(n=(8, 8, 12)):
    """Free-free tangent of an active block clamped at z = 0 with a force-controlled rigid grip, and its NearNull."""
    mesh = block_mesh(40.0, 40.0, 60.0, *n)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    grip = bc.rigid_section(mesh.nodes_where(2, 60.0), axis=2, fix_lateral=True)
    prob = Problem(mesh, bc, matrix=spec_matrix(), fibre_params=[FAST], fibre_of=0)
    prob.set_force(grip, 0.0)                  # force control: the grip's axial equation is free
    return prob.tangent(1e-3, 1.0)
