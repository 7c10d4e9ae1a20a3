"""The array forms of the COLMAP model steps held to their plain references: the binary points
reader and writer, the model checks, the points each image observes, MVSNet's view scores,
the scan's own model and ``ucs-run --colmap-output``'s tracks. Each must give what its
reference gives, to the bit and in the same order, and refuse what it refuses with the same
message; the models are :mod:`~ucsnet_deploy.bench.colmap_model_bench`'s (ids with gaps,
files out of id order, a distorting camera) and edits of them."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from ucsnet_deploy.bench import colmap_model_bench as bench
from ucsnet_deploy.colmap import convert, dense_output
from ucsnet_deploy.colmap.cameras import rescaled
from ucsnet_deploy.common.errors import ScanError
from ucsnet_deploy.formats import colmap_model as cm


def small_model(camera_model="SIMPLE_RADIAL", images=12, points=900, seed=1):
    return bench.synthetic_model(images, points, (320, 240), camera_model, seed)


def model_bytes(model) -> bytes:
    """The model as the reference writers write it: equal bytes, equal models (ids, order, values)."""
    return (cm._cameras_bytes(model.cameras) + cm._images_bytes(model.images)
            + cm._points_bytes_reference(model.points))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = bench.synthetic_project(tmp_path_factory.mktemp("fast") / "p", 12, 900, (320, 240))
    return root / "sparse" / "0"


def test_the_synthetic_model_is_one_read_model_takes_and_plan_scan_plans(written):
    model = cm.read_model(written)
    assert len(model.images) == 12 and len(model.points) == 900
    assert list(model.points) != sorted(model.points), "points in id order: the order tests are vacuous"
    plan = convert.plan_scan(model, written.parent.parent / "images")
    assert all(len(s) > 0 for _, s in plan.pairs)


# --------------------------------------------------------------------------------------------
# points3D.bin


@pytest.mark.parametrize("camera_model", sorted(bench.CAMERA_MODELS))
def test_the_points_writer_writes_the_reference_s_bytes(camera_model):
    model = small_model(camera_model)
    assert cm._points_bytes(model.points) == cm._points_bytes_reference(model.points)
    model.points[next(iter(model.points))].image_ids = np.zeros(0, np.int64)  # an empty track among others
    model.points[next(iter(model.points))].point2D_idxs = np.zeros(0, np.int64)
    assert cm._points_bytes(model.points) == cm._points_bytes_reference(model.points)
    assert cm._points_bytes({}) == cm._points_bytes_reference({})


def test_values_that_do_not_fit_the_fields_are_written_or_refused_as_the_reference_does():
    model = small_model()
    p = next(iter(model.points.values()))
    p.image_ids = p.image_ids - p.image_ids[0] - 1  # -1: the reference wraps it to 2**32 - 1
    assert cm._points_bytes(model.points) == cm._points_bytes_reference(model.points)
    p.rgb = np.array([300, 0, 0])
    with pytest.raises(struct.error) as fast:
        cm._points_bytes(model.points)
    with pytest.raises(struct.error) as ref:
        cm._points_bytes_reference(model.points)
    assert str(fast.value) == str(ref.value)


def test_the_points_reader_reads_what_the_reference_reads_and_names_the_same_places(written):
    fast, at, track_at = cm.read_points_binary(written / "points3D.bin")
    ref, ref_at, ref_track_at = cm.read_points_binary_reference(written / "points3D.bin")
    assert list(fast) == list(ref)
    assert cm._points_bytes_reference(fast) == cm._points_bytes_reference(ref)
    for pid, p in fast.items():
        assert p.image_ids.dtype == p.point2D_idxs.dtype == np.int64 and p.xyz.dtype == np.float64
        assert at[pid] == ref_at[pid] and track_at[pid].at(1) == ref_track_at[pid].at(1)
    with pytest.raises(KeyError):
        at[-5]


def _edit(data: bytearray, fmt: str, offset: int, value) -> bytes:
    struct.pack_into(fmt, data, offset, value)
    return bytes(data)


# Offsets into points3D.bin: the count (8 bytes), then point 0's id, xyz, rgb, error, track length;
# ``last``: where the last record starts (the cuts there pass the check on the count).
HOSTILE_POINTS = {
    "truncated in the last record": lambda d, last: bytes(d[:last + 30]),
    "truncated in the last track": lambda d, last: bytes(d[:last + 51 + 4]),
    "truncated at the end": lambda d, last: bytes(d[:-3]),
    "truncated before the records": lambda d, last: bytes(d[:8 + 30]),
    "trailing bytes": lambda d, last: bytes(d) + b"\0" * 5,
    "count beyond the file": lambda d, last: _edit(d, "<Q", 0, 1 << 40),
    "count one short": lambda d, last: _edit(d, "<Q", 0, struct.unpack_from("<Q", d)[0] - 1),
    "id beyond the range": lambda d, last: _edit(d, "<Q", 8, 1 << 63),
    "coordinate not finite": lambda d, last: _edit(d, "<d", 8 + 8 + 8, float("nan")),
    "coordinate beyond any scene": lambda d, last: _edit(d, "<d", 8 + 8, 1e300),
    "track length beyond the file": lambda d, last: _edit(d, "<Q", 8 + 43, 1 << 50),
    "an id defined twice": lambda d, last: _edit(d, "<Q", last, struct.unpack_from("<Q", d, 8)[0]),
}


@pytest.mark.parametrize("edit", sorted(HOSTILE_POINTS))
def test_a_hostile_points_file_is_refused_with_the_reference_s_message(edit, written, tmp_path):
    path = tmp_path / "points3D.bin"
    _, _, track_at = cm.read_points_binary_reference(written / "points3D.bin")
    last = track_at[list(cm.read_points_binary_reference(written / "points3D.bin")[0])[-1]].offset - 51
    path.write_bytes(HOSTILE_POINTS[edit](bytearray((written / "points3D.bin").read_bytes()), last))
    with pytest.raises(ScanError) as ref:
        cm.read_points_binary_reference(path)
    with pytest.raises(ScanError) as fast:
        cm.read_points_binary(path)
    assert str(fast.value) == str(ref.value) and "points3D.bin (byte " in str(fast.value)


# --------------------------------------------------------------------------------------------
# The model's checks: messages as ucs-colmap gave them before the checks were arrays


def hostile(tmp_path, change, binary=True):
    model = small_model()
    change(model)
    folder = cm.write_model(tmp_path / ("bin" if binary else "txt"), model, binary=binary)
    with pytest.raises(ScanError) as info:
        cm.read_model(folder)
    return model, folder, str(info.value)


def first_observation(model):
    """``(point, k, image)``: the first point in the file's order, its first track element ``k = 0``
    and the image that element names."""
    p = next(iter(model.points.values()))
    return p, model.images[int(p.image_ids[0])]


@pytest.mark.parametrize("binary", [True, False])
def test_an_observation_naming_a_missing_point_is_refused_naming_the_image_s_2d_point(tmp_path, binary):
    def change(model):
        im = next(iter(model.images.values()))
        j = int(np.flatnonzero(im.point3D_ids < 0)[0])
        im.point3D_ids[j] = 987654321
        change.at = (im, j)

    model, folder, msg = hostile(tmp_path, change, binary)
    im, j = change.at
    ext = "bin" if binary else "txt"
    assert msg.endswith(f"image {im.image_id} ({im.name})'s 2D point {j} names point 987654321, which "
                        f"{folder / f'points3D.{ext}'} does not define (expected -1 for a 2D point that observes "
                        "no point)"), msg


@pytest.mark.parametrize("binary", [True, False])
def test_a_point_listing_an_image_that_does_not_list_it_back_is_refused_naming_the_track(tmp_path, binary):
    def change(model):
        p, im = first_observation(model)
        im.point3D_ids[int(p.point2D_idxs[0])] = -1
        change.at = (p, im)

    model, folder, msg = hostile(tmp_path, change, binary)
    p, im = change.at
    ext = "bin" if binary else "txt"
    where = f"{folder / 'points3D.bin'} (byte {8 + 51})" if binary else f"{folder / 'points3D.txt'}:4"
    assert msg == (f"{where}: point {p.point3D_id}'s track names 2D point {p.point2D_idxs[0]} of image "
                   f"{im.image_id} ({im.name}), whose POINT3D_ID in {folder / f'images.{ext}'} is -1 (none): "
                   f"expected {p.point3D_id} (images and points3D must agree on every observation)"), msg


@pytest.mark.parametrize("binary", [True, False])
def test_a_track_naming_an_image_the_model_does_not_define_is_refused_naming_the_point(tmp_path, binary):
    def change(model):
        ps = list(model.points.values())
        ps[5].image_ids = ps[5].image_ids.copy()
        ps[5].image_ids[2] = 4000  # the 6th point in the file, its 3rd element
        ps[9].image_ids = ps[9].image_ids.copy()
        ps[9].image_ids[0] = 4001  # a later one: not the one named
        change.at = ps[5]

    model, folder, msg = hostile(tmp_path, change, binary)
    p = change.at
    ext = "bin" if binary else "txt"
    if binary:
        lengths = [len(q.image_ids) for q in model.points.values()][:5]
        where = f"{folder / 'points3D.bin'} (byte {8 + 5 * 51 + 8 * sum(lengths)})"
    else:
        where = f"{folder / 'points3D.txt'}:{3 + 6}"
    assert msg == (f"{where}: point {p.point3D_id}'s track names image 4000, which {folder / f'images.{ext}'} "
                   "does not define"), msg


@pytest.mark.parametrize("binary", [True, False])
def test_a_track_element_beyond_its_image_s_2d_points_is_refused_naming_the_element(tmp_path, binary):
    def change(model):
        p, im = first_observation(model)
        p.point2D_idxs = p.point2D_idxs.copy()
        p.point2D_idxs[0] = len(im.xys) + 7
        change.at = (p, im)

    model, folder, msg = hostile(tmp_path, change, binary)
    p, im = change.at
    n = len(im.xys)
    ext = "bin" if binary else "txt"
    where = f"{folder / 'points3D.bin'} (byte {8 + 51})" if binary else f"{folder / 'points3D.txt'}:4"
    assert msg == (f"{where}: point {p.point3D_id}'s track names 2D point {n + 7} of image {im.image_id} "
                   f"({im.name}), which has {n} 2D points (POINT2D_IDX 0 to {n - 1}) in "
                   f"{folder / f'images.{ext}'}"), msg


# --------------------------------------------------------------------------------------------
# plan_scan's steps


def test_points_in_id_order_are_the_points_sorted_by_id():
    model = small_model()
    ids, xyz = convert.points_in_id_order(model)
    assert np.array_equal(ids, sorted(model.points))
    assert np.array_equal(xyz, np.array([model.points[int(i)].xyz for i in ids]))


def test_the_points_each_image_observes_are_the_reference_s():
    model = small_model()
    p = next(iter(model.points.values()))
    p.image_ids = np.r_[p.image_ids, p.image_ids[:1]]  # a track naming one image twice: one row
    p.point2D_idxs = np.r_[p.point2D_idxs, p.point2D_idxs[:1]]
    fast, ref = convert.observed_points(model), convert.observed_points_reference(model)
    assert list(fast) == list(ref) and all(np.array_equal(fast[i], ref[i]) and fast[i].dtype == ref[i].dtype
                                           for i in ref)
    model.points[max(model.points) + 1] = cm.ColmapPoint(max(model.points) + 1, np.zeros(3), np.zeros(3, np.uint8),
                                                         0.0, np.array([7777, 5555]), np.array([0, 0]))
    with pytest.raises(KeyError) as a:
        convert.observed_points(model)
    with pytest.raises(KeyError) as b:
        convert.observed_points_reference(model)
    assert a.value.args == b.value.args == (5555,)


@pytest.mark.parametrize("chunk", [convert.SCORE_CHUNK, 40, 7])
def test_view_scores_are_the_reference_s_to_the_bit(chunk, monkeypatch):
    """Whole views at once, some views pair by pair (their pairs over the bound), all of them so."""
    monkeypatch.setattr(convert, "SCORE_CHUNK", chunk)
    model = small_model()
    ordered = sorted(model.images.values(), key=lambda im: im.name)
    seen_by = convert.observed_points(model)
    seen = [seen_by[im.image_id] for im in ordered] + [np.zeros(0, np.int64)]  # and a view that sees nothing
    centres = np.array([im.centre for im in ordered] + [[9.0, 9.0, 9.0]])
    xyz = convert.points_in_id_order(model)[1]
    fast, ref = convert.view_scores(centres, seen, xyz), convert.view_scores_reference(centres, seen, xyz)
    assert (ref > 0).sum() > 2 * len(ordered), "few pairs share points: the test is vacuous"
    assert np.array_equal(fast, ref)
    assert np.array_equal(convert.view_scores(centres[:2], [np.zeros(0, np.int64)] * 2, xyz), np.zeros((2, 2)))


@pytest.mark.parametrize("camera_model", sorted(bench.CAMERA_MODELS))
@pytest.mark.parametrize("resized", [False, True])
def test_the_scan_s_model_is_the_reference_s(camera_model, resized):
    model = small_model(camera_model)
    cam = model.cameras[1]
    camera = rescaled(cam, cam.width // 2, cam.height // 2) if resized else cam
    ordered = sorted(model.images.values(), key=lambda im: im.name)
    written = [(im.image_id, f"{v:08d}.png", camera) for v, im in enumerate(ordered) if v != 3]  # view 3 missing
    fast, ref = convert.scan_model(model, written), convert.scan_model_reference(model, written)
    assert sum(len(p.image_ids) for p in ref.points.values()) > 1000
    assert model_bytes(fast) == model_bytes(ref)
    model.images[ordered[0].image_id].point3D_ids[np.flatnonzero(ordered[0].point3D_ids >= 0)[0]] = 10 ** 9
    with pytest.raises(KeyError) as a:
        convert.scan_model(model, written)
    with pytest.raises(KeyError) as b:
        convert.scan_model_reference(model, written)
    assert a.value.args == b.value.args == (10 ** 9,)


# --------------------------------------------------------------------------------------------
# ucs-run --colmap-output


def colmap_output_inputs(model):
    ordered = sorted(model.images.values(), key=lambda im: im.name)
    image_ids = {v: im.image_id for v, im in enumerate(ordered)}
    cameras, images, views = {}, {}, {}
    for v, im in enumerate(ordered):
        K = convert.intrinsic_matrix(model.cameras[im.camera_id])
        cameras[im.image_id] = cm.ColmapCamera(im.image_id, "PINHOLE", 320, 240, np.array([K[0, 0], K[1, 1], 160, 120]))
        images[im.image_id] = cm.ColmapImage(im.image_id, im.qvec, im.tvec, im.image_id, im.name)
        views[v] = (None, K, im.extrinsic, None)
    return cameras, images, views, image_ids


def test_colmap_output_s_tracks_and_model_are_the_reference_s():
    model = small_model()
    cameras, images, views, image_ids = colmap_output_inputs(model)
    some = {v: i for v, i in image_ids.items() if v % 3}  # views of a run of some of the scan's views
    for ids in (image_ids, some):
        fast, ref = dense_output.model_tracks(model, ids), dense_output.model_tracks_reference(model, ids)
        assert np.array_equal(fast[0], ref[0]) and np.array_equal(fast[1], ref[1]) and fast[1].dtype == np.uint8
        assert fast[2] == ref[2] and all(type(v) is int for t in fast[2] for v in t)
    tracks = dense_output.model_tracks(model, image_ids)
    a = dense_output._sparse_model(*colmap_output_inputs(model), *tracks)
    b = dense_output._sparse_model_reference(*colmap_output_inputs(model), *tracks)
    assert len(a.points) > 100 and model_bytes(a) == model_bytes(b)
    twice = tracks[2][:1] + [[0, 1, 1]] + tracks[2][2:]  # a view named twice: left to the reference
    a = dense_output._sparse_model(*colmap_output_inputs(model), tracks[0], tracks[1], twice)
    b = dense_output._sparse_model_reference(*colmap_output_inputs(model), tracks[0], tracks[1], twice)
    assert model_bytes(a) == model_bytes(b)
    cameras, images, views, image_ids = colmap_output_inputs(model)
    del views[4]  # a track naming a view the workspace does not hold: the reference's KeyError
    with pytest.raises(KeyError) as err:
        dense_output._sparse_model(cameras, images, views, image_ids, *tracks)
    assert err.value.args == (4,)


# --------------------------------------------------------------------------------------------
# The benchmark


def test_the_benchmark_runs_at_a_small_size_and_prints_every_phase(capsys):
    assert bench.main(["--images", "8", "--points", "600", "--size", "320x240", "--reps", "1"]) == 0
    out = capsys.readouterr().out
    for phase in bench.PHASES:
        assert f"  {phase} " in out, out
    assert "digests: observations" in out


def test_view_scores_hold_one_view_s_pairs_at_a_time(monkeypatch):
    """Every point seen by every view (a turntable's long tracks): the pairs made at once are one
    view's, not the whole model's (which grows with the square of the track length)."""
    bench_model = bench.synthetic_model(12, 300, (320, 240), "SIMPLE_RADIAL", 0)
    ordered = sorted(bench_model.images.values(), key=lambda im: im.name)
    seen = [np.arange(len(bench_model.points), dtype=np.int64) for _ in ordered]  # each point in every view
    centres = np.array([im.centre for im in ordered])
    xyz = convert.points_in_id_order(bench_model)[1]
    made = []
    real_repeat = np.repeat

    def counting_repeat(a, repeats, *args, **kwargs):
        out = real_repeat(a, repeats, *args, **kwargs)
        made.append(out.size)
        return out

    monkeypatch.setattr(convert.np, "repeat", counting_repeat)
    fast = convert.view_scores(centres, seen, xyz)
    monkeypatch.undo()
    assert np.array_equal(fast, convert.view_scores_reference(centres, seen, xyz))
    one_view = 300 * 11  # view 0's pairs: each of its points with the 11 later views
    whole = 300 * 12 * 11 // 2
    assert max(made) <= max(one_view, 12 * 300), (max(made), one_view, whole)
