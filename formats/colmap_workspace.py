"""COLMAP workspaces as scans: ``images/`` beside a sparse model (``sparse/0/``, ``sparse/`` or the
folder itself; binary or text), as COLMAP's mapper leaves them or its undistorter writes them
(``images/``, ``sparse/``, ``stereo/``).

Opening one reads the model and plans the conversion (views in image-name order, pinhole
cameras, depth ranges from the sparse points, source views by MVSNet's score:
:mod:`ucsnet_deploy.colmap.convert`); :meth:`ColmapWorkspaceScan.materialize` writes the scan
in the published layout (undistorting where the camera model distorts) and returns it. A
materialized scan whose source has not changed is reused.

Convention: as :mod:`.base` states it; the world frame and unit are the sparse model's.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ucsnet_deploy.common.errors import ScanError

from .base import Camera, Scan
from .colmap_model import choose_model, find_models, read_model


def detect(path: Path) -> bool:
    """Whether ``path`` holds ``images/`` and a sparse model (and is not an MVSNet scan)."""
    path = Path(path)
    return (not (path / "pair.txt").exists() and (path / "images").is_dir()
            and bool(find_models(path)))


class ColmapWorkspaceScan(Scan):
    """A workspace, planned: cameras and pairs are known, images are converted on
    :meth:`materialize`."""

    def __init__(self, root: Path, plan):
        super().__init__(root=root, name=root.name, pairs=plan.pairs, view_ids=[v.view_id for v in plan.views],
                         missing=dict(plan.missing), pairs_source=plan.model.path)
        self.plan = plan

    def camera(self, view_id: int) -> Camera:
        self.check_view(view_id)
        return self.plan.view(view_id).scan_camera()

    def image_path(self, view_id: int) -> Path:
        """The workspace's own image where its camera is a pinhole; a distorted one exists only
        after :meth:`materialize`."""
        self.check_view(view_id)
        view = self.plan.view(view_id)
        if view.undistort:
            raise ScanError(f"{view.source}: camera {view.camera.camera_id} is {view.camera.model} (distorted): "
                            "the image must be undistorted first (Scan.materialize)")
        return view.source

    def materialize(self, out_dir: Path) -> Scan:
        from ucsnet_deploy.colmap.convert import read_views, source_fingerprint, write_scan

        from .mvsnet import open_scan as open_mvsnet

        out_dir = Path(out_dir)
        for line in self.plan.warnings:  # as ucs-colmap says them (a camera no lens has, ...)
            print(f"warning: {line}", file=sys.stderr)
        fingerprint = source_fingerprint(self.plan)
        try:
            done = read_views(out_dir) if (out_dir / "pair.txt").is_file() else None
        except ScanError:
            done = None
        if done is None or done.get("fingerprint") != fingerprint:
            write_scan(self.plan, out_dir, source=self.root, skip_missing=bool(self.missing))
        scan = open_mvsnet(out_dir, strict=not self.missing)
        scan.name = self.name  # outputs are named after the workspace, not the folder it went to
        # A view left out for its missing image is said by the workspace's file, not the copy's.
        scan.missing.update({vid: exc for vid, exc in self.missing.items() if vid in scan.missing})
        return scan


def open_scan(path, strict: bool = True) -> ColmapWorkspaceScan:
    from ucsnet_deploy.colmap.convert import plan_scan

    root = Path(path)
    model_dir, notes = choose_model(root)
    if model_dir is None:
        raise ScanError(f"{root}: no sparse model (expected sparse/0/ (or another sparse/N) or sparse/ with "
                        "cameras, images and points3D, .bin or .txt)")
    plan = plan_scan(read_model(model_dir), root / "images", strict)
    plan.notes[:0] = notes
    return ColmapWorkspaceScan(root, plan)
