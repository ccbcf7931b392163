"""The service's cache of prepared clouds: the same descriptors as without it (two real uvicorn
servers, one with the cache off), hits and misses counted, and the LRU's bound and locking."""

from __future__ import annotations

import io
import re
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np
import pytest

from mvdesc.errors import InputError
from mvdesc_service.cloud_cache import CloudCache, upload_key
from mvdesc_service.metrics import Metrics
from mvdesc_service.settings import Settings
from plyfiles import binary_ply
from servers import running_server


@pytest.fixture(scope="module")
def points(scene):
    return scene[::4].astype(np.float32)


@pytest.fixture(scope="module")
def servers(tiny_checkpoint):
    with running_server(tiny_checkpoint, workers=2, queue_size=16) as cached, \
            running_server(tiny_checkpoint, workers=1, cloud_cache_mb=0) as plain:
        yield cached, plain


def post(url: str, data: bytes, name: str = "c.ply", **form) -> httpx.Response:
    return httpx.post(url + "/v1/describe", files={"cloud": (name, data)}, data={k: str(v) for k, v in form.items()},
                      headers={"accept": "application/x-npy"}, timeout=300)


def npy(r: httpx.Response) -> np.ndarray:
    assert r.status_code == 200, r.text
    return np.load(io.BytesIO(r.content))


def counters(url: str) -> dict[str, float]:
    text = httpx.get(url + "/metrics").text
    return {k: float(v) for k, v in re.findall(r"^mvdesc_cloud_cache_(hits_total|misses_total|entries) (\S+)$", text, re.M)}


def test_cached_and_uncached_servers_give_the_same_bits(servers, points):
    cached, plain = servers
    data = binary_ply(points)
    before = counters(cached)
    forms = [{"keypoints": "[0, 9, 400, 2000]"}, {"num_keypoints": 20, "seed": 3}, {"keypoints": "[5, 6]", "frame": "local"},
             {"keypoints": "[0, 9, 400, 2000]"}, {"keypoints": "[7]", "radius": "0.04", "sensor_origin": "[1, 2, 3]"}]
    for i, form in enumerate(forms):
        got, want = post(cached, data, **form), post(plain, data, **form)
        assert got.headers["x-mvdesc-cloud-cache"] == ("miss" if i == 0 else "hit")
        assert want.headers["x-mvdesc-cloud-cache"] == "off"
        np.testing.assert_array_equal(npy(got), npy(want))
    after = counters(cached)
    assert after["misses_total"] - before["misses_total"] == 1
    assert after["hits_total"] - before["hits_total"] == len(forms) - 1
    js = httpx.post(cached + "/v1/describe", files={"cloud": ("c.ply", data)}, data={"keypoints": "[3]"}, timeout=300)
    assert js.headers["x-mvdesc-cloud-cache"] == "hit" and js.json()["warnings"] == []
    # the same bytes under another name are read again (the suffix picks the format): refused, not served
    refused, want = post(cached, data, name="c.xyz", keypoints="[0]"), post(plain, data, name="c.xyz", keypoints="[0]")
    assert refused.status_code == want.status_code >= 400 and refused.json() == want.json()
    assert counters(plain) == {"hits_total": 0.0, "misses_total": 0.0, "entries": 0.0}


def test_concurrent_requests_for_a_new_cloud_prepare_it_once(servers, points):
    cached, plain = servers
    data = binary_ply(points[::-1].copy())  # another cloud
    subsets = [f"[{i}, {i + 100}, {i + 2000}]" for i in range(6)]
    before = counters(cached)
    with ThreadPoolExecutor(6) as ex:
        got = list(ex.map(lambda kp: post(cached, data, keypoints=kp), subsets))
    assert counters(cached)["misses_total"] - before["misses_total"] == 1
    for kp, r in zip(subsets, got):
        np.testing.assert_array_equal(npy(r), npy(post(plain, data, keypoints=kp)))


class Fake:
    def __init__(self, nbytes: int):
        self.nbytes = nbytes


def test_lru_bound_eviction_and_disabled():
    m = Metrics()
    cache = CloudCache(100, m)
    a, _ = cache.get("a", lambda: Fake(40))
    cache.get("b", lambda: Fake(40))
    assert cache.get("a", lambda: Fake(1))[0] is a  # a hit, now the most recent
    cache.get("c", lambda: Fake(40))  # 120 > 100: b, the least recent, goes
    b, hit = cache.get("b", lambda: Fake(40))  # a miss again; a, now the least recent, goes
    assert not hit and len(cache) == 2 and cache.nbytes == 80
    assert cache.get("c", lambda: Fake(1))[1] is True
    b.nbytes = 90  # an entry that grew (its drawn cloud kept) is measured again: c goes
    cache.settle("b")
    assert cache.nbytes == 90 and len(cache) == 1 and cache.get("b", lambda: Fake(1))[1] is True
    assert cache.get("huge", lambda: Fake(101))[1] is False and len(cache) == 1  # larger than the bound: not kept
    assert m.cloud_cache_evictions._value.get() == 3
    off = CloudCache(0, Metrics())
    assert off.get("a", lambda: Fake(1))[1] is False and off.get("a", lambda: Fake(1))[1] is False and len(off) == 0
    assert Settings(cloud_cache_mb=1.5).cloud_cache_bytes == 1536 * 1024


def test_one_preparation_per_key_and_errors_not_kept():
    cache = CloudCache(1000, Metrics())
    made, gate = [], threading.Event()

    def slow():
        made.append(1)
        gate.wait(10)
        return Fake(10)

    with ThreadPoolExecutor(4) as ex:
        futures = [ex.submit(cache.get, "k", slow) for _ in range(4)]
        time.sleep(0.3)
        gate.set()
        results = [f.result() for f in futures]
    assert len(made) == 1 and len({id(r[0]) for r in results}) == 1 and sorted(r[1] for r in results) == [False, True, True, True]

    def bad():
        raise InputError("cloud_empty", "cloud: the file is empty")

    for _ in range(2):
        with pytest.raises(InputError):
            cache.get("bad", bad)
    assert len(cache) == 1
    assert upload_key(b"x", "cloud", "a.PLY", 5) == upload_key(b"x", "cloud", "b.ply", 5)
    assert len({upload_key(b"x", "cloud", "a.ply", 5), upload_key(b"y", "cloud", "a.ply", 5),
                upload_key(b"x", "source", "a.ply", 5), upload_key(b"x", "cloud", "a.pcd", 5),
                upload_key(b"x", "cloud", "a.ply", 6)}) == 5
