"""``ucs-colmap`` on hostile COLMAP projects (a review's findings): points, ids and
cross-references a model cannot hold, cameras that do not fit their own observations, names that
alias, depth ranges and sources ``ucs-run`` would refuse, models it would have dropped, options
checked late. Each refusal is one line naming the file and line (or byte), exit 2, nothing
written.

The base workspace is a small generated scene (:func:`~ucsnet_deploy.synth.scene.synthesize`):
sparse points sampled from its true depth maps, each observed where the true camera sees it.
"""

from __future__ import annotations

import json
import shutil
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ucsnet_deploy.colmap.cli import main
from ucsnet_deploy.formats.mvsnet import read_cam, read_pair
from ucsnet_deploy.formats.pfm import read_pfm
from ucsnet_deploy.synth.scene import synthesize

from test_runtime import leftovers

W, H, VIEWS = 160, 128, 4
NAMES = [f"img{i}.jpg" for i in range(VIEWS)]


@dataclass
class Model:
    """A COLMAP model as plain lists, written as text with no comment lines: ``cameras.txt``
    line 1 is the camera, ``images.txt`` lines ``2k + 1`` and ``2k + 2`` image ``k``,
    ``points3D.txt`` line ``j + 1`` point ``j``."""

    camera: list  # fx fy cx cy (COLMAP pixels)
    qvecs: list  # per image (w, x, y, z), world to camera
    tvecs: list
    names: list
    obs: list  # per image [(u, v, point id)]
    points: list  # [(xyz, [(image id, 2D index)])], point id = index + 1
    camera_id: int = 1
    image_ids: list = field(default_factory=lambda: list(range(1, VIEWS + 1)))

    def write(self, folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        params = " ".join(map(repr, map(float, self.camera)))
        (folder / "cameras.txt").write_text(f"{self.camera_id} PINHOLE {W} {H} {params}\n")
        lines = []
        for k, iid in enumerate(self.image_ids):
            lines.append(f"{iid} {' '.join(map(repr, map(float, self.qvecs[k])))} "
                         f"{' '.join(map(repr, map(float, self.tvecs[k])))} {self.camera_id} {self.names[k]}")
            lines.append(" ".join(f"{u!r} {v!r} {p}" for u, v, p in self.obs[k]))
        (folder / "images.txt").write_text("\n".join(lines) + "\n")
        (folder / "points3D.txt").write_text("".join(
            f"{j + 1} {' '.join(map(repr, map(float, X)))} 128 128 128 0.5 "
            + " ".join(f"{i} {k}" for i, k in track) + "\n" for j, (X, track) in enumerate(self.points)))
        return folder


def quaternion(R) -> tuple:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (w, x, y, z) if w >= 0 else (-w, -x, -y, -z)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The scene's images and cameras, and its model (as :class:`Model` data)."""
    root = tmp_path_factory.mktemp("colmap-hostile2")
    synthesize(root / "syn", seed=5, views=VIEWS, width=W, height=H)
    cams = [read_cam(root / "syn" / "cams" / f"{i:08d}_cam.txt") for i in range(VIEWS)]
    K = cams[0].intrinsic
    rng = np.random.default_rng(0)
    xyz = []
    for i, cam in enumerate(cams):
        depth = read_pfm(root / "syn" / "depth_gt" / f"{i:08d}.pfm")
        for _ in range(50):
            u, v = int(rng.integers(0, W)), int(rng.integers(0, H))
            z = float(depth[v, u])
            if np.isfinite(z) and z > 0:
                Xc = np.linalg.solve(K, [u, v, 1.0]) * z
                xyz.append(cam.extrinsic[:3, :3].T @ (Xc - cam.extrinsic[:3, 3]))
    obs = [[] for _ in cams]
    points = []
    for j, X in enumerate(xyz):
        track = []
        for i, cam in enumerate(cams):
            xc = cam.extrinsic[:3, :3] @ X + cam.extrinsic[:3, 3]
            u, v = (K @ xc)[:2] / xc[2]
            if xc[2] > 0 and -0.5 <= u <= W - 0.5 and -0.5 <= v <= H - 0.5:
                obs[i].append((float(u) + 0.5, float(v) + 0.5, j + 1))  # COLMAP: +0.5
                track.append((i + 1, len(obs[i]) - 1))
        points.append((X, track))
    model = Model([K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5],
                  [quaternion(c.extrinsic[:3, :3]) for c in cams], [c.extrinsic[:3, 3] for c in cams],
                  list(NAMES), obs, points)
    return root, model, cams


def workspace(tmp_path, base, model=None, sparse="sparse/0") -> Path:
    root, base_model, _ = base
    ws = tmp_path / "ws"
    (ws / "images").mkdir(parents=True)
    for i, name in enumerate(NAMES):
        shutil.copy(root / "syn" / "images" / f"{i:08d}.jpg", ws / "images" / name)
    (model or base_model).write(ws / sparse)
    return ws


def copy(model: Model) -> Model:
    import copy as _copy

    return _copy.deepcopy(model)


def refused(capsys, tmp_path, *argv, expect, out=None):
    out = out or tmp_path / "out"
    rc = main([str(a) for a in argv] + ["--out", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [s for s in lines if s.startswith("error: ")]
    assert rc == 2, lines
    assert errors == lines[-1:] and not any("Traceback" in s or "internal error" in s for s in lines), lines
    for piece in expect:
        assert piece in errors[0], errors
    assert not out.exists() and not leftovers(tmp_path)
    return errors[0], lines


def converted(capsys, tmp_path, *argv):
    out = tmp_path / "out"
    assert main([str(a) for a in argv] + ["--out", str(out)]) == 0, capsys.readouterr().err
    return out, capsys.readouterr().err


def test_the_base_workspace_converts_and_its_pair_file_is_one_ucs_run_reads(tmp_path, capsys, base):
    out, _ = converted(capsys, tmp_path, workspace(tmp_path, base))
    pairs = read_pair(out / "pair.txt")
    assert len(pairs) == VIEWS and all(len(s) == VIEWS - 1 for _, s in pairs)
    assert all(np.isfinite(score) and score > 0 for _, s in pairs for _, score in s)


# --------------------------------------------------------------------------------------------
# 1. Points: non-finite or huge coordinates


def binary_workspace(tmp_path, base) -> Path:
    from ucsnet_deploy.formats.colmap_model import read_model, write_model

    ws = workspace(tmp_path, base)
    folder = ws / "sparse" / "0"
    model = read_model(folder)
    for f in folder.iterdir():
        f.unlink()
    write_model(folder, model)
    return ws


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 1e200])
def test_a_point_with_a_non_finite_or_huge_coordinate_in_points3D_bin_is_refused_naming_its_byte(value, tmp_path,
                                                                                                 capsys, base):
    ws = binary_workspace(tmp_path, base)
    path = ws / "sparse" / "0" / "points3D.bin"
    data = bytearray(path.read_bytes())
    struct.pack_into("<d", data, 8 + 8, value)  # the count, the first point's id, then its X
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, ws, expect=[f"{path} (byte 16)", "point 1", "X Y Z"])


def test_a_huge_finite_point_in_points3D_txt_is_refused_naming_its_line(tmp_path, capsys, base):
    model = copy(base[1])
    X, track = model.points[2]
    model.points[2] = (np.array([1e200, X[1], X[2]]), track)
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=[f"{ws / 'sparse' / '0' / 'points3D.txt'}:3:", "point 3", "1e+200"])


# --------------------------------------------------------------------------------------------
# 2. Ids beyond COLMAP's types


def edit_token(path: Path, line: int, token: int, value: str) -> None:
    """Field ``token`` (0-based) of 1-based ``line`` set to ``value``."""
    lines = path.read_text().split("\n")
    fields = lines[line - 1].split()
    fields[token] = value
    lines[line - 1] = " ".join(fields)
    path.write_text("\n".join(lines))


@pytest.mark.parametrize("file, line, token, value", [
    ("cameras.txt", 1, 0, "5000000000"),  # CAMERA_ID: uint32
    ("images.txt", 1, 8, "5000000000"),  # an image's CAMERA_ID
    ("images.txt", 3, 0, "5000000000"),  # IMAGE_ID: uint32
    ("points3D.txt", 1, 0, "99999999999999999999999"),  # POINT3D_ID: uint64 at most
    ("images.txt", 2, 2, "99999999999999999999999"),  # an image's 2D point's POINT3D_ID
], ids=["camera-id", "image-camera-id", "image-id", "point-id", "2d-point3d-id"])
def test_an_id_beyond_colmaps_range_is_a_range_error_naming_the_line(file, line, token, value, tmp_path, capsys,
                                                                     base):
    ws = workspace(tmp_path, base)
    path = ws / "sparse" / "0" / file
    edit_token(path, line, token, value)
    refused(capsys, tmp_path, ws, expect=[f"{path}:{line}:", value, "out of range"])


@pytest.mark.parametrize("element, value", [(0, "99999999999999999999"), (1, "4294967296")],
                         ids=["track-image-id", "track-point2d-idx"])
def test_a_track_element_beyond_uint32_is_a_range_error_naming_the_line(element, value, tmp_path, capsys, base):
    ws = workspace(tmp_path, base)
    path = ws / "sparse" / "0" / "points3D.txt"
    edit_token(path, 1, 8 + element, value)
    refused(capsys, tmp_path, ws, expect=[f"{path}:1:", value, "out of range", "4294967295"])


def test_a_binary_point_id_beyond_the_range_is_refused_naming_its_byte(tmp_path, capsys, base):
    ws = binary_workspace(tmp_path, base)
    path = ws / "sparse" / "0" / "points3D.bin"
    data = bytearray(path.read_bytes())
    struct.pack_into("<Q", data, 8, (1 << 64) - 5)
    path.write_bytes(bytes(data))
    refused(capsys, tmp_path, ws, expect=[f"{path} (byte 8)", "out of range"])


# --------------------------------------------------------------------------------------------
# 3. Images and points that disagree on an observation


def first_track(model: Model):
    j = next(j for j, (_, t) in enumerate(model.points) if t)
    return j, model.points[j][1][0]


def test_a_track_naming_a_2d_point_the_image_does_not_have_is_refused(tmp_path, capsys, base):
    model = copy(base[1])
    j, (iid, _) = first_track(model)
    X, track = model.points[j]
    model.points[j] = (X, [(iid, len(model.obs[iid - 1]) + 5)] + track[1:])
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=[f"points3D.txt:{j + 1}:", f"image {iid}",
                                          f"{len(model.obs[iid - 1])} 2D points"])


def test_an_image_s_2d_point_naming_a_point_no_track_holds_is_refused(tmp_path, capsys, base):
    model = copy(base[1])
    u, v, _ = model.obs[1][0]
    model.obs[1].append((u, v, 777777))  # a point nobody defines
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=["images.txt:4:", "777777", "does not define"])


def test_a_track_its_image_does_not_point_back_to_is_refused(tmp_path, capsys, base):
    model = copy(base[1])
    j, (iid, idx) = first_track(model)
    u, v, _ = model.obs[iid - 1][idx]
    model.obs[iid - 1][idx] = (u, v, -1)  # the image says: this 2D point observes nothing
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=[f"points3D.txt:{j + 1}:", f"point {j + 1}", "-1"])


def test_an_image_s_2d_point_its_point_s_track_does_not_name_is_refused(tmp_path, capsys, base):
    model = copy(base[1])
    j, (iid, idx) = first_track(model)
    X, track = model.points[j]
    model.points[j] = (X, track[1:])  # the point forgets the observation; the image keeps it
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=[f"images.txt:{2 * iid}:", f"names point {j + 1}", "track"])


# --------------------------------------------------------------------------------------------
# 4. Cameras that do not fit their own observations


def test_poses_written_camera_to_world_are_refused_naming_the_view_and_the_likely_cause(tmp_path, capsys, base):
    model = copy(base[1])
    for k, cam in enumerate(base[2]):
        R, t = cam.extrinsic[:3, :3], cam.extrinsic[:3, 3]
        model.qvecs[k], model.tvecs[k] = quaternion(R.T), -R.T @ t
    ws = workspace(tmp_path, base, model)
    msg, _ = refused(capsys, tmp_path, ws, expect=["images.txt", "camera-to-world"])
    assert any(f"image {n}" in msg for n in NAMES[1:]), msg  # view 0 is at the origin: its inverse is itself


def test_swapped_principal_point_is_refused_naming_the_cause(tmp_path, capsys, base):
    model = copy(base[1])
    fx, fy, cx, cy = model.camera
    model.camera = [fx, fy, cy, cx]
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=["images.txt", "image img0.jpg", "cx and cy swapped"])


def test_observations_with_the_noise_of_a_real_model_are_taken(tmp_path, capsys, base):
    model = copy(base[1])
    rng = np.random.default_rng(1)
    # 1.2 px per axis (a median of 1.4 px): several times a real model's error.
    model.obs = [[(u + rng.normal(0, 1.2), v + rng.normal(0, 1.2), p) for u, v, p in o] for o in model.obs]
    converted(capsys, tmp_path, workspace(tmp_path, base, model))


def test_a_huge_quaternion_is_the_rotation_of_its_direction_without_a_warning(tmp_path, capsys, base):
    model = copy(base[1])
    model.qvecs = [tuple(1e200 * np.array(q)) for q in model.qvecs]
    ws = workspace(tmp_path, base, model)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, _ = converted(capsys, tmp_path, ws)
    for i, cam in enumerate(base[2]):
        E = read_cam(out / "cams" / f"{i:08d}_cam.txt").extrinsic
        np.testing.assert_allclose(E[:3, :3], cam.extrinsic[:3, :3], atol=1e-9)


# --------------------------------------------------------------------------------------------
# 5. Names that alias one file


@pytest.mark.parametrize("alias", ["./img0.jpg", ".//img0.jpg", "img0.jpg/", "img0.jpg/."])
def test_a_second_spelling_of_one_image_name_is_refused_naming_its_line(alias, tmp_path, capsys, base):
    model = copy(base[1])
    model.names[1] = alias
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=[f"{ws / 'sparse' / '0' / 'images.txt'}:3:", repr(alias)])


def test_an_image_name_with_a_backslash_is_refused_as_the_readme_says(tmp_path, capsys, base):
    model = copy(base[1])
    model.names[1] = "im\\g1.jpg"
    ws = workspace(tmp_path, base, model)
    (ws / "images" / "img1.jpg").rename(ws / "images" / "im\\g1.jpg")
    refused(capsys, tmp_path, ws, expect=["images.txt:3:", "backslash"])


# --------------------------------------------------------------------------------------------
# 6. Depth ranges and sources ucs-run would refuse


def test_a_depth_range_ucs_run_would_refuse_is_refused_naming_the_view(tmp_path, capsys, base):
    from ucsnet_deploy.formats.base import MAX_DEPTH_RATIO

    model = copy(base[1])
    # One point in eight pulled to 0.0005 x its position: towards view 0's centre (the world
    # origin), on its ray, so view 0 still sees it where it did.
    for j in range(0, len(model.points), 8):
        X, track = model.points[j]
        model.points[j] = (X * 0.0005, track)
    z = np.array([X[2] for X, t in model.points if any(i == 1 for i, _ in t)])
    assert np.percentile(z, 99) / np.percentile(z, 1) > MAX_DEPTH_RATIO  # the range really is too wide
    ws = workspace(tmp_path, base, model)
    refused(capsys, tmp_path, ws, expect=["images.txt", "image img0.jpg (view 0)", "depth range", "ucs-run"])


def test_a_source_at_the_reference_s_centre_is_left_out_with_a_note(tmp_path, capsys, base):
    model = copy(base[1])
    # Image 3 taken again from image 2's pose (a duplicate photo): no parallax between them.
    model.qvecs[3], model.tvecs[3] = model.qvecs[2], model.tvecs[2]
    model.obs[3] = []
    model.points = [(X, [(i, k) for i, k in t if i != 4]) for X, t in model.points]
    for j, (X, t) in enumerate(model.points):
        if any(i == 3 for i, _ in t):
            idx = next(k for i, k in t if i == 3)
            model.obs[3].append((*model.obs[2][idx][:2], j + 1))
            t.append((4, len(model.obs[3]) - 1))
    ws = workspace(tmp_path, base, model)
    out, err = converted(capsys, tmp_path, ws)
    pairs = dict(read_pair(out / "pair.txt"))
    assert 3 not in [s for s, _ in pairs[2]] and 2 not in [s for s, _ in pairs[3]]
    assert all(len(s) >= 1 for s in pairs.values())
    centre = lambda v: -read_cam(out / "cams" / f"{v:08d}_cam.txt").extrinsic[:3, :3].T @ \
        read_cam(out / "cams" / f"{v:08d}_cam.txt").extrinsic[:3, 3]  # noqa: E731
    assert all(np.linalg.norm(centre(r) - centre(s)) > 1e-6 for r, srcs in pairs.items() for s, _ in srcs)
    assert "view 2" in err and "view 3" in err and "left out" in err


# --------------------------------------------------------------------------------------------
# 7. Models: which one is read, and said


def small_model(model: Model, keep: int) -> Model:
    small = copy(model)
    small.image_ids, small.qvecs, small.tvecs = small.image_ids[:keep], small.qvecs[:keep], small.tvecs[:keep]
    small.names, small.obs = small.names[:keep], small.obs[:keep]
    small.points = [(X, [(i, k) for i, k in t if i <= keep]) for X, t in small.points]
    ids = {j + 1 for j, (_, t) in enumerate(small.points) if t}
    small.obs = [[(u, v, p if p in ids else -1) for u, v, p in o] for o in small.obs]
    return small


def test_of_two_models_the_one_with_more_images_is_read_and_both_are_named(tmp_path, capsys, base):
    ws = workspace(tmp_path, base, small_model(base[1], 2), sparse="sparse/0")
    base[1].write(ws / "sparse" / "1")
    out, err = converted(capsys, tmp_path, ws)
    assert len(json.loads((out / "views.json").read_text())["views"]) == VIEWS
    note = next(s for s in err.splitlines() if s.startswith("note:") and "models" in s)
    assert str(ws / "sparse" / "1") in note and str(ws / "sparse" / "0") in note and "--images" in note
    assert note[len("note: "):] in json.loads((out / "views.json").read_text())["notes"]


def test_of_two_binary_models_the_larger_is_read_without_parsing_the_other(tmp_path, capsys, base):
    """The choice reads each binary model's image count from its header: the other model is
    not parsed, so its points being damaged does not stop the conversion (they are never read)."""
    from ucsnet_deploy.formats.colmap_model import read_model, write_model

    ws = workspace(tmp_path, base, small_model(base[1], 2), sparse="sparse/0")
    base[1].write(ws / "sparse" / "1")
    for n in ("0", "1"):
        folder = ws / "sparse" / n
        write_model(folder, read_model(folder), binary=True)
        for stem in ("cameras", "images", "points3D"):
            (folder / f"{stem}.txt").unlink()
    small = ws / "sparse" / "0" / "images.bin"
    small.write_bytes(small.read_bytes()[:-5])  # the small model's image records end early
    out, err = converted(capsys, tmp_path, ws)
    assert len(json.loads((out / "views.json").read_text())["views"]) == VIEWS
    note = next(s for s in err.splitlines() if s.startswith("note:") and "models" in s)
    assert f"{ws / 'sparse' / '0'} (2 images)" in note, note


def test_a_model_only_in_sparse_1_is_found(tmp_path, capsys, base):
    out, _ = converted(capsys, tmp_path, workspace(tmp_path, base, sparse="sparse/1"))
    assert len(json.loads((out / "views.json").read_text())["views"]) == VIEWS


def test_a_model_in_both_encodings_says_which_is_read(tmp_path, capsys, base):
    from ucsnet_deploy.formats.colmap_model import read_model, write_model

    ws = workspace(tmp_path, base)
    write_model(ws / "sparse" / "0", read_model(ws / "sparse" / "0"), binary=True)
    _, err = converted(capsys, tmp_path, ws)
    assert any(s.startswith("note:") and ".bin files are read" in s for s in err.splitlines()), err


# --------------------------------------------------------------------------------------------
# 8. Options and messages


def photos(tmp_path, base, n=3) -> Path:
    folder = tmp_path / "photos"
    folder.mkdir()
    for i in range(n):
        shutil.copy(base[0] / "syn" / "images" / f"{i:08d}.jpg", folder / f"p{i}.jpg")
    return folder


@pytest.mark.parametrize("args, expect", [
    (["--camera-model", "PINHOLE", "--camera-params", "200,-200,80,64"], ["--camera-params", "fy", "-200"]),
    (["--camera-model", "SIMPLE_RADIAL", "--camera-params", "0,80,64,0"], ["--camera-params", "positive focal length"]),
    (["--camera-model", "EQUIRECTANGULAR"], ["--camera-model EQUIRECTANGULAR", "pinhole"]),
    (["--threads", "0"], ["--threads", "got 0", "-1 for all cores"]),
    (["--threads", "-4"], ["--threads", "got -4"]),
])
def test_camera_options_are_checked_whole_before_any_work(args, expect, tmp_path, capsys, base, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pycolmap", None)  # none is needed to refuse them
    _, lines = refused(capsys, tmp_path, photos(tmp_path, base), *args, expect=expect)
    assert not any(s.startswith(("features", "matching", "mapping")) for s in lines), lines
    assert "pycolmap" not in lines[-1]


@pytest.mark.parametrize("args", [["--matcher", "sequential"], ["--max-image-size", "100"], ["--threads", "2"]])
def test_a_photo_option_given_with_a_model_is_refused_naming_it(args, tmp_path, capsys, base):
    refused(capsys, tmp_path, workspace(tmp_path, base), *args, expect=[args[0], "photos"])


def test_images_given_with_photos_is_refused_naming_it(tmp_path, capsys, base):
    folder = photos(tmp_path, base)
    refused(capsys, tmp_path, folder, "--images", folder, expect=["--images", "COLMAP model"])


def test_a_model_without_points_says_the_points_are_missing(tmp_path, capsys, base):
    model = copy(base[1])
    model.obs = [[] for _ in model.obs]
    model.points = model.points[:1]
    model.points[0] = (model.points[0][0], [])
    ws = workspace(tmp_path, base, model)
    msg, _ = refused(capsys, tmp_path, ws, expect=["points3D.txt", "points are missing"])
    assert "remove it" not in msg


def test_points3D_emptied_says_the_points_are_missing(tmp_path, capsys, base):
    ws = workspace(tmp_path, base)
    (ws / "sparse" / "0" / "points3D.txt").write_text("# no points\n")
    msg, _ = refused(capsys, tmp_path, ws, expect=["points3D.txt", "points are missing"])
    assert "remove it" not in msg


def test_a_failing_run_creates_no_folder_above_out_and_a_good_one_does(tmp_path, capsys, base):
    bad = workspace(tmp_path / "bad", base)
    (bad / "images" / NAMES[2]).unlink()
    refused(capsys, tmp_path, bad, expect=[NAMES[2], "no such file"], out=tmp_path / "new" / "deep" / "scan")
    assert not (tmp_path / "new").exists()
    good = workspace(tmp_path / "good", base)
    assert main([str(good), "--out", str(tmp_path / "new" / "deep" / "scan")]) == 0
    assert (tmp_path / "new" / "deep" / "scan" / "pair.txt").is_file()
