"""Validation campaigns (``safetouch sweep``, docs/validation.md): families of randomized
cases as scenario files, run on a process pool or Ray, with a statistical statement.

- :mod:`~safetouch.sweep.family`: the family files and the sampler;
- :mod:`~safetouch.sweep.case`: one case's run, its row and safety properties;
- :mod:`~safetouch.sweep.backends`: process pool and Ray, batching, crash capture;
- :mod:`~safetouch.sweep.campaign`: the output folder, appending rows, ``resume``;
- :mod:`~safetouch.sweep.report`: summary, Clopper–Pearson bounds, plots, the table;
- :mod:`~safetouch.sweep.stats`: exact binomial bounds.
"""

from safetouch.sweep.campaign import SweepOptions, run_sweep
from safetouch.sweep.family import available_families, load_family, sample_case
from safetouch.sweep.stats import clopper_pearson_upper

__all__ = [
    "SweepOptions",
    "available_families",
    "clopper_pearson_upper",
    "load_family",
    "run_sweep",
    "sample_case",
]
