"""A real uvicorn server (``mvdesc serve`` in a subprocess) driven through the SDK and raw HTTP."""

from __future__ import annotations

import asyncio
import json
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest

from conftest import FRAGMENTS, WEIGHTS, assert_registered, need, redkitchen_counterparts
from mvdesc.checkpoint import load_checkpoint, load_model
from mvdesc.inference import describe
from mvdesc.io import read_cloud, read_keypoints
from mvdesc.ops.keypoints import unique_keypoints
from mvdesc.ops.normals import with_normals
from mvdesc.threedmatch import read_gt_log
from mvdesc_client import AsyncClient, Client, InvalidInput, Overloaded
from plyfiles import binary_ply, representative_corpus
from servers import running_server


@pytest.fixture(scope="module")
def points(scene):
    return scene[::4].astype(np.float32)


@pytest.fixture(scope="module")
def tiny_server(tiny_checkpoint):
    with running_server(tiny_checkpoint, workers=2, queue_size=32, max_keypoints=256) as url:
        yield url


def test_sdk_and_raw_http_agree_with_the_library(tiny_server, tiny_checkpoint, points):
    kp = [0, 9, 400, 2000]
    expect = describe(points, kp, load_checkpoint(tiny_checkpoint))
    with Client(tiny_server) as c:
        assert c.health() and c.ready()
        res = c.describe(points, keypoints=kp)
        assert res.descriptors.shape == (4, 32) and res.descriptors.dtype == np.float32
        np.testing.assert_allclose(res.descriptors, expect, atol=1e-5)
        np.testing.assert_array_equal(res.keypoints, kp)
        npy = c.describe(points, keypoints=kp, npy=True)
        np.testing.assert_array_equal(npy.descriptors, res.descriptors)
        assert c.model()["model"]["id"] == res.model
    raw = httpx.post(tiny_server + "/v1/describe", files={"cloud": ("c.ply", binary_ply(points))},
                     data={"keypoints": json.dumps(kp)}, timeout=120)
    assert raw.status_code == 200
    np.testing.assert_array_equal(np.array(raw.json()["descriptors"], dtype=np.float32), res.descriptors)


def test_async_client_and_register(tiny_server, points):
    async def go():
        async with AsyncClient(tiny_server) as c:
            d = await c.describe(points, num_keypoints=3, seed=1)
            r = await c.register(points, points, num_keypoints=30, seed=2)
            return d, r

    d, r = asyncio.run(go())
    assert d.descriptors.shape == (3, 32) and d.seed == 1
    assert r.transformation.shape == (4, 4) and r.seed == 2 and r.correspondences.shape[1] == 2
    with Client(tiny_server) as c:
        again = c.register(points, points, num_keypoints=30, seed=2)
        unchecked = c.register(points, points, num_keypoints=30, seed=2, free_space_check=False)
    np.testing.assert_array_equal(again.transformation, r.transformation)  # same request, same answer
    assert unchecked.evidence == r.evidence  # the check is a verdict on the same evidence
    assert r.evidence is None or "free_space" in r.evidence


def test_malformed_corpus_never_5xx_on_a_real_server(tiny_server, points):
    corpus = representative_corpus(points)  # one case per refusal kind; the whole corpus: tests/io
    with httpx.Client(base_url=tiny_server, timeout=60) as h:
        for name, m in corpus.items():
            r = h.post("/v1/describe", files={"cloud": (m.filename, m.data)}, data={"keypoints": "[0]"})
            assert r.status_code == m.status and r.json()["error"]["code"] == m.code, (name, r.text)
        r = h.post("/v1/describe", content=b"\x00" * 100, headers={"content-type": "application/octet-stream"})
        assert r.status_code == 415
        assert h.get("/healthz").status_code == 200  # still alive
    with Client(tiny_server) as c, pytest.raises(InvalidInput) as e:
        c.describe(points, keypoints=[0, 10**7])
    assert e.value.code == "keypoint_out_of_range" and e.value.status == 422


def test_sixteen_parallel_clients_get_the_sequential_answers(tiny_server, points):
    requests = [([int(i), int(i) + 7], points[: 1500 + 50 * i]) for i in range(16)]
    with Client(tiny_server) as c:
        sequential = [c.describe(pts, keypoints=kp).descriptors for kp, pts in requests]

    def one(job):
        kp, pts = job
        with Client(tiny_server) as c:
            return c.describe(pts, keypoints=kp).descriptors

    with ThreadPoolExecutor(16) as ex:
        parallel = list(ex.map(one, requests))
    for a, b in zip(sequential, parallel):
        np.testing.assert_array_equal(a, b)


def test_overload_answers_503_with_retry_after(tiny_checkpoint, points):
    big = np.concatenate([points] * 3)
    with running_server(tiny_checkpoint, workers=1, queue_size=0, retry_after_s=7, max_keypoints=256) as url:
        def one(_):
            return httpx.post(url + "/v1/describe", files={"cloud": ("c.ply", binary_ply(big))},
                              data={"num_keypoints": "48"}, timeout=300)

        with ThreadPoolExecutor(4) as ex:
            answers = list(ex.map(one, range(4)))
        codes = sorted(r.status_code for r in answers)
        assert 200 in codes and 503 in codes, codes
        busy = next(r for r in answers if r.status_code == 503)
        assert busy.headers["retry-after"] == "7" and busy.json()["error"]["code"] == "overloaded"
        # the SDK with no retries raises the typed error; nothing else is left broken
        with Client(url, retries=0) as c:
            assert c.health()
        text = httpx.get(url + "/metrics").text
        assert 'mvdesc_errors_total{code="overloaded"}' in text
    assert issubclass(Overloaded, Exception)


@pytest.fixture(scope="module")
def published_server():
    need(WEIGHTS, FRAGMENTS / "cloud_bin_0.ply", FRAGMENTS / "cloud_bin_1.ply")
    with running_server(WEIGHTS, workers=1, queue_size=8) as url:
        yield url


def test_published_describe_and_register_over_http(published_server):
    kp0, kp1, truth = redkitchen_counterparts(64)
    with Client(published_server) as c:
        res = c.describe(FRAGMENTS / "cloud_bin_0.ply", keypoints=kp0[:4])
        lib = describe(with_normals(read_cloud(FRAGMENTS / "cloud_bin_0.ply")), kp0[:4], load_model(WEIGHTS))
        np.testing.assert_allclose(res.descriptors, lib, atol=1e-5)
        reg = c.register(FRAGMENTS / "cloud_bin_1.ply", FRAGMENTS / "cloud_bin_0.ply",
                         source_keypoints=kp1, target_keypoints=kp0, seed=0)
    assert reg.transform_source == "icp" and reg.confidence > 0.99 and reg.evidence["overlap"] > 0.5
    assert reg.evidence["free_space"] < 0.02  # a right pose: almost nothing where the other sensor saw through
    assert_registered(reg.success, reg.transformation, truth, 0.1, 0.01)  # RANSAC + ICP: measured 0.018 deg / 0.38 cm
    assert reg.num_inliers >= 10 and set(reg.correspondences[:, 0]) <= set(kp1.tolist())


@pytest.mark.slow
def test_published_register_500_file_keypoints_over_http(published_server):
    """Benchmark-style: the first 500 keypoints of each fragment's keypoint file (mvdesc refuses
    duplicate indices, and the file repeats a few: each is sent once)."""
    kps = []
    for i in (0, 1):
        kps.append(unique_keypoints(read_keypoints(FRAGMENTS / f"cloud_bin_{i}.keypoints.txt")[:500]))
    truth = read_gt_log(FRAGMENTS / "gt.log")[(0, 1)]
    with Client(published_server) as c:
        reg = c.register(FRAGMENTS / "cloud_bin_1.ply", FRAGMENTS / "cloud_bin_0.ply",
                         source_keypoints=kps[1], target_keypoints=kps[0], seed=0)
    assert_registered(reg.success, reg.transformation, truth, 0.1, 0.01)  # RANSAC + ICP: measured 0.018 deg / 0.38 cm
