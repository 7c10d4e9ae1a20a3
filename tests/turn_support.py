"""A view of a scan stored turned, as a phone stores a photo held sideways: its image turned by
quarter turns (losslessly, as a PNG) and its cam file describing the stored image exactly."""

from __future__ import annotations

from pathlib import Path

import cv2

from ucsnet_deploy.formats.mvsnet import find_image, read_cam, write_cam
from ucsnet_deploy.runtime.turns import turn_camera, turn_image


def store_turned(scan: Path, vid: int, k: int) -> None:
    """Rewrite view ``vid`` of the MVSNet scan ``scan`` turned ``k`` quarter turns clockwise."""
    path = find_image(scan, vid)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, path
    cam_file = scan / "cams" / f"{vid:08d}_cam.txt"
    write_cam(cam_file, turn_camera(read_cam(cam_file), k, image.shape[:2]))
    path.unlink()
    assert cv2.imwrite(str(path.with_suffix(".png")), turn_image(image, k))
