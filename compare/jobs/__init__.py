"""The jobs a user runs (``icidr validate``, ``fit``, ``invert``, ``loop``, ``map``,
``beyond``, ``kolmogorov``, ``paper``, ``smoke``, ``movie``), built on :mod:`compare.cg` and
:mod:`compare.stats`; their shared path (progress, the DEM ensembles, ``COMPLETE``) is
:mod:`compare.jobs.job`."""
