"""Loopback load test of the HTTP service: throughput (keypoints/s) and latency percentiles.

Starts ``mvdesc serve`` on 127.0.0.1 (random port), then C concurrent SDK clients each send R
describe requests for K keypoints of one cloud (default: the shared 3DMatch fragment
cloud_bin_0, 258k points). Prints a table and writes JSON.

usage: python -m benchmarks.load_test --checkpoint ../shared/weights/mvdesc-3dmatch \
           [--cloud PLY] [--clients 1,4] [--requests 4] [--keypoints 16] [--workers 1] [--cold] \
           [--distinct-clouds] [--cloud-cache-mb MB]

Every request of the default rows sends the same cloud (``clouds: repeated``: after the first,
the server's cache of prepared clouds answers, ``MVDESC_CLOUD_CACHE_MB``). ``--distinct-clouds``
adds rows where each request sends its own copy of the cloud, turned about the vertical and moved
by a per-request amount (``clouds: distinct``: every request a cache miss, what a new cloud costs).
The copies are encoded before the clock starts; each row reports the cache hits and misses the
server counted during it and the CPU time per request of the server (all its threads) and of
the clients: on a shared machine those vary less than the wall-clock figures.

``--cold`` first measures what a fresh deployment's first request costs: each scenario starts a
server on an empty cache folder (``MVDESC_CACHE_DIR`` and ``NUMBA_CACHE_DIR``: no compiled kernels,
no exported network) and times /readyz, the first describe and the second (same size, other
keypoints). Scenarios: ``empty cache`` (a bare install's first start) and ``image`` (the
Dockerfile's build step, the warm-up in a separate process, run first, as ``podman build`` does).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from unittest import mock

import httpx
import numpy as np

from benchmarks.common import print_table, write_json
from mvdesc.io import read_cloud
from mvdesc.io.ply import ply_bytes
from mvdesc_client import Client
from tests.servers import running_server

# The Dockerfile's build-time step (the image ships the compiled kernels and the exported network)
IMAGE_WARM_UP = ("from mvdesc.checkpoint import load_model; from mvdesc.inference import warm_up; import sys; "
                 "print(round(warm_up(load_model(sys.argv[1])), 2))")


def cold_start(checkpoint: str, data: bytes, keypoints: int, image: bool) -> dict:
    """Ready time, first and second describe of ``keypoints`` on a server started on an empty
    cache folder (``image``: after the Dockerfile's warm-up step filled it in another process)."""
    with tempfile.TemporaryDirectory(prefix="mvdesc-cold-") as tmp, \
            mock.patch.dict(os.environ, MVDESC_CACHE_DIR=tmp, NUMBA_CACHE_DIR=str(Path(tmp) / "numba")):
        row: dict = {"scenario": "image (build-time warm-up)" if image else "empty cache"}
        if image:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", IMAGE_WARM_UP, checkpoint], check=True, capture_output=True)
            row["build_warm_up_s"] = round(time.perf_counter() - t, 2)
        t = time.perf_counter()
        with running_server(checkpoint, timeout=600) as url:
            row["ready_s"] = round(time.perf_counter() - t, 2)
            for name, seed in (("first_request_s", 0), ("second_request_s", 1)):
                with Client(url, timeout=3600) as c:
                    t = time.perf_counter()
                    res = c.describe(data, num_keypoints=keypoints, seed=seed)
                    row[name] = round(time.perf_counter() - t, 2)
                    assert res.descriptors.shape == (keypoints, res.dim)
        row["first_over_second"] = round(row["first_request_s"] / row["second_request_s"], 2)
        return row


def distinct_copies(cloud: Path, count: int) -> list[bytes]:
    """``count`` binary PLYs of ``cloud``, copy ``i`` turned by ``i + 1`` degrees about z and moved
    ``i + 1`` mm along x: no two alike, so no request finds another's prepared cloud."""
    points = read_cloud(cloud).points.astype(np.float64)
    out = []
    for i in range(count):
        a = math.radians(i + 1)
        rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
        out.append(ply_bytes(points @ rot.T + [0.001 * (i + 1), 0.0, 0.0]))
    return out


def server_counts(url: str) -> dict[str, float]:
    """The server's cloud-cache hit and miss counters (zeros for a server without the cache) and
    the CPU seconds of this process's children (the server; Linux /proc, else 0)."""
    text = httpx.get(url + "/metrics", timeout=30).text
    found = dict(re.findall(r"^mvdesc_cloud_cache_(hits|misses)_total (\S+)$", text, re.M))
    return {"hits": float(found.get("hits", 0.0)), "misses": float(found.get("misses", 0.0)), "cpu": children_cpu_s()}


def children_cpu_s() -> float:
    """User + system CPU seconds, all threads, of the running direct children of this process."""
    total, me = 0.0, str(os.getpid())
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[1] == me:  # ppid; utime and stime follow at fields 14 and 15 of the whole line
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--cloud", default=None, help="PLY to describe (default: shared cloud_bin_0.ply)")
    ap.add_argument("--clients", default="1,4", help="comma-separated concurrency levels")
    ap.add_argument("--requests", type=int, default=4, help="requests per client")
    ap.add_argument("--keypoints", type=int, default=16)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--cold", action="store_true", help="also measure first requests on empty caches (see above)")
    ap.add_argument("--distinct-clouds", action="store_true", help="also rows where every request sends its own cloud")
    ap.add_argument("--cloud-cache-mb", type=float, default=None, help="the server's MVDESC_CLOUD_CACHE_MB (default: its own)")
    ap.add_argument("--out", default="benchmarks/results/load_test.json")
    args = ap.parse_args()

    cloud = Path(args.cloud or Path(args.shared) / "data/3dmatch/fragments/7-scenes-redkitchen/cloud_bin_0.ply")
    data = cloud.read_bytes()
    cold = [cold_start(args.checkpoint, data, args.keypoints, image) for image in (False, True)] if args.cold else []
    levels = [int(x) for x in args.clients.split(",")]
    modes = ["repeated"] + (["distinct"] if args.distinct_clouds else [])
    copies = distinct_copies(cloud, sum(levels) * args.requests) if args.distinct_clouds else []
    first = 0  # the next unused copy: no row sends a copy another row sent
    env = {} if args.cloud_cache_mb is None else {"cloud_cache_mb": args.cloud_cache_mb}
    rows = []
    with running_server(args.checkpoint, workers=args.workers, queue_size=64, **env) as url:
        with Client(url) as c:  # warm-up at the measured size: OpenVINO sets up each input shape on its first call
            c.describe(data, num_keypoints=args.keypoints, seed=0)
        for mode in modes:
            for level in levels:
                latencies: list[float] = []

                def one_client(i: int) -> None:
                    with Client(url, timeout=3600) as c:
                        for r in range(args.requests):
                            body = data if mode == "repeated" else copies[first + i * args.requests + r]
                            t = time.perf_counter()
                            res = c.describe(body, num_keypoints=args.keypoints, seed=1000 * i + r)
                            latencies.append(time.perf_counter() - t)
                            assert res.descriptors.shape == (args.keypoints, res.dim)

                before = server_counts(url)
                t0, c0 = time.perf_counter(), time.process_time()
                with ThreadPoolExecutor(level) as ex:
                    list(ex.map(one_client, range(level)))
                wall, client_cpu = time.perf_counter() - t0, time.process_time() - c0
                after = server_counts(url)
                total = level * args.requests
                first += total if mode == "distinct" else 0
                lat = np.array(latencies)
                rows.append({
                    "clouds": mode, "clients": level, "requests": total, "keypoints_per_request": args.keypoints,
                    "server_workers": args.workers,
                    "throughput_kp_per_s": round(total * args.keypoints / wall, 2),
                    "requests_per_s": round(total / wall, 3),
                    "p50_s": round(float(np.percentile(lat, 50)), 3), "p95_s": round(float(np.percentile(lat, 95)), 3),
                    "cache_hits": int(after["hits"] - before["hits"]), "cache_misses": int(after["misses"] - before["misses"]),
                    # CPU per request (all threads): the server's and the clients'
                    "server_cpu_ms": round(1000 * (after["cpu"] - before["cpu"]) / total, 1),
                    "client_cpu_ms": round(1000 * client_cpu / total, 1),
                })
    print(f"cloud {cloud} ({len(data)} bytes)")
    print_table(rows, list(rows[0]))
    if cold:
        print_table(cold, ["scenario", "build_warm_up_s", "ready_s", "first_request_s", "second_request_s",
                           "first_over_second"])
    write_json(args.out, {"benchmark": "load_test", "args": vars(args), "rows": rows, "cold_start": cold})


if __name__ == "__main__":
    main()
