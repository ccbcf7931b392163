"""The CPU image (``Dockerfile``), built and run for real with podman, then driven by the service
test through the SDK (slow; skipped with a reason when podman, runc or mmdebstrap are missing).

How (no image registry is reachable here):
* base image: ``mmdebstrap`` a Debian bookworm with python3 / python3-venv and Open3D's runtime
  libraries, ``podman import`` it as ``localhost/debian-py:bookworm`` (kept between runs);
* wheelhouse: ``pip download`` on the host (the CPU torch wheel comes from the local wheel folder
  pip is configured with), cached under ``~/.cache/mvdesc-image-test``;
* ``podman --runtime runc build --format docker --network none --build-arg BASE_IMAGE=...`` of a copy
  of what the Dockerfile COPYs plus the wheelhouse (the source tree is left untouched; the docker
  format keeps HEALTHCHECK, which podman's default OCI format drops), then ``podman image prune
  --filter label=mvdesc.stage=build`` (no untagged build stage left); ``CONTAINERS_CONF`` points at
  a file with ``default_ulimits = []`` (this sandbox refuses setrlimit), outside the tree like
  every scratch file of the build;
* ``podman run --network host``: the server inside listens on 127.0.0.1:<free port>.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from test_deploy import copied_sources

from conftest import WEIGHTS, need, synthetic_scene
from servers import free_port

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
CACHE = Path(os.environ.get("MVDESC_IMAGE_CACHE", Path.home() / ".cache" / "mvdesc-image-test"))
BASE_TAG = "localhost/debian-py:bookworm"
IMAGE_TAG = "localhost/mvdesc:test"
BUILD_STAGE = "label=mvdesc.stage=build"  # the Dockerfile's build stage carries this label
BASE_PACKAGES = "python3,python3-venv,ca-certificates,passwd,libgl1,libegl1,libgomp1,libusb-1.0-0"
TIMINGS: dict[str, float] = {}


class Podman:
    def __init__(self, conf: Path):
        self.env = {**os.environ, "CONTAINERS_CONF": str(conf)}

    def __call__(self, *args: str, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess:
        proc = subprocess.run(["podman", "--runtime", "runc", *args], env=self.env, capture_output=True, text=True,
                              timeout=timeout)
        if check and proc.returncode != 0:
            raise AssertionError(f"podman {' '.join(args[:2])} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
        return proc


def timed(name: str, fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    TIMINGS[name] = round(time.perf_counter() - t0, 2)
    print(f"[image] {name}: {TIMINGS[name]} s", file=sys.stderr)
    return out


@pytest.fixture(scope="module")
def podman(tmp_path_factory) -> Podman:
    missing = [t for t in ("podman", "runc", "mmdebstrap") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"building the image needs {', '.join(missing)} (apt-get install -y podman runc mmdebstrap)")
    conf = tmp_path_factory.mktemp("podman") / "containers.conf"
    conf.write_text("[containers]\ndefault_ulimits = []\n")
    return Podman(conf)


def ensure_base(podman: Podman, work: Path) -> None:
    if podman("image", "exists", BASE_TAG, check=False).returncode == 0:
        return
    tar = work / "base.tar"
    subprocess.run(["mmdebstrap", "--variant=apt", f"--include={BASE_PACKAGES}", "bookworm", str(tar)],
                   check=True, capture_output=True, timeout=900)
    podman("import", str(tar), BASE_TAG)
    tar.unlink()


def build_context(work: Path) -> Path:
    """A copy of what the Dockerfile copies from the context, plus a filled wheelhouse."""
    ctx = work / "context"
    ctx.mkdir()
    shutil.copy(ROOT / "Dockerfile", ctx / "Dockerfile")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "*.whl")
    for src in copied_sources((ROOT / "Dockerfile").read_text()):
        (ctx / src).parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / src).is_dir():
            shutil.copytree(ROOT / src, ctx / src, ignore=ignore)
        else:
            shutil.copy(ROOT / src, ctx / src)
    wheels = CACHE / "wheelhouse"
    wheels.mkdir(parents=True, exist_ok=True)
    # the project's dependencies (resolved from a copy of its sources) + the CPU torch + build backend
    proj = work / "project"
    shutil.copytree(ctx, proj, ignore=shutil.ignore_patterns("deploy"))
    subprocess.run([sys.executable, "-m", "pip", "download", "-q", "-d", str(wheels), "--only-binary=:all:",
                    "torch==2.13.0", "setuptools>=68", "wheel", f"{proj}[service]"],
                   check=True, capture_output=True, timeout=1800)
    house = ctx / "deploy" / "wheelhouse"
    for whl in wheels.glob("*.whl"):
        try:
            os.link(whl, house / whl.name)
        except OSError:
            shutil.copy(whl, house / whl.name)
    return ctx


@pytest.fixture(scope="module")
def image(podman, tmp_path_factory):
    work = tmp_path_factory.mktemp("image")
    timed("base image (mmdebstrap + podman import, or reused)", ensure_base, podman, work)
    ctx = timed("context + wheelhouse (pip download, cached)", build_context, work)
    # --layers=false: no intermediate image per step (less disk and I/O on a small machine)
    timed("podman build --format docker --network none", podman, "build", "--format", "docker", "--network", "none",
          "--layers=false", "--build-arg", f"BASE_IMAGE={BASE_TAG}", "-t", IMAGE_TAG, "-f", str(ctx / "Dockerfile"),
          str(ctx), timeout=1800)
    podman("image", "prune", "-f", "--filter", BUILD_STAGE)
    shutil.rmtree(ctx, ignore_errors=True)
    yield IMAGE_TAG
    podman("rmi", "-f", IMAGE_TAG, check=False)


def test_image_runs_as_10001_and_can_read_everything_it_carries(podman, image):
    out = podman("run", "--rm", "--network", "none", image, "sh", "-c",
                 "id -u; find /opt/venv ! -readable -print | head -20; "
                 "python -c 'import mvdesc.checkpoint as c; print(c.default_checkpoint())'").stdout.split()
    assert out[0] == "10001", out
    assert out[1:-1] == [], f"unreadable for uid 10001: {out[1:-1]}"
    from mvdesc.checkpoint import default_checkpoint

    # the image carries the package's bundled default checkpoint exactly when the tree has one
    assert (out[-1] != "None") == (default_checkpoint() is not None), out


def test_image_keeps_its_healthcheck_and_no_build_stage(podman, image):
    info = json.loads(podman("image", "inspect", image).stdout)[0]
    health = info.get("Healthcheck") or info.get("Config", {}).get("Healthcheck") or {}
    assert any("/healthz" in part for part in health.get("Test", [])), health
    left = podman("images", "-q", "--filter", BUILD_STAGE, "--filter", "dangling=true").stdout.split()
    assert left == [], f"untagged build-stage images left: {left}"


@pytest.fixture(scope="module")
def served(podman, image, tmp_path_factory):
    """The image serving on 127.0.0.1 (host network): the bundled default checkpoint when the
    package has one, else the published weights imported into a mounted 0644 file."""
    from mvdesc.checkpoint import default_checkpoint, import_published, save_checkpoint

    args = []
    ckpt = default_checkpoint()
    if ckpt is None:
        need(WEIGHTS)
        ckpt = tmp_path_factory.mktemp("ckpt") / "mvdesc.safetensors"
        model, meta = import_published(WEIGHTS)
        save_checkpoint(model, ckpt, meta)
        args = ["-v", f"{ckpt}:/models/mvdesc.safetensors:ro", "-e", "MVDESC_CHECKPOINT=/models/mvdesc.safetensors"]
    port = free_port()
    cid = podman("run", "-d", "--rm", "--network", "host", "-e", "MVDESC_HOST=127.0.0.1", "-e", f"MVDESC_PORT={port}",
                 *args, image).stdout.strip()
    url = f"http://127.0.0.1:{port}"
    try:
        t0 = time.perf_counter()
        while True:
            try:
                if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if podman("container", "exists", cid, check=False).returncode != 0 or time.perf_counter() - t0 > 300:
                logs = podman("logs", cid, check=False)
                pytest.fail(f"the container did not become ready:\n{logs.stdout[-3000:]}{logs.stderr[-3000:]}")
            time.sleep(1)
        TIMINGS["container ready"] = round(time.perf_counter() - t0, 1)
        print(f"[image] container ready: {TIMINGS['container ready']} s", file=sys.stderr)
        yield url, ckpt
    finally:
        podman("rm", "-f", cid, check=False)


def test_image_serves_like_the_library(served):
    """The service test (SDK and raw HTTP against the library) on the container; first the fresh
    container's first describe request and the same request again, timed (issue 21: the first
    should cost what the second does; recorded, not asserted) and required to agree."""
    sys.path.insert(0, str(ROOT / "tests" / "service"))  # also when only this file is collected
    import test_service_live as live

    from mvdesc_client import Client

    url, ckpt = served
    points = synthetic_scene()[::4].astype(np.float32)
    keypoints = np.linspace(0, len(points) - 1, 64).astype(int)
    with Client(url) as c:
        first = timed("first describe (64 keypoints)", c.describe, points, keypoints)
        second = timed("second describe (the same request)", c.describe, points, keypoints)
    np.testing.assert_array_equal(first.descriptors, second.descriptors)
    TIMINGS["first / second describe"] = round(TIMINGS["first describe (64 keypoints)"]
                                               / max(TIMINGS["second describe (the same request)"], 0.05), 2)
    t0 = time.perf_counter()
    with Client(url) as c:
        assert c.health() and c.ready()
    live.test_sdk_and_raw_http_agree_with_the_library(url, ckpt, points)
    with Client(url) as c:
        r = c.register(points, points, num_keypoints=20, seed=0)
    assert isinstance(r.success, bool) and r.transform_source in ("sc2", "none")
    TIMINGS["service test on the container"] = round(time.perf_counter() - t0, 1)
    print(f"[image] timings: {TIMINGS}", file=sys.stderr)
