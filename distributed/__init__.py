"""Scale-out on Ray: ``ucs-run PATH --ray local|ADDRESS`` and a Ray Data predictor.

:func:`~.driver.run_scans_ray` runs what :func:`~ucsnet_deploy.runtime.run.run_scans` runs, the
views on Ray workers and the bookkeeping (locks, records written last, products, reports) on the
driver; :class:`~.data.DepthPredictor` is a callable class for ``ray.data.Dataset.map_batches``.
Nothing here imports Ray until it is used, so that ``--ray`` without Ray says which extra to install.
"""

from .cluster import RayOptions, require_ray

__all__ = ["RayOptions", "require_ray"]
