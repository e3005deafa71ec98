"""A textured model in one request: multipart ``file`` + ``asset`` parts, through a real server."""

from __future__ import annotations

import httpx
import pytest

from pimech.client import Client, Unprocessable
from tests.support import coloured
from tests.support.servers import Server


def _parts(folder, names=("model.mtl", "texture.png"), bomb: bool = False):
    path = coloured.box_one_face().obj_files(folder)
    parts = [("file", ("model.obj", path.read_bytes(), "model/obj"))]
    for name in names:
        data = (folder / name).read_bytes()
        if bomb and name.endswith(".png"):
            data = coloured.png_header_only(30000, 30000)
        parts.append(("asset", (name, data, "application/octet-stream")))
    return parts


def test_an_obj_with_its_mtl_and_texture_is_analysed_in_its_colours(server: Server, tmp_path):
    answer = httpx.post(server.url + "/v1/objects", files=_parts(tmp_path), timeout=120)
    assert answer.status_code in (200, 201), answer.text
    symmetry = answer.json()["symmetry"]
    assert symmetry["group"] == "C2" and symmetry["convention"] == "appearance"
    assert [a["group"] for a in symmetry["alternatives"] if a["kind"] == "geometry"] == ["D2"]
    shape = httpx.post(server.url + "/v1/objects", files=_parts(tmp_path), params={"convention": "geometry"},
                       timeout=120)
    assert shape.json()["symmetry"]["group"] == "D2"
    assert shape.json()["object_id"] != answer.json()["object_id"]


def test_a_referenced_file_not_sent_is_a_problem_that_names_it(server: Server, tmp_path):
    answer = httpx.post(server.url + "/v1/objects", files=_parts(tmp_path, ("model.mtl",)), timeout=120)
    assert answer.status_code == 422
    assert answer.headers["content-type"].startswith("application/problem+json")
    assert "'texture.png'" in answer.json()["detail"] and "asset" in answer.json()["detail"]
    shape = httpx.post(server.url + "/v1/objects", files=_parts(tmp_path, ("model.mtl",)),
                       params={"convention": "geometry"}, timeout=120)
    assert shape.status_code in (200, 201) and shape.json()["symmetry"]["group"] == "D2"


def test_a_decompression_bomb_asset_is_refused_and_the_service_stays_up(server: Server, tmp_path):
    answer = httpx.post(server.url + "/v1/objects", files=_parts(tmp_path, bomb=True), timeout=120)
    assert answer.status_code == 422, answer.text
    assert "30000×30000" in answer.json()["detail"]
    assert httpx.get(server.url + "/healthz", timeout=30).status_code == 200


def test_asset_parts_need_plain_distinct_filenames(server: Server, tmp_path):
    parts = _parts(tmp_path)
    escaping = [*parts, ("asset", ("../x.png", b"x", "application/octet-stream"))]
    answer = httpx.post(server.url + "/v1/objects", files=escaping, timeout=60)
    assert answer.status_code == 422 and "filename" in answer.json()["detail"]
    twice = [*parts, parts[-1]]
    answer = httpx.post(server.url + "/v1/objects", files=twice, timeout=60)
    assert answer.status_code == 422 and "two 'asset' parts" in answer.json()["detail"]


def test_the_client_uploads_an_obj_with_the_files_beside_it(server: Server, tmp_path):
    path = coloured.box_one_face().obj_files(tmp_path)
    with Client(server.url) as client:
        report = client.upload(path)
        assert report["symmetry"]["group"] == "C2"
        (tmp_path / "texture.png").unlink()
        with pytest.raises(Unprocessable, match="texture"):
            client.upload(path)
        assert client.upload(path, convention="geometry")["symmetry"]["group"] == "D2"
