"""Property-based fuzzing of the OpenAPI schema (schemathesis + hypothesis) with all of
schemathesis's checks: no request gets a 5xx, every answer is one the schema documents (status,
content type, body: errors in the one error shape), schema-valid requests are accepted and
schema-invalid ones refused. Bounded: 25 examples per operation and mode, derandomized so CI runs
are repeatable, through ASGI (no socket).

The schema states the rules the server checks by hand (exactly one of keypoints or num_keypoints,
the radius and origin formats, the frame names, the limits). Two things no schema can state are
supplied here: what a point cloud file is (a strategy for the cloud uploads' media type) and that
keypoint indices must exist in the uploaded cloud (schema-valid index lists are mapped into it)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import CHECKS

from conftest import synthetic_scene
from mvdesc.checkpoint import load_checkpoint
from mvdesc_service import Settings, create_app
from mvdesc_service.forms import KEYPOINT_FIELDS, keypoints_pattern
from plyfiles import ascii_ply, binary_ply

OPERATIONS = ("healthz", "readyz", "metrics", "model_info", "describe", "register")
CASES = [(op, GenerationMode.POSITIVE) for op in OPERATIONS]
CASES += [(op, GenerationMode.NEGATIVE) for op in ("describe", "register")]  # the others take no input
CLOUD_POINTS = 64  # every generated cloud has this many points
MAX_KEYPOINTS = 16
PLY = "application/x-ply"


def cloud_files() -> st.SearchStrategy[bytes]:
    """PLY files (binary or ascii) of CLOUD_POINTS points drawn from the synthetic scene, metres."""
    scene = synthetic_scene()[::7]

    def make(seed: int, binary: bool) -> bytes:
        pts = scene[np.random.default_rng(seed).choice(len(scene), CLOUD_POINTS, replace=False)]
        return binary_ply(pts) if binary else ascii_ply(pts)

    return st.builds(make, st.integers(0, 2**16), st.booleans())


def indices_into_the_cloud(ctx, body):
    """Schema-valid keypoint lists, mapped to distinct indices of the CLOUD_POINTS-point cloud."""
    fields = getattr(body, "body", body)  # a form body with per-part media types wraps the fields
    if isinstance(fields, dict):
        for name in KEYPOINT_FIELDS:
            value = fields.get(name)
            if isinstance(value, str) and KEYPOINTS.fullmatch(value):
                fields[name] = json.dumps(list(dict.fromkeys(i % CLOUD_POINTS for i in json.loads(value))))
    return body


KEYPOINTS = re.compile(keypoints_pattern(MAX_KEYPOINTS))


@pytest.fixture(scope="module")
def api_schema(tiny_checkpoint):
    # small limits keep every generated request cheap
    app = create_app(Settings(max_keypoints=MAX_KEYPOINTS, max_points=50_000, request_timeout_s=60),
                     model=load_checkpoint(tiny_checkpoint))
    schemathesis.openapi.media_type(PLY, cloud_files())  # one of the media types the schema gives cloud uploads
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.hooks.hook("map_body")(indices_into_the_cloud)
    # a keypoint count over the server's limit is refused with 413 (a size limit, as the docs say),
    # which is a rejection too
    schema.config.checks.negative_data_rejection.expected_statuses.append("413")
    return schema


@pytest.mark.parametrize("operation_id,mode", CASES, ids=[f"{o}-{m.value}" for o, m in CASES])
def test_schema_holds_under_all_checks(api_schema, operation_id, mode):
    operation = api_schema.find_operation_by_id(operation_id)
    seen = []

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=25, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def check(case):
        response = case.call_and_validate(checks=CHECKS.get_all(), timeout=120)  # loaded CI machines are slow
        seen.append(response.status_code)
        if response.status_code >= 400:
            body = response.json()
            assert set(body) == {"error"} and set(body["error"]) == {"code", "message"}, body

    check()
    assert seen  # the strategy produced requests
    if mode is GenerationMode.POSITIVE:
        assert 200 in seen, seen


@pytest.fixture(scope="module")
def fuzz_client(tiny_checkpoint):
    from fastapi.testclient import TestClient

    app = create_app(Settings(max_keypoints=16, max_points=5_000, request_timeout_s=60),
                     model=load_checkpoint(tiny_checkpoint))
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _ply_strategy():
    import numpy as np
    from hypothesis import strategies as st

    from plyfiles import ascii_ply, binary_ply

    floats = st.one_of(st.floats(-5, 5, width=32), st.sampled_from([float("nan"), float("inf"), 1e30, 0.0]))

    @st.composite
    def ply(draw):
        n = draw(st.integers(1, 40))
        pts = np.array(draw(st.lists(st.tuples(floats, floats, floats), min_size=n, max_size=n)), dtype=np.float32)
        data = bytearray(binary_ply(pts) if draw(st.booleans()) else ascii_ply(pts))
        mutation = draw(st.sampled_from(["none", "truncate", "flip", "count"]))
        if mutation == "truncate":
            data = data[: draw(st.integers(0, len(data)))]
        elif mutation == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
        elif mutation == "count":
            data = data.replace(f"element vertex {n}".encode(), f"element vertex {draw(st.integers(0, 10**9))}".encode())
        return bytes(data), n

    return ply()


def test_random_and_corrupted_plys_never_5xx(fuzz_client):
    from hypothesis import strategies as st

    codes = set()

    keypoint_lists = st.one_of(st.lists(st.integers(0, 0), min_size=1, max_size=1),
                               st.lists(st.integers(-3, 60), min_size=0, max_size=20))

    @given(ply=_ply_strategy(), keypoints=keypoint_lists,
           extra=st.dictionaries(st.sampled_from(["radius", "dist_factor", "sensor_origin", "seed"]),
                                 st.sampled_from(["0.02", "-1", "nan", "[0,0,0]", "[1e400,0,0]", "per-point", "x", "3"])))
    @settings(max_examples=60, deadline=None, derandomize=True, database=None, suppress_health_check=list(HealthCheck))
    def check(ply, keypoints, extra):
        data, _ = ply
        form = {"keypoints": str(keypoints), **extra}
        r = fuzz_client.post("/v1/describe", files={"cloud": ("c.ply", data)}, data=form)
        assert r.status_code < 500, (r.status_code, r.text[:300], form)
        body = r.json()
        if r.status_code >= 400:
            assert set(body) == {"error"} and set(body["error"]) == {"code", "message"}
            codes.add(body["error"]["code"])
        else:
            assert len(body["descriptors"]) == len(keypoints)
            codes.add("ok")

    check()
    assert len(codes) >= 4 and "ok" in codes, codes  # the generator reaches successes and several errors
