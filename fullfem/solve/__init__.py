"""Nonlinear and linear solvers.

- :mod:`~fullfem.solve.newton`: Newton-Raphson with line search (and its accurate retry);
- :mod:`~fullfem.solve.linear`: the pluggable linear solvers (SuperLU, reused LU, AMG,
  PARDISO, auto) and their registry;
- :mod:`~fullfem.solve.fgmres`: flexible GMRES, refining solves with reused factors;
- :mod:`~fullfem.solve.csr`: the CSR matrix-vector product of GMRES, parallel over rows;
- :mod:`~fullfem.solve.pardiso`: MKL PARDISO's symmetric LDL^T through ctypes;
- :mod:`~fullfem.solve.ordering`: geometric nested-dissection orderings.
"""
