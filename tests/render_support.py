"""Writing rendered views by hand into an MVSNet scan (for scenes a test changes view by view)."""

from __future__ import annotations

from pathlib import Path

import cv2

from ucsnet_deploy.formats.base import Camera
from ucsnet_deploy.formats.mvsnet import write_cam, write_pair
from ucsnet_deploy.formats.pfm import write_pfm
from ucsnet_deploy.synth.scene import depth_range


def new_scan(scan: Path, pairs) -> Path:
    """An empty MVSNet scan at ``scan`` (images, cams, depth_gt) with ``pairs`` as its pair.txt."""
    for sub in ("images", "cams", "depth_gt"):
        (scan / sub).mkdir(parents=True)
    write_pair(scan / "pair.txt", pairs)
    return scan


def write_rendered_view(scan: Path, vid: int, image, depth, K, E) -> None:
    """View ``vid``: ``image`` (RGB uint8) as a PNG, its camera with the depth range its rendered
    ``depth`` needs, and that depth as its ground truth (``depth_gt/``)."""
    d_min, interval = depth_range(depth)
    cv2.imwrite(str(scan / "images" / f"{vid:08d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    write_cam(scan / "cams" / f"{vid:08d}_cam.txt", Camera(E, K, d_min, interval))
    write_pfm(scan / "depth_gt" / f"{vid:08d}.pfm", depth)
