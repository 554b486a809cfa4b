"""homogenize: Hill parameters from protocol runs (SPEC section 5, homogenisation).

- :mod:`homogenize.extract` -- P0, load-clamp velocity, isovelocity tension,
  slack-test recovery times and the slack line, from protocol time series.
- :mod:`homogenize.hill_fit` -- lmfit fit of the Hill hyperbola; power maximum.
- :mod:`homogenize.tables` -- result-table schemas, CSV I/O, table comparison
  (CLI: ``python -m homogenize.compare NEW_DIR REF_DIR``).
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
from .tables import (SCHEMAS, ComparisonResult, compare_tables, read_table,  # noqa: F401
                     write_schema, write_table)
