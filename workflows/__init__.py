"""workflows: the commands users run (docs/theory.md sections 4-5 end to end).

- :mod:`workflows.pipeline` -- everything (``python -m workflows.pipeline``)
- :mod:`workflows.fibre`, :mod:`workflows.bundle`, :mod:`workflows.crossval` -- the stages
  (:mod:`workflows.single_fiber`: the old name of :mod:`workflows.fibre`, still works)
- :mod:`workflows.cli` -- the options, the console script ``workflows.cli:main``
- :mod:`workflows.config` -- presets and the TOML configuration (strictly validated)
- :mod:`workflows.runner` -- FE cases, case keys and files (resume), serial / dask execution
- :mod:`workflows.integrity` -- checksums: intact cases only are reused; ``--verify DIR``
- :mod:`workflows.stages`, :mod:`workflows.analysis`, :mod:`workflows.figures` -- the science steps
"""
