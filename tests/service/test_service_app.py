"""Service unit tests through FastAPI's TestClient (a small random model: fast)."""

from __future__ import annotations

import io
import json
import tempfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from mvdesc.checkpoint import load_checkpoint
from mvdesc.inference import describe
from mvdesc.ops.normals import estimate_normals
from mvdesc_service import Settings, create_app
from mvdesc_service.app import get_model
from mvdesc_service.errors import STATUS, ApiError
from plyfiles import REPRESENTATIVE_MALFORMED, ascii_ply, binary_ply, header, malformed_corpus


@pytest.fixture(scope="module")
def model(tiny_checkpoint):
    return load_checkpoint(tiny_checkpoint)


@pytest.fixture(scope="module")
def points(scene):
    return scene[::4].astype(np.float32)


def make_client(model, **settings):
    app = create_app(Settings(**settings), model=model)
    return TestClient(app, raise_server_exceptions=False)


@pytest.fixture(scope="module")
def client(model):
    with make_client(model, max_upload_mb=8, max_points=200_000, max_keypoints=64) as c:
        yield c


def post_describe(client, data: bytes, **form):
    return client.post("/v1/describe", files={"cloud": ("c.ply", data)}, data={k: str(v) for k, v in form.items()})


def test_health_ready_model_and_openapi(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}
    info = client.get("/v1/model").json()
    assert info["model"]["id"].startswith("mvdesc-") and len(info["viewpoints"]["rho"]) == 8
    from mvdesc.engines import openvino_available

    # what auto resolves to: a network not listed for int8 or bf16 runs in fp32, on OpenVINO where installed
    assert (info["precision"], info["network_precision"]) == ("auto", "fp32")
    assert info["engine"] == ("openvino" if openvino_available() else "torch")
    spec = client.get("/openapi.json").json()
    ops = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
    assert ops == {"healthz", "readyz", "metrics", "model_info", "describe", "register", "describe_unversioned",
                   "register_unversioned"}
    for op in ("describe", "register"):  # the product card's paths: the same operation beside /v1/...
        v1, plain = spec["paths"][f"/v1/{op}"]["post"], spec["paths"][f"/{op}"]["post"]
        bodies = [spec["components"]["schemas"][p["requestBody"]["content"]["multipart/form-data"]["schema"]["$ref"]
                                                 .rsplit("/", 1)[1]] for p in (v1, plain)]
        assert bodies[0]["properties"] == bodies[1]["properties"] and v1["responses"] == plain["responses"]


def test_describe_matches_library(client, model, points):
    kp = [0, 17, 256, 1000]
    r = post_describe(client, binary_ply(points), keypoints=json.dumps(kp))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["keypoints"] == kp and body["dim"] == 32 and body["seed"] is None
    assert set(body["timing_ms"]) >= {"parse", "normals", "render", "network", "total"}
    expect = describe(points, kp, model)  # same points, normals estimated the same way
    np.testing.assert_allclose(np.array(body["descriptors"], dtype=np.float32), expect, atol=1e-5)
    # ascii upload, file normals and the npy answer
    r = post_describe(client, ascii_ply(points), keypoints=json.dumps(kp))  # 6 decimals: micrometre rounding
    assert ((np.array(r.json()["descriptors"]) * expect).sum(1) > 0.99).all()
    normals = estimate_normals(points)
    r = client.post("/v1/describe", files={"cloud": ("c.ply", binary_ply(points, normals))},
                    data={"keypoints": json.dumps(kp)}, headers={"Accept": "application/x-npy"})
    assert r.headers["content-type"] == "application/x-npy" and r.headers["x-mvdesc-count"] == "4"
    np.testing.assert_allclose(np.load(io.BytesIO(r.content)), expect, atol=1e-5)
    # the keypoint frame travels to the library
    r = post_describe(client, binary_ply(points), keypoints=json.dumps(kp), frame="local")
    local = describe(points, kp, model, frame="local")
    np.testing.assert_allclose(np.array(r.json()["descriptors"], dtype=np.float32), local, atol=1e-5)
    assert not np.allclose(local, expect, atol=1e-3)


def test_describe_samples_keypoints_with_seed(client, points):
    a = post_describe(client, binary_ply(points), num_keypoints=5, seed=3).json()
    b = post_describe(client, binary_ply(points), num_keypoints=5, seed=3).json()
    c = post_describe(client, binary_ply(points), num_keypoints=5, seed=4).json()
    assert a["keypoints"] == b["keypoints"] != c["keypoints"] and a["seed"] == 3
    expect = np.sort(np.random.default_rng(3).choice(len(points), 5, replace=False))
    assert a["keypoints"] == expect.tolist()  # the documented sampling rule
    assert a["descriptors"] == b["descriptors"]


def test_register_returns_point_index_pairs(client, points):
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                    data={"num_keypoints": "40", "seed": "5"})
    assert r.status_code == 200, r.text
    body = r.json()
    t = np.array(body["transformation"])
    assert t.shape == (4, 4) and body["seed"] == 5
    assert body["num_correspondences"] == len(body["correspondences"])
    src = set(body["source_keypoints"])
    tgt = set(body["target_keypoints"])
    assert all(s in src and t_ in tgt for s, t_ in body["correspondences"])
    assert all(0 <= i < body["num_correspondences"] for i in body["inliers"])
    assert body["ransac"]["max_iterations"] == 50_000
    assert isinstance(body["success"], bool) and body["transform_source"] in ("sc2", "icp", "none")
    assert set(body["stages"]) == {"estimator", "icp"}
    assert body["estimator"]["name"] == "sc2" and body["estimator"]["candidates"] == "both"
    assert {"estimator", "icp", "evidence"} <= set(body["timing_ms"])
    again = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                        data={"num_keypoints": "40", "seed": "5", "estimator": "ransac", "candidates": "mutual"}).json()
    assert again["estimator"]["name"] == "ransac" and again["ransac"]["candidates"] == "mutual"
    bad = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                      data={"num_keypoints": "40", "estimator": "teaser"})
    assert bad.status_code == 422 and bad.json()["error"]["code"] == "bad_parameter"


def test_failed_registration_says_so(client, points):
    """Issue 10 item 2: two keypoints per cloud cannot be registered; the answer says why."""
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                    data={"source_keypoints": "[0, 1]", "target_keypoints": "[0, 1]", "icp": "true"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["success"] is False and body["reason"] == "too_few_correspondences" and body["message"]
    assert body["transform_source"] == "none" and body["transformation"] == np.eye(4).tolist()
    assert body["stages"]["estimator"] is None and body["stages"]["icp"]["accepted"] is False
    schema = client.get("/openapi.json").json()["components"]["schemas"]["RegisterResponse"]
    assert {"success", "reason", "transform_source", "stages"} <= set(schema["required"]) | set(schema["properties"])


@pytest.mark.parametrize("case", REPRESENTATIVE_MALFORMED)  # the whole corpus: tests/io
def test_malformed_corpus_gets_documented_4xx(client, points, case):
    m = malformed_corpus(points)[case]
    r = client.post("/v1/describe", files={"cloud": (m.filename, m.data)}, data={"keypoints": "[0]"})
    assert r.status_code == m.status, (case, r.text)
    message = r.json()["error"]["message"]
    assert r.json() == {"error": {"code": m.code, "message": message}}
    assert STATUS[m.code] == m.status
    assert m.says.lower() in message.lower(), message  # the message names the problem
    # issue 10.4: the upload field is named, never a server-side (temporary) path
    assert message.startswith("cloud: ") and tempfile.gettempdir() not in message and "tmp" not in message, message


@pytest.mark.parametrize("form,status,code", [
    ({"keypoints": "[0, 99999]"}, 422, "keypoint_out_of_range"),
    ({"keypoints": "[-1]"}, 422, "keypoint_out_of_range"),
    ({"keypoints": "[1, 100000000000000000000000000000]"}, 422, "keypoint_out_of_range"),  # beyond int64
    ({"keypoints": "[3, 3]"}, 422, "keypoint_duplicate"),
    ({"keypoints": "[1.5]"}, 422, "keypoints_invalid"),
    ({"keypoints": "[true]"}, 422, "keypoints_invalid"),
    ({"keypoints": "{\"a\": 1}"}, 422, "keypoints_invalid"),
    ({"keypoints": "[]"}, 422, "keypoints_empty"),
    ({"keypoints": "[0, 1"}, 400, "invalid_json"),
    ({"keypoints": json.dumps(list(range(65)))}, 413, "too_many_keypoints"),
    ({"num_keypoints": "65"}, 413, "too_many_keypoints"),
    ({"num_keypoints": "0"}, 422, "invalid_request"),
    ({}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "num_keypoints": "3"}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "radius": "-1"}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "radius": "big"}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "dist_factor": "-3"}, 422, "invalid_request"),
    ({"keypoints": "[0]", "dist_factor": "inf"}, 422, None),
    ({"keypoints": "[0]", "sensor_origin": "[0, 0]"}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "sensor_origin": "[0, 0, NaN]"}, 422, "bad_parameter"),
    ({"keypoints": "[0]", "seed": "-1"}, 422, "invalid_request"),
    ({"keypoints": "[0]", "frame": "sideways"}, 422, "bad_parameter"),
])
def test_bad_fields(client, points, form, status, code):
    r = client.post("/v1/describe", files={"cloud": ("c.ply", binary_ply(points))}, data=form)
    assert r.status_code == status, r.text
    if code:
        assert r.json()["error"]["code"] == code


def test_request_level_errors(client, model, points):
    r = client.post("/v1/describe", json={"cloud": "x"})
    assert r.status_code == 415 and r.json()["error"]["code"] == "unsupported_media_type"
    r = client.post("/v1/describe", data={"keypoints": "[0]"}, files={"other": ("x", b"1")})
    assert r.status_code == 422 and r.json()["error"]["code"] == "invalid_request"
    assert client.get("/nope").json()["error"]["code"] == "not_found"
    r = client.put("/v1/describe")
    assert r.status_code == 405 and r.json()["error"]["code"] == "method_not_allowed"
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", b"junk")},
                    data={"num_keypoints": "4"})
    assert r.status_code == 415 and r.json()["error"]["code"] == "cloud_not_ply"
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                    data={"source_keypoints": "[0, 1, 2]", "target_keypoints": "[5, 5]"})
    assert r.status_code == 422 and r.json()["error"]["code"] == "keypoint_duplicate"
    assert "target_keypoints" in r.json()["error"]["message"]


def test_upload_size_limit(model, points):
    with make_client(model, max_upload_mb=0.01) as c:
        r = post_describe(c, binary_ply(points), keypoints="[0]")
        assert r.status_code == 413 and r.json()["error"]["code"] == "payload_too_large"

        def chunks():  # no Content-Length: the limit is enforced while reading
            yield b"--b\r\nContent-Disposition: form-data; name=\"cloud\"; filename=\"c.ply\"\r\n\r\n"
            for _ in range(20):
                yield b"x" * 4096

        r = c.post("/v1/describe", content=chunks(), headers={"content-type": "multipart/form-data; boundary=b"})
        assert r.status_code == 413 and r.json()["error"]["code"] == "payload_too_large"


def test_api_keys(model, points):
    with make_client(model, api_keys="k1, k2") as c:
        assert c.get("/healthz").status_code == 200 and c.get("/readyz").status_code == 200
        r = c.get("/v1/model")
        assert r.status_code == 401 and r.json()["error"]["code"] == "unauthorized"
        assert c.get("/v1/model", headers={"Authorization": "Bearer nope"}).status_code == 401
        assert c.get("/v1/model", headers={"Authorization": "Bearer k2"}).status_code == 200
        assert c.get("/v1/model", headers={"X-API-Key": "k1"}).status_code == 200
        r = c.post("/v1/describe", files={"cloud": ("c.ply", binary_ply(points))}, data={"keypoints": "[0]"})
        assert r.status_code == 401


def test_metrics_count_requests_keypoints_and_errors(client, points):
    post_describe(client, binary_ply(points), keypoints="[0, 1]")
    post_describe(client, b"junk", keypoints="[0]")
    text = client.get("/metrics").text
    assert 'mvdesc_requests_total{method="POST",route="/v1/describe",status="200"}' in text
    assert 'mvdesc_errors_total{code="cloud_not_ply"}' in text
    assert "mvdesc_keypoints_described_total" in text and "mvdesc_request_duration_seconds_bucket" in text
    assert "mvdesc_model_loaded 1.0" in text


def test_not_ready_without_model(model):
    def no_model():
        raise ApiError("not_ready", "the model is not loaded yet")

    app = create_app(Settings(), model=model)
    app.dependency_overrides[get_model] = no_model
    with TestClient(app) as c:
        r = c.get("/v1/model")
        assert r.status_code == 503 and r.json()["error"]["code"] == "not_ready"


def test_warnings_for_unused_properties_and_millimetres(client, points):
    data = header(len(points), props=("x", "y", "z", "intensity")) + np.hstack(
        [points * 1000, np.ones((len(points), 1))]).astype("<f4").tobytes()
    body = post_describe(client, data, keypoints="[0]").json()
    assert any("intensity" in w for w in body["warnings"])
    assert any("millimetres" in w for w in body["warnings"])


def test_per_request_time_limit_gives_504(model, points):
    with make_client(model, request_timeout_s=0.001) as c:
        r = post_describe(c, binary_ply(points), num_keypoints=40)
        assert r.status_code == 504 and r.json()["error"]["code"] == "timeout"
        assert c.get("/healthz").status_code == 200


# --- issue 10 ------------------------------------------------------------------------------------

def test_upload_errors_name_the_field_not_a_server_path(client, points):
    """Issue 10.4: before, cloud_nonfinite answered with the server's temporary file name."""
    nan = points.copy()
    nan[5, 2] = np.nan
    r = post_describe(client, binary_ply(nan), keypoints="[0]")
    assert r.status_code == 422 and r.json()["error"]["code"] == "cloud_nonfinite"
    assert r.json()["error"]["message"].startswith("cloud: 1 of ")
    for field in ("source", "target"):
        files = {"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))}
        files[field] = (f"{field}.ply", binary_ply(nan)[:-100])
        r = client.post("/v1/register", files=files, data={"num_keypoints": "4"})
        message = r.json()["error"]["message"]
        assert r.status_code == 400 and r.json()["error"]["code"] == "ply_malformed" and message.startswith(f"{field}: ")
        assert tempfile.gettempdir() not in message and "tmp" not in message


def test_keypoint_field_over_a_megabyte_is_413(client, points):
    """Issue 10.5: before, Starlette's 1 MB part limit answered 400 invalid_request with its own text."""
    huge = json.dumps(list(range(1_000_000)))
    assert len(huge) > 1024 * 1024
    r = post_describe(client, binary_ply(points), keypoints=huge)
    assert r.status_code == 413 and r.json()["error"]["code"] == "too_many_keypoints", r.text
    assert "64 indices" in r.json()["error"]["message"]  # names this server's limit
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(points)), "target": ("t.ply", binary_ply(points))},
                    data={"target_keypoints": huge})
    assert r.status_code == 413 and r.json()["error"]["code"] == "too_many_keypoints"
    assert r.json()["error"]["message"].startswith("target_keypoints ")
    # under the byte limit but over the count: the count is named
    r = post_describe(client, binary_ply(points), keypoints=json.dumps(list(range(200))))
    assert r.status_code == 413 and "at most 64" in r.json()["error"]["message"]


def test_more_keypoints_than_points_is_a_warning(client, points):
    """Issue 10.7: before, num_keypoints above the cloud's size silently returned fewer."""
    small = points[::400][:8]
    body = post_describe(client, binary_ply(small), num_keypoints=50).json()
    assert len(body["keypoints"]) == 8
    assert "cloud: 50 keypoints were requested but the cloud has only 8 points; all 8 are used" in body["warnings"]
    r = client.post("/v1/register", files={"source": ("s.ply", binary_ply(small)), "target": ("t.ply", binary_ply(points[::400][8:20]))},
                    data={"num_keypoints": "10"})
    assert r.status_code == 200, r.text
    assert [w for w in r.json()["warnings"] if "keypoints were requested" in w] == [
        "source: 10 keypoints were requested but the cloud has only 8 points; all 8 are used"]


def test_unversioned_paths_serve_the_same_operation(client, points):
    """The product card's POST /describe and POST /register, beside /v1/..."""
    kp = json.dumps([0, 17, 256])
    a = post_describe(client, binary_ply(points), keypoints=kp).json()
    b = client.post("/describe", files={"cloud": ("c.ply", binary_ply(points))}, data={"keypoints": kp}).json()
    assert a["descriptors"] == b["descriptors"] and a["keypoints"] == b["keypoints"]
    files = {"source": ("s.ply", binary_ply(points[::8])), "target": ("t.ply", binary_ply(points[::8]))}
    ra = client.post("/v1/register", files=files, data={"num_keypoints": "10", "seed": "3"}).json()
    rb = client.post("/register", files=files, data={"num_keypoints": "10", "seed": "3"}).json()
    assert ra["transformation"] == rb["transformation"] and ra["correspondences"] == rb["correspondences"]
    r = client.post("/describe", json={"cloud": "x"})  # the same request checks as /v1
    assert r.status_code == 415 and r.json()["error"]["code"] == "unsupported_media_type"
    r = client.post("/describe", files={"cloud": ("c.ply", b"junk")}, data={"keypoints": "[0]"})
    assert r.status_code == 415 and r.json()["error"]["code"] == "cloud_not_ply"


def test_unversioned_paths_need_the_api_key(model, points):
    with make_client(model, api_keys="k1") as c:
        r = c.post("/describe", files={"cloud": ("c.ply", binary_ply(points))}, data={"keypoints": "[0]"})
        assert r.status_code == 401
        r = c.post("/describe", files={"cloud": ("c.ply", binary_ply(points))}, data={"keypoints": "[0]"},
                   headers={"X-API-Key": "k1"})
        assert r.status_code == 200


def test_uploads_accept_the_clis_formats(client, points, tmp_path):
    """Issue 10.1: the service reads what the CLI reads (PCD, XYZ, PTS), told by the file name or,
    without one, by the contents; the descriptors match the PLY upload's."""
    import open3d as o3d

    kp = json.dumps([0, 17, 256])
    expect = np.array(post_describe(client, binary_ply(points), keypoints=kp).json()["descriptors"])
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    for name, kw in (("c.pcd", {}), ("c.pcd", {"compressed": True}), ("c.xyz", {}), ("c.pts", {})):
        assert o3d.io.write_point_cloud(str(tmp_path / name), pcd, **kw)
        data = (tmp_path / name).read_bytes()
        for filename in (name, "upload"):
            r = client.post("/v1/describe", files={"cloud": (filename, data)}, data={"keypoints": kp})
            assert r.status_code == 200, (name, filename, r.text)
            got = np.array(r.json()["descriptors"])
            assert ((got * expect).sum(1) > 0.999).all(), (name, filename)  # text formats round coordinates


def test_no_import_cycle_between_app_and_routers():
    """State and dependencies live in deps.py; before, app.py and the routers imported each other."""
    import ast
    from pathlib import Path

    import mvdesc_service

    root = Path(mvdesc_service.__file__).parent
    graph = {}
    for path in root.rglob("*.py"):
        mod = ".".join(path.relative_to(root.parent).with_suffix("").parts).removesuffix(".__init__")
        pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                target = f"{base}.{node.module}" if node.module else base
                deps.add(target)
                deps.update(f"{target}.{a.name}" for a in node.names)
        graph[mod] = deps
    graph = {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}

    def reaches(a, b, seen=()):
        return any(d == b or (d not in seen and reaches(d, b, (*seen, d))) for d in graph[a])

    assert "mvdesc_service.deps" in graph
    for router in (m for m in graph if m.startswith("mvdesc_service.routers.")):
        assert not reaches(router, "mvdesc_service.app"), router


def test_ready_means_warm(tiny_checkpoint, monkeypatch):
    """Before /readyz says ready the service has described a generated cloud once: the first
    request then finds the network's engine built and the kernels loaded (MVDESC_WARM_UP=false: not)."""
    from mvdesc import engines, inference

    calls = []
    real = inference.warm_up
    monkeypatch.setattr(inference, "warm_up", lambda m, o=None: calls.append(o) or real(m, o))
    for warm in (True, False):
        fresh = load_checkpoint(tiny_checkpoint)  # its own engine cache
        with make_client(fresh, warm_up=warm) as c:
            assert c.get("/readyz").json() == {"status": "ready"}
            built = any(key[0] == "openvino" for key in engines._cache.get(fresh.model, {}))
            assert built == (warm and engines.openvino_available())
    assert len(calls) == 1 and calls[0].engine == "auto"
