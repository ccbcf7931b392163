"""Property-based fuzzing of the OpenAPI schema (schemathesis + hypothesis): no request may get
a 5xx, and every error has the one error shape. Bounded: 30 valid-by-schema examples per operation
and 30 invalid ones for the two upload operations, derandomized so CI runs are repeatable."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode

from mvdesc.checkpoint import load_checkpoint
from mvdesc_service import Settings, create_app

CASES = [(op, GenerationMode.POSITIVE) for op in ("healthz", "readyz", "metrics", "model_info", "describe", "register")]
CASES += [(op, GenerationMode.NEGATIVE) for op in ("describe", "register")]  # the others take no input


@pytest.fixture(scope="module")
def api_schema(tiny_checkpoint):
    # small limits keep every generated request cheap
    app = create_app(Settings(max_keypoints=16, max_points=50_000, request_timeout_s=60),
                     model=load_checkpoint(tiny_checkpoint))
    return schemathesis.openapi.from_asgi("/openapi.json", app)


@pytest.mark.parametrize("operation_id,mode", CASES, ids=[f"{o}-{m.value}" for o, m in CASES])
def test_no_server_errors(api_schema, operation_id, mode):
    operation = api_schema.find_operation_by_id(operation_id)
    seen = []

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=30, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def check(case):
        response = case.call()
        seen.append(response.status_code)
        assert response.status_code < 500, (case.method, case.path, response.status_code, response.text[:300])
        if response.status_code >= 400:
            body = response.json()
            assert set(body) == {"error"} and set(body["error"]) == {"code", "message"}, body

    check()
    assert seen  # the strategy produced requests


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
