"""The SDK on its own: error mapping, retries with backoff, PLY encoding, no torch."""

from __future__ import annotations

import asyncio
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import httpx
import numpy as np
import open3d as o3d
import pytest

from mvdesc_client import (
    AsyncClient,
    Client,
    ConnectionFailed,
    InvalidInput,
    Overloaded,
    PayloadTooLarge,
    Unauthorized,
    array_to_ply,
)

ROOT = Path(__file__).resolve().parents[2]
OK_DESCRIBE = {"descriptors": [[1.0, 0.0]], "keypoints": [4], "dim": 2, "model": {"id": "mvdesc-x", "sha256": "x"},
               "seed": None, "warnings": [], "timing_ms": {"total": 1.0}}


def err(status, code, headers=None):
    return httpx.Response(status, json={"error": {"code": code, "message": "m"}}, headers=headers)


def test_error_codes_map_to_typed_exceptions():
    cases = [(422, "keypoint_out_of_range", InvalidInput), (415, "cloud_not_ply", InvalidInput),
             (401, "unauthorized", Unauthorized), (413, "too_many_points", PayloadTooLarge)]
    for status, code, cls in cases:
        c = Client("http://x", transport=httpx.MockTransport(lambda r, s=status, k=code: err(s, k)), retries=0)
        with pytest.raises(cls) as e:
            c.describe(np.zeros((3, 3)), keypoints=[0])
        assert e.value.code == code and e.value.status == status


def test_retries_on_503_with_retry_after_then_succeeds(monkeypatch):
    calls = []
    sleeps = []
    monkeypatch.setattr("mvdesc_client.client.time.sleep", sleeps.append)

    def handler(request):
        calls.append(request)
        if len(calls) < 3:
            return err(503, "overloaded", {"Retry-After": "2"})
        return httpx.Response(200, json=OK_DESCRIBE)

    c = Client("http://x", transport=httpx.MockTransport(handler), retries=3)
    res = c.describe(np.zeros((5, 3)), keypoints=[4])
    assert len(calls) == 3 and sleeps == [2.0, 2.0]
    assert res.descriptors.dtype == np.float32 and res.keypoints.tolist() == [4]
    form = calls[-1].content
    assert b'name="keypoints"' in form and b"[4]" in form and b"end_header" in form


def test_gives_up_after_retries_and_backs_off_on_connection_errors(monkeypatch):
    sleeps = []
    monkeypatch.setattr("mvdesc_client.client.time.sleep", sleeps.append)

    def refuse(request):
        raise httpx.ConnectError("refused")

    c = Client("http://x", transport=httpx.MockTransport(refuse), retries=2, backoff=0.1)
    with pytest.raises(ConnectionFailed):
        c.health()
    assert sleeps == [0.1, 0.2]
    c = Client("http://x", transport=httpx.MockTransport(lambda r: err(503, "overloaded")), retries=1, backoff=0.1)
    with pytest.raises(Overloaded):
        c.health()
    c = Client("http://x", transport=httpx.MockTransport(lambda r: err(422, "bad_parameter")), retries=5)
    sleeps.clear()
    with pytest.raises(InvalidInput):
        c.describe(np.zeros((3, 3)), keypoints=[0])
    assert sleeps == []  # 4xx answers are not retried


def test_async_client_retries(monkeypatch):
    calls = []

    async def no_sleep(_):
        return None

    monkeypatch.setattr("mvdesc_client.client.asyncio.sleep", no_sleep)

    def handler(request):
        calls.append(request)
        return err(503, "overloaded") if len(calls) == 1 else httpx.Response(200, json=OK_DESCRIBE)

    async def go():
        async with AsyncClient("http://x", transport=httpx.MockTransport(handler), api_key="k") as c:
            return await c.describe(b"ply\n...", keypoints=[4])

    res = asyncio.run(go())
    assert len(calls) == 2 and calls[0].headers["authorization"] == "Bearer k"
    assert res.model == "mvdesc-x"


def test_array_to_ply_reads_back_with_open3d(tmp_path):
    pts = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    nrm = np.tile([[0.0, 0.0, 1.0]], (50, 1))
    (tmp_path / "a.ply").write_bytes(array_to_ply(pts, nrm))
    pcd = o3d.io.read_point_cloud(str(tmp_path / "a.ply"))
    np.testing.assert_allclose(np.asarray(pcd.points), pts, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pcd.normals), nrm)
    with pytest.raises(ValueError):
        array_to_ply(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        Client("http://x").describe(pts)  # neither keypoints nor num_keypoints


def test_registration_result_carries_success_and_stages():
    body = {"success": False, "reason": "ransac_no_consensus", "message": "3 of 40", "transform_source": "none",
            "transformation": np.eye(4).tolist(), "fitness": 0.0, "inlier_rmse": 0.0, "correspondences": [[1, 2]],
            "inliers": [], "num_correspondences": 1, "num_inliers": 0, "seed": 0, "source_keypoints": [1],
            "target_keypoints": [2], "stages": {"estimator": None, "icp": None}, "ransac": {}, "icp": None,
            "model": {"id": "mvdesc-x", "sha256": "x"}, "warnings": [], "timing_ms": {}}
    c = Client("http://x", transport=httpx.MockTransport(lambda r: httpx.Response(200, json=body)), retries=0)
    r = c.register(np.zeros((5, 3)), np.zeros((5, 3)), num_keypoints=3)
    assert r.success is False and r.reason == "ransac_no_consensus" and r.message == "3 of 40"
    assert r.transform_source == "none" and r.stages == {"estimator": None, "icp": None}
    sent = []
    c = Client("http://x", transport=httpx.MockTransport(lambda r: sent.append(r.content) or httpx.Response(200, json=body)),
               retries=0)
    c.register(np.zeros((5, 3)), np.zeros((5, 3)), num_keypoints=3, sensor_origin=(0, 0.5, 0), free_space_check=False)
    assert b'name="free_space_check"\r\n\r\nfalse' in sent[0] and b"[0.0, 0.5, 0.0]" in sent[0]
    assert b'name="frame"' not in sent[0]  # the server's default unless asked
    c.register(np.zeros((5, 3)), np.zeros((5, 3)), num_keypoints=3, frame="local")
    assert b'name="frame"\r\n\r\nlocal' in sent[1]


def tree_entries(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if "__pycache__" not in p.parts}


def build_client_wheel(tmp_path: Path) -> Path:
    """Build the SDK wheel from a copy of client/ in ``tmp_path`` (setuptools writes build/ and
    *.egg-info beside the sources it builds), so the source tree stays clean."""
    src = tmp_path / "client-src"
    shutil.copytree(ROOT / "client", src, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist"), str(src)], check=True, capture_output=True)
    return next((tmp_path / "dist").glob("mvdesc_client-*.whl"))


def test_building_the_client_leaves_the_source_tree_clean(tmp_path):
    """Issue 10 item 9: ``make test`` left client/build/ and client/mvdesc_client.egg-info behind."""
    before = tree_entries(ROOT / "client")
    build_client_wheel(tmp_path)
    after = tree_entries(ROOT / "client")
    assert after == before, sorted(after - before)
    assert not (ROOT / "client" / "build").exists() and not list((ROOT / "client").glob("*.egg-info"))


def test_client_imports_without_torch_and_builds_alone(tmp_path):
    code = ("import sys; sys.modules['torch'] = None; import mvdesc_client; "
            "assert 'mvdesc' not in sys.modules; print('ok')")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "ok"
    wheel = build_client_wheel(tmp_path)
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = z.read(next(n for n in names if n.endswith("METADATA"))).decode()
    assert "mvdesc_client/client.py" in names and not any(n.startswith("mvdesc/") for n in names)
    requires = [ln for ln in meta.splitlines() if ln.startswith("Requires-Dist")]
    assert requires and not any("torch" in r for r in requires), requires
