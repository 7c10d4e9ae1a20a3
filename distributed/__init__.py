"""Scale-out on Ray: ``ucs-run PATH --ray local|ADDRESS`` and a Ray Data predictor.

:func:`~.driver.run_scans_ray` runs what :func:`~ucsnet_deploy.runtime.run.run_scans` runs, the
views on Ray workers and the bookkeeping (locks, records written last, products, reports) on the
driver; :class:`~.data.DepthPredictor` is a callable class for ``ray.data.Dataset.map_batches``.
Nothing here imports Ray until it is used, so that ``--ray`` without Ray says which extra to install.

Measured (two shared, loaded cores; 2 scans x 8 views of 320x256, ``--views 5``):

- features shared through the object store, not recomputed per worker: a view's features took
  42-105 ms to compute and 0.5 ms to read back from the store (4.6 MB a view at 320x256;
  106 MB and 1.3-1.9 s at 1600x1184, about 85 ms to pull across 10 GbE, once per node);
- 2 workers x 1 thread ran 29 views a minute (wall time, Ray's start included), 1 worker x 2
  threads 21 and one process with 2 threads 18: a second thread helps a view little at this
  size (2.0 s against 2.3 s), a second worker nearly doubles the views (hence one thread per
  worker by default).
"""

from .cluster import RayOptions, require_ray

__all__ = ["RayOptions", "require_ray"]
