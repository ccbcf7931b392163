"""The OpenAPI schema says what each endpoint can answer and which requests it accepts (the
schemathesis run in test_service_fuzz.py holds the server to it)."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from mvdesc.checkpoint import LoadedModel
from mvdesc.config import ModelConfig
from mvdesc.network import MVDescModel
from mvdesc_service import Settings, create_app
from mvdesc_service.errors import STATUS

UPLOADS = ("/v1/describe", "/describe", "/v1/register", "/register")


def spec_of(**settings) -> dict:
    app = create_app(Settings(warm_up=False, **settings), model=LoadedModel(MVDescModel(ModelConfig()), "0" * 64))
    return app.openapi()


@pytest.fixture(scope="module")
def spec():
    return spec_of(max_keypoints=16)


def body_of(spec, path):
    ref = spec["paths"][path]["post"]["requestBody"]["content"]["multipart/form-data"]["schema"]["$ref"]
    return spec["components"]["schemas"][ref.rsplit("/", 1)[1]]


def test_each_endpoint_lists_the_statuses_it_can_answer(spec):
    statuses = {(path, method): set(op["responses"]) for path, ops in spec["paths"].items() for method, op in ops.items()}
    assert statuses[("/healthz", "get")] == {"200"} and statuses[("/metrics", "get")] == {"200"}
    assert statuses[("/readyz", "get")] == {"200", "503"}
    assert statuses[("/v1/model", "get")] == {"200", "401", "503"}
    for path in UPLOADS:  # 504: the per-request time limit
        assert statuses[(path, "post")] == {"200", "400", "401", "413", "415", "422", "503", "504"}, path
    for path, ops in spec["paths"].items():
        for op in ops.values():
            for status, response in op["responses"].items():
                if status != "200":  # the one error shape, described by the codes that give the status
                    assert response["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/ErrorResponse"}
                    assert all(code in response["description"] for code, s in STATUS.items() if s == int(status))
    assert "HTTPValidationError" not in spec["components"]["schemas"]  # FastAPI's own 422 shape is never sent


def test_upload_bodies_state_the_rules_the_server_checks(spec):
    describe = body_of(spec, "/v1/describe")
    assert {**describe, "title": ""} == {**body_of(spec, "/describe"), "title": ""}
    assert describe["oneOf"] == [{"required": ["keypoints"]}, {"required": ["num_keypoints"]}]
    props = describe["properties"]
    assert props["num_keypoints"]["maximum"] == 16 and props["frame"]["enum"] == ["up", "local"]
    assert {b.get("const") for b in props["radius"]["anyOf"]} == {None, "per-point"}
    assert not any("null" in str(p.get("anyOf", "")) for p in props.values())  # a form field is sent or left out
    kp = re.compile(props["keypoints"]["pattern"])
    assert kp.fullmatch("[0, 17, 256]") and kp.fullmatch("[" + ",".join(["1"] * 16) + "]")
    assert not any(kp.fullmatch(v) for v in ("[]", "[-1]", "[1.5]", "[0, 1", "[" + ",".join(["1"] * 17) + "]"))
    origin = re.compile(props["sensor_origin"]["pattern"])
    assert origin.fullmatch("[0, 0, 1.5]") and origin.fullmatch("1,-2,3e2") and not origin.fullmatch("[0, 0]")
    register = body_of(spec, "/v1/register")
    assert "oneOf" not in register  # given indices and a sampled count may be combined
    assert register["properties"]["target_keypoints"]["pattern"] == props["keypoints"]["pattern"]
    for path, files in (("/v1/describe", {"cloud"}), ("/v1/register", {"source", "target"})):
        encoding = spec["paths"][path]["post"]["requestBody"]["content"]["multipart/form-data"]["encoding"]
        assert set(encoding) == files and all("application/x-ply" in e["contentType"] for e in encoding.values())


def test_api_keys_appear_as_security_schemes():
    assert "securitySchemes" not in spec_of().get("components", {})
    spec = spec_of(api_keys="k1")
    assert set(spec["components"]["securitySchemes"]) == {"bearer", "apiKey"}
    secured = {path for path, ops in spec["paths"].items() for op in ops.values() if op.get("security")}
    assert secured == {"/v1/model", *UPLOADS}


def test_metrics_label_every_route_by_its_template():
    app = create_app(Settings(warm_up=False), model=LoadedModel(MVDescModel(ModelConfig()), "0" * 64))
    with TestClient(app) as c:
        for path in ("/openapi.json", "/docs", "/healthz", "/nope"):
            c.get(path)
        c.put("/v1/describe")
        c.post("/describe", json={})  # refused before routing
        text = c.get("/metrics").text
    for route, method, status in (("/openapi.json", "GET", 200), ("/docs", "GET", 200), ("/healthz", "GET", 200),
                                  ("unmatched", "GET", 404), ("/v1/describe", "PUT", 405), ("/describe", "POST", 415)):
        assert f'mvdesc_requests_total{{method="{method}",route="{route}",status="{status}"}} 1.0' in text, route
