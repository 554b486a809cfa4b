"""fullfem package: 3D hex8 Q1/P0 finite elements with Hill fibres (um, kPa, s, nN).

Core API: :class:`Mesh` / :func:`block_mesh`, materials (:func:`spec_matrix`,
:func:`mooney_rivlin`, :func:`neo_hookean`), :class:`DofMap` (Dirichlet data and
rigid sections), :class:`Problem` (load steps, CE state, reactions) and
:class:`ConvergenceError`.
"""
from .dofs import DofError, DofMap, RigidSection
from .material import Material, MaterialError, mooney_rivlin, neo_hookean, spec_matrix
from .mesh import Mesh, MeshError, block_mesh
from .problem import Problem, ProblemError, StepResult
from .solver import ConvergenceError, LinearSolverError

__all__ = ["ConvergenceError", "DofError", "DofMap", "LinearSolverError", "Material", "MaterialError",
           "Mesh", "MeshError", "Problem", "ProblemError", "RigidSection", "StepResult", "block_mesh",
           "mooney_rivlin", "neo_hookean", "spec_matrix"]
