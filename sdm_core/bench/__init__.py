"""Benchmark suites shipped with the package (`sdm bench ...`): applications of the library, not part of it.

:mod:`sdm_core.bench.refine` runs every installed refinement backend on the procedural families.
"""
