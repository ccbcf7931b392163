"""Deployment files: they parse, and their probes, ports and names match the app."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from mvdesc.checkpoint import LoadedModel
from mvdesc.config import ModelConfig
from mvdesc.network import MVDescModel
from mvdesc_service import Settings, create_app

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"


@pytest.fixture(scope="module")
def app_paths():
    app = create_app(Settings(), model=LoadedModel(MVDescModel(ModelConfig()), "0" * 64))
    return set(app.openapi()["paths"])


def load_all(path: Path) -> list[dict]:
    return [d for d in yaml.safe_load_all(path.read_text()) if d]


def test_k8s_manifests(app_paths):
    docs = {d["kind"]: d for f in sorted(K8S.glob("*.yaml")) for d in load_all(f)}
    assert {"Deployment", "Service", "HorizontalPodAutoscaler"} <= set(docs)
    dep, svc, hpa = docs["Deployment"], docs["Service"], docs["HorizontalPodAutoscaler"]
    container = dep["spec"]["template"]["spec"]["containers"][0]
    port = {p["name"]: p["containerPort"] for p in container["ports"]}["http"]
    assert port == Settings().port == 8000
    for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
        get = container[probe]["httpGet"]
        assert get["path"] in app_paths and get["port"] in ("http", port), probe
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert container["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert container["resources"]["requests"]["cpu"] and container["resources"]["limits"]["memory"]
    env = {e["name"] for e in container["env"]}
    assert all(name.startswith("MVDESC_") for name in env)
    settings_fields = {f"MVDESC_{k.upper()}" for k in Settings.model_fields}
    assert env <= settings_fields, env - settings_fields
    labels = dep["spec"]["template"]["metadata"]["labels"]
    assert dep["spec"]["selector"]["matchLabels"].items() <= labels.items()
    assert svc["spec"]["selector"].items() <= labels.items()
    assert svc["spec"]["ports"][0]["targetPort"] in ("http", port)
    ref = hpa["spec"]["scaleTargetRef"]
    assert ref["kind"] == "Deployment" and ref["name"] == dep["metadata"]["name"]
    assert dep["spec"]["template"]["spec"]["securityContext"]["runAsNonRoot"] is True
    assert dep["spec"]["template"]["metadata"]["annotations"]["prometheus.io/path"] in app_paths


def test_compose(app_paths):
    compose = yaml.safe_load((ROOT / "deploy" / "docker-compose.yml").read_text())
    svc = compose["services"]["mvdesc"]
    assert svc["ports"] == ["8000:8000"]
    assert (ROOT / "deploy" / svc["build"]["context"] / svc["build"]["dockerfile"]).is_file()
    probe = " ".join(svc["healthcheck"]["test"])
    assert re.search(r"http://127\.0\.0\.1:8000(/\w+)", probe).group(1) in app_paths
    assert set(svc["environment"]) <= {f"MVDESC_{k.upper()}" for k in Settings.model_fields}


def copied_sources(dockerfile_text: str) -> list[str]:
    """Every source path of the Dockerfile's COPY lines from the build context (not --from)."""
    out = []
    for line in re.findall(r"^COPY (?!--from)(.+)$", dockerfile_text, re.M):
        out += [p.rstrip("/") for p in line.split()[:-1] if not p.startswith("--")]
    return out


@pytest.mark.parametrize("name", ["Dockerfile", "Dockerfile.cuda"])
def test_every_copied_file_is_readable_by_the_runtime_user(name):
    """Issue 10 item 10: COPY keeps the modes, and the image runs as uid 10001 (not the owner):
    every copied file must be world-readable and every copied folder world-searchable."""
    import stat

    text = (ROOT / name).read_text()
    assert re.search(r"^USER 10001$", text, re.M)
    bad = []
    for src in copied_sources(text):
        top = ROOT / src
        paths = [top] + ([p for p in top.rglob("*") if "__pycache__" not in p.parts] if top.is_dir() else [])
        for p in paths:
            mode = stat.S_IMODE(p.stat().st_mode)
            need = 0o005 if p.is_dir() else 0o004
            if mode & need != need:
                bad.append(f"{p.relative_to(ROOT)} ({oct(mode)})")
    assert not bad, bad


@pytest.mark.parametrize("name", ["Dockerfile", "Dockerfile.cuda"])
def test_dockerfiles(name, app_paths):
    text = (ROOT / name).read_text()
    assert re.search(r"^USER 10001$", text, re.M)  # non-root
    assert re.search(r"^EXPOSE 8000$", text, re.M)
    health = re.search(r"^HEALTHCHECK .*?(http://127\.0\.0\.1:8000(/\w+))", text, re.M | re.S)
    assert health and health.group(2) in app_paths
    code = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("#"))
    assert "MVDESC_CHECKPOINT" not in code  # the package's bundled default checkpoint is the image's default
    assert 'CMD ["mvdesc", "serve"]' in text
    # the base image is a build argument, used by every stage
    assert re.search(r"^ARG BASE_IMAGE=\S+$", text, re.M)
    froms = re.findall(r"^FROM (\S+)", text, re.M)
    assert froms and all(f == "${BASE_IMAGE}" for f in froms), froms
    for src in copied_sources(text):
        assert (ROOT / src).exists(), src  # every copied path is in the repository
    if name == "Dockerfile":
        assert "download.pytorch.org/whl/cpu" in text  # the CPU build of torch


def test_image_build_keeps_the_healthcheck_and_leaves_nothing_behind():
    """podman's default OCI format drops HEALTHCHECK: every podman build the Dockerfiles and the
    image test give uses the docker format. The CPU image's build stage is labelled, so the untagged
    image it leaves can be pruned by that label; the build's scratch files are ignored by git."""
    for name in ("Dockerfile", "Dockerfile.cuda"):
        builds = re.findall(r"podman[^\n]* build [^\n]*", (ROOT / name).read_text())
        assert builds and all("--format docker" in b for b in builds), (name, builds)
    text = (ROOT / "Dockerfile").read_text()
    stage = re.search(r"^FROM \S+ AS build\n(?:#.*\n)*LABEL mvdesc\.stage=build$", text, re.M)
    assert stage, "the build stage's first instruction labels it (every image it leaves carries the label)"
    assert "podman image prune -f --filter label=mvdesc.stage=build" in text
    image_test = (ROOT / "tests" / "deploy" / "test_image.py").read_text()
    assert '"build", "--format", "docker"' in image_test and '"prune", "-f", "--filter", BUILD_STAGE' in image_test
    ignored = (ROOT / ".gitignore").read_text().split()
    assert {"/base.tar", "/containers.conf"} <= set(ignored)


def _quantity(q: str) -> float:
    """A Kubernetes quantity ("2", "500m", "6Gi", "500000000") as a number (CPUs or bytes)."""
    units = {"m": 1e-3, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "k": 1e3, "M": 1e6, "G": 1e9}
    m = re.fullmatch(r"([0-9.]+)([A-Za-z]*)", str(q))
    assert m and (m.group(2) in units or not m.group(2)), q
    return float(m.group(1)) * units.get(m.group(2), 1)


def test_kuberay_cluster():
    """deploy/kuberay: the RayCluster runs the image its Dockerfile builds (the CPU image plus the
    Ray version the cluster declares, one the mvdesc[ray] extra allows), as the image's user; the
    head takes no tasks; each worker pod offers Ray as many CPUs as its limit; every pod mounts the
    one data volume at the same path and an in-memory /dev/shm larger than its object store."""
    kuberay = ROOT / "deploy" / "kuberay"
    docs = {d["kind"]: d for d in load_all(kuberay / "raycluster.yaml")}
    assert set(docs) == {"PersistentVolumeClaim", "RayCluster"}
    rc, pvc = docs["RayCluster"], docs["PersistentVolumeClaim"]
    assert rc["apiVersion"] == "ray.io/v1" and "ReadWriteMany" in pvc["spec"]["accessModes"]

    dockerfile = (kuberay / "Dockerfile").read_text()
    pinned = re.search(r'"ray\[default\]==([0-9.]+)"', dockerfile).group(1)
    assert rc["spec"]["rayVersion"] == pinned
    extra = re.search(r'^ray = \["ray>=([0-9.]+)"\]$', (ROOT / "pyproject.toml").read_text(), re.M).group(1)
    as_tuple = lambda v: tuple(int(x) for x in v.split("."))  # noqa: E731
    assert as_tuple(pinned) >= as_tuple(extra)
    cpu_tag = re.search(r"build (?:--format docker )?-t (\S+) \.", (ROOT / "Dockerfile").read_text()).group(1)
    assert re.search(rf"^ARG MVDESC_IMAGE={re.escape(cpu_tag)}$", dockerfile, re.M) and "FROM ${MVDESC_IMAGE}" in dockerfile
    ray_tag = re.search(r"-f deploy/kuberay/Dockerfile -t (\S+) \.$", dockerfile, re.M).group(1)
    assert re.search(r"^USER 10001$", dockerfile, re.M) and re.search(r"^HEALTHCHECK NONE$", dockerfile, re.M)
    builds = re.findall(r"podman[^\n]* build [^\n]*", dockerfile)
    assert builds and all("--format docker" in b for b in builds)

    head = rc["spec"]["headGroupSpec"]
    assert head["rayStartParams"]["num-cpus"] == "0"
    groups = [("head", head, None)] + [(g["groupName"], g, g["rayStartParams"]["num-cpus"]) for g in rc["spec"]["workerGroupSpecs"]]
    assert len(groups) >= 2
    for name, group, ray_cpus in groups:
        pod = group["template"]["spec"]
        assert pod["securityContext"]["runAsNonRoot"] is True and pod["securityContext"]["runAsUser"] == 10001, name
        (container,) = pod["containers"]
        assert container["image"] == ray_tag, name
        res = container["resources"]
        for key in ("cpu", "memory"):
            assert _quantity(res["requests"][key]) <= _quantity(res["limits"][key]), (name, key)
        if ray_cpus is not None:
            assert _quantity(ray_cpus) == _quantity(res["limits"]["cpu"]) >= 1, name
            assert 0 <= group["minReplicas"] <= group["replicas"] <= group["maxReplicas"], name
        volumes = {v["name"]: v for v in pod["volumes"]}
        mounts = {m["mountPath"]: m["name"] for m in container["volumeMounts"]}
        assert volumes[mounts["/data"]]["persistentVolumeClaim"]["claimName"] == pvc["metadata"]["name"], name
        shm = volumes[mounts["/dev/shm"]]["emptyDir"]
        assert shm["medium"] == "Memory"
        assert _quantity(group["rayStartParams"]["object-store-memory"]) < _quantity(shm["sizeLimit"]), name
    guide = (ROOT / "docs" / "cluster.md").read_text()
    assert "deploy/kuberay/raycluster.yaml" in guide and "--executor ray" in guide and ray_tag in guide
