"""``ucs-web`` against a portable graph whose sha256 was made to match (a split graph named as the
portable one, a truncated graph) and ``--serve`` against request paths that are not UTF-8 or too
long for the file system: the build is refused naming the graph, the server answers 404 and
prints nothing. Needs no browser.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest
from portable_support import portable_export
from test_web import running_server
from test_web_site_safety import SERVER_LIFETIME_S, get, refused

from ucsnet_deploy.web.site import build_site


@pytest.fixture(scope="module")
def export_dir(peaked_checkpoint, tmp_path_factory):
    return portable_export(peaked_checkpoint, tmp_path_factory)


def _rehash(export, name: str) -> None:
    """Point the manifest's portable section at ``name`` with that file's true sha256 and size."""
    path = export / "manifest.json"
    manifest = json.loads(path.read_text())
    data = (export / name).read_bytes()
    manifest["portable"].update(file=name, sha256=hashlib.sha256(data).hexdigest(), bytes=len(data))
    path.write_text(json.dumps(manifest, indent=2))


# 7. the graph is checked as a graph, not only by its sha256 ----------------------------------------

@pytest.mark.parametrize("case", ["stage1.onnx as the portable graph", "truncated to half",
                                  "cut after its graph"])
def test_ucs_web_refuses_a_graph_that_matches_its_sha256_but_is_not_the_portable_graph(
        case, export_dir, tmp_path, capsys):
    import onnx

    export = tmp_path / "ex"
    shutil.copytree(export_dir, export)
    graph = export / "ucsnet.onnx"
    if case == "stage1.onnx as the portable graph":
        graph = export / "stage1.onnx"
    elif case == "truncated to half":
        data = graph.read_bytes()
        graph.write_bytes(data[:len(data) // 2])
    else:
        # Only the graph field of the model kept: it parses, but names no operator set.
        model = onnx.load(str(graph))
        bare = onnx.ModelProto()
        bare.ir_version = model.ir_version
        bare.graph.CopyFrom(model.graph)
        graph.write_bytes(bare.SerializeToString())
    _rehash(export, graph.name)
    out = tmp_path / "site"
    err = refused(capsys, [str(export), "--out", str(out)], out)
    assert str(graph) in err, err


def test_ucs_web_builds_a_site_whose_graph_is_the_portable_one(export_dir, tmp_path):
    # The check passes the graph ucs-export writes, and the site carries it unchanged.
    site = build_site(export_dir, tmp_path / "site")
    settings = json.loads((site / "site.json").read_text())
    assert (site / settings["graph"]).read_bytes() == (export_dir / "ucsnet.onnx").read_bytes()


# 8, 9. request paths that name no file -------------------------------------------------------------

@pytest.fixture
def server(export_dir, tmp_path):
    yield from running_server(build_site(export_dir, tmp_path / "site"), SERVER_LIFETIME_S)


@pytest.mark.parametrize("path", ["/%ff", "/%c0%ae%c0%ae/base", "/model/%ff%fe.onnx", "/%ed%a0%80",
                                  "/" + "a" * 300, "/a" * 3000 + "/", "/model/" + "b" * 5000 + ".onnx"],
                         ids=["ff", "overlong dots", "ff in a folder", "surrogate", "long name", "deep path",
                              "long name in a folder"])
def test_server_answers_a_path_that_names_no_file_with_404_and_prints_nothing(path, server, capfd):
    status, body = get(server, path)
    assert status in (400, 404, 414), (status, body[:200])
    assert b"<script" not in body
    # The server goes on serving, and printed no traceback for the request.
    assert get(server, "/index.html")[0] == 200
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Error" not in err, err
