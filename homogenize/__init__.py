"""homogenize: Hill parameters from protocol runs (docs/theory.md section 5, homogenisation).

- :mod:`homogenize.extract` -- P0, load-clamp velocity, isovelocity tension,
  slack-test recovery times and the slack line, from protocol time series.
- :mod:`homogenize.hill_fit` -- lmfit fit of the Hill hyperbola; power maximum.
- :mod:`homogenize.schemas` -- the result tables' columns, keys, units and tolerances.
- :mod:`homogenize.tables` -- result-table rows and CSV I/O.
- :mod:`homogenize.comparison` -- comparison of two table directories
  (CLI: :mod:`homogenize.compare`, ``python -m homogenize.compare NEW_DIR REF_DIR``).
- :mod:`homogenize.calibrate` -- the multi-Hill surrogate (matrix in parallel) calibrated to
  FE load-clamp traces, candidates chosen by leave-one-load-out cross-validation.
- :mod:`homogenize.window_study` -- Hill fits per velocity window; the end of the
  load-redistribution transient from a trace.
- :mod:`homogenize.convergence` -- Richardson extrapolation / GCI for mesh convergence.
"""
from .extract import (IsovelocityWindow, LoadClampWindow, NoSlackError, TraceError,  # noqa: F401
                      isometric_P0, isovelocity_tension, load_clamp_velocity,
                      slack_line_fit, slack_recovery_time)
from .hill_fit import (FitError, HillFit, fit_hill, hill_power_optimum, hill_stress,  # noqa: F401
                       hill_velocity, power_from_points)
from .comparison import ComparisonResult, compare_tables  # noqa: F401
from .schemas import SCHEMAS, write_schema  # noqa: F401
from .tables import read_table, write_table  # noqa: F401
