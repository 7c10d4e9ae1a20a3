"""Warm start: OpenVINO's compiled graphs and numba's kernels are cached on disk in the per-user
cache folder, so a second process compiles nothing (checked on what would change without the
cache: OpenVINO's blobs, numba's cache misses and index files); where the folder is, and that
``UCSNET_CACHE_DIR=`` turns caching off."""

from __future__ import annotations

import json
import shutil
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ucsnet_deploy.backends.cache import ENV_VAR, cache_dir, cache_root

#: One child process: open the export in OpenVINO (the numba kernels load at start-up), compute
#: one image's features (OpenVINO compiles that graph for the image's shape, and stage 1's network
#: for it in the background), report what was compiled.
CHILD = r"""
import json, sys
import numpy as np
from ucsnet_deploy.backends import open_backend
from ucsnet_deploy.custom_ops import fast

backend = open_backend("openvino", sys.argv[1], threads=1)
backend.features(np.zeros((1, 3, 64, 96), np.float32))
backend.wait_compiled()
info = backend.describe()
print(json.dumps({"kernels": info["kernels"], "graphs_compiled": info["graphs_compiled"],
                  "graphs_from_cache": info["graphs_from_cache"], "cache_dir": info["cache_dir"],
                  "numba_hits": sum(sum(k.stats.cache_hits.values()) for k in fast._KERNELS),
                  "numba_misses": sum(sum(k.stats.cache_misses.values()) for k in fast._KERNELS)}))
"""


def run_child(export_dir, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env[ENV_VAR] = str(cache)
    res = subprocess.run([sys.executable, "-c", CHILD, str(export_dir)], capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def two_processes(exported, tmp_path_factory):
    pytest.importorskip("openvino", reason="the OpenVINO cache needs OpenVINO (a dependency of the package), "
                        "which cannot be imported here: pip install openvino")
    cache = tmp_path_factory.mktemp("user-cache")
    first = run_child(exported, cache)
    after_first = snapshot(cache)
    second = run_child(exported, cache)
    return {"cache": cache, "first": first, "second": second, "after_first": after_first, "after_second": snapshot(cache)}


def test_the_first_process_compiles_and_fills_the_cache(two_processes):
    first, cache = two_processes["first"], two_processes["cache"]
    assert first["cache_dir"] == str(cache / "openvino")
    assert first["graphs_compiled"] == 2 and first["graphs_from_cache"] == 0  # the features and stage 1
    assert first["kernels"]["compiled"] > 0 and first["numba_misses"] > 0, "a fresh cache must have been missed"
    files = two_processes["after_first"]
    assert any(name.startswith("openvino/") and name.endswith(".blob") for name in files), sorted(files)
    assert any(name.startswith("numba/") and name.endswith(".nbi") for name in files), sorted(files)


def test_a_second_process_compiles_nothing(two_processes):
    second = two_processes["second"]
    assert second["graphs_compiled"] == 2 and second["graphs_from_cache"] == 2
    assert second["kernels"]["compiled"] == 0 and second["numba_misses"] == 0 and second["numba_hits"] > 0
    # Nothing was added or rewritten: no new blob, the same numba index and code files.
    assert two_processes["after_second"] == two_processes["after_first"]


def test_loading_the_kernels_from_the_cache_is_faster_than_compiling_them(two_processes):
    assert two_processes["second"]["kernels"]["ms"] < two_processes["first"]["kernels"]["ms"] / 2


def test_the_cache_folder_follows_ucsnet_cache_dir_then_xdg_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "mine"))
    assert cache_root() == tmp_path / "mine"
    assert cache_dir("numba") == tmp_path / "mine" / "numba" and (tmp_path / "mine" / "numba").is_dir()
    monkeypatch.delenv(ENV_VAR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "ucsnet-deploy"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG rule: relative paths are invalid
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_root() == tmp_path / "home" / ".cache" / "ucsnet-deploy"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache_root() == tmp_path / "home" / ".cache" / "ucsnet-deploy"


def test_an_empty_ucsnet_cache_dir_turns_caching_off(monkeypatch, exported):
    monkeypatch.setenv(ENV_VAR, "")
    assert cache_root() is None and cache_dir("openvino") is None
    pytest.importorskip("openvino", reason="OpenVINO (a dependency of the package) cannot be imported here")
    from ucsnet_deploy.backends import open_backend

    assert open_backend("openvino", exported, threads=1).describe()["cache_dir"] is None


def test_an_unwritable_cache_folder_means_no_cache_not_an_error(monkeypatch, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv(ENV_VAR, str(blocked))
    assert cache_dir("numba") is None


def test_numbas_own_cache_setting_is_left_as_it_was():
    import numba

    from ucsnet_deploy.custom_ops import fast  # noqa: F401 (decorating the kernels sets it for a moment)

    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")


def test_a_cache_folder_whose_name_is_not_utf8_means_no_cache_not_an_error(monkeypatch, tmp_path, exported):
    import os

    monkeypatch.setenv(ENV_VAR, str(tmp_path / os.fsdecode(b"cache\xff")))
    assert cache_dir("openvino") is None
    pytest.importorskip("openvino", reason="OpenVINO (a dependency of the package) cannot be imported here")
    from ucsnet_deploy.backends import open_backend

    assert open_backend("openvino", exported, threads=1).describe()["cache_dir"] is None


#: One child process: read (and check) the export, say whether the onnx package was imported.
CHECK_CHILD = r"""
import sys
from ucsnet_deploy.backends.export_dir import read_export

read_export(sys.argv[1])
print("onnx" in sys.modules)
"""


def _check_in_child(export_dir, cache) -> bool:
    env = {**os.environ, ENV_VAR: str(cache)}
    res = subprocess.run([sys.executable, "-c", CHECK_CHILD, str(export_dir)], capture_output=True, text=True, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout.strip().splitlines()[-1] == "True"


def test_a_manifest_checked_once_is_not_read_with_onnx_again(exported, tmp_path):
    cache = tmp_path / "user-cache"
    assert _check_in_child(exported, cache), "the first process must read the graphs (with the onnx package)"
    assert len(list((cache / "checked").iterdir())) == 1
    assert not _check_in_child(exported, cache), "a second process imported onnx to check the same manifest again"


@pytest.fixture
def lying_copy(exported, tmp_path, monkeypatch):
    """A copy of the export whose manifest says another number of planes for stage 1 than its
    graph takes, the original export checked (and recorded) first."""
    from hostile_support import edit_manifest

    from ucsnet_deploy.backends.export_dir import read_export

    monkeypatch.setenv(ENV_VAR, str(tmp_path / "user-cache"))
    read_export(exported)
    copy = Path(shutil.copytree(exported, tmp_path / "export"))
    planes = list(read_export(copy).config.planes)
    other = 32 if planes[0] != 32 else 48
    edit_manifest(copy, lambda m: m["model"].__setitem__("planes", [other, *planes[1:]]))
    return copy


def test_a_manifest_edited_after_the_original_was_checked_is_still_refused(lying_copy):
    from ucsnet_deploy.backends.export_dir import read_export
    from ucsnet_deploy.common.errors import ExportDirError

    for _ in range(2):  # a refusal is not recorded as a pass either
        with pytest.raises(ExportDirError, match="'model.planes'"):
            read_export(lying_copy)


def test_the_record_is_keyed_by_the_manifest_and_the_checking_code(lying_copy, monkeypatch):
    """A record under this manifest's sha256 and this code's digest is taken (here one forged for
    the lying manifest, to show it is that key the check consults); once the code is other (its
    digest changed), the same record is not taken and the manifest is refused."""
    from ucsnet_deploy.backends import export_dir
    from ucsnet_deploy.backends.cache import cache_dir
    from ucsnet_deploy.common.errors import ExportDirError
    from ucsnet_deploy.common.fsutil import sha256_file

    sha = sha256_file(lying_copy / "manifest.json")
    forged = cache_dir("checked") / f"{sha}-{export_dir._code_digest()}"
    forged.write_text("forged\n")
    export_dir.read_export(lying_copy)  # taken: not checked
    monkeypatch.setattr(export_dir, "_code_digest", lambda: "f" * 16)
    with pytest.raises(ExportDirError, match="'model.planes'"):
        export_dir.read_export(lying_copy)


def test_without_a_cache_every_process_checks_the_graphs(exported, tmp_path):
    assert _check_in_child(exported, "") and _check_in_child(exported, "")


def _aged(folder: Path, name: str, size: int, used: float, modified: float | None = None) -> Path:
    path = folder / name
    path.write_bytes(b"\0" * size)
    os.utime(path, (used, used if modified is None else modified))
    return path


def test_pruning_removes_the_files_used_least_recently_until_the_rest_fit(tmp_path):
    from ucsnet_deploy.backends.cache import prune

    now = 1_800_000_000.0
    _aged(tmp_path, "old.blob", 1000, now - 300)
    _aged(tmp_path, "mid.blob", 1000, now - 200)
    # Written long ago but read (imported) a moment ago: used recently, so kept over "mid".
    _aged(tmp_path, "read.blob", 1000, now - 10, modified=now - 900)
    _aged(tmp_path, "new.blob", 1000, now - 100)
    (tmp_path / "sub").mkdir()  # not a file of the cache: left alone
    assert prune(tmp_path, 5000) == []
    assert prune(tmp_path, 2500) == ["old.blob", "mid.blob"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.blob", "read.blob", "sub"]
    assert prune(tmp_path, 0) == ["new.blob", "read.blob"] and [p.name for p in tmp_path.iterdir()] == ["sub"]
    assert prune(tmp_path / "missing", 0) == []


@pytest.mark.parametrize("raw", ["abc", "0", "-5", "nan", "inf", "1e400"])
def test_a_cache_bound_that_is_not_a_number_of_megabytes_is_refused_naming_the_variable(monkeypatch, raw):
    from ucsnet_deploy.backends.cache import MAX_ENV_VAR, max_bytes
    from ucsnet_deploy.common.errors import UcsError

    monkeypatch.setenv(MAX_ENV_VAR, raw)
    with pytest.raises(UcsError, match=f"{MAX_ENV_VAR}='{raw}': expected"):
        max_bytes()
    monkeypatch.setenv(MAX_ENV_VAR, "2.5")
    assert max_bytes() == 2_500_000
    monkeypatch.delenv(MAX_ENV_VAR)
    assert max_bytes() == 2000 * 10**6


def test_opening_openvino_bounds_its_cache_before_compiling(monkeypatch, tmp_path, exported):
    pytest.importorskip("openvino", reason="OpenVINO (a dependency of the package) cannot be imported here")
    import numpy as np

    from ucsnet_deploy.backends import open_backend
    from ucsnet_deploy.backends.cache import MAX_ENV_VAR

    monkeypatch.setenv(ENV_VAR, str(tmp_path / "cache"))
    monkeypatch.setenv(MAX_ENV_VAR, "1")
    (tmp_path / "cache" / "openvino").mkdir(parents=True)
    stale = _aged(tmp_path / "cache" / "openvino", "stale.blob", 2_000_000, 1_000_000_000.0)
    backend = open_backend("openvino", exported, threads=1)
    assert not stale.exists(), "a cache over its bound kept its least recently used blob"
    backend.features(np.zeros((1, 3, 64, 96), np.float32))
    backend.wait_compiled()
    assert any(p.suffix == ".blob" for p in (tmp_path / "cache" / "openvino").iterdir())  # its own were added
