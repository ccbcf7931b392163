"""The app's OpenAPI schema: FastAPI's, with each upload body stating the rules the server enforces.

FastAPI writes the form fields' types and bounds. This adds what the handlers check themselves:
rules an operation declares with :func:`~mvdesc_service.routers.common.body_rules` (merged into
its body's schema), this server's limits (:func:`mvdesc_service.forms.limit_rules`), the media
types of the cloud uploads, optional fields without ``null`` (a form field is sent or left out),
and, when API keys are configured, the security schemes of the endpoints that answer 401.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI

from .forms import limit_rules
from .settings import Settings

FORM = "multipart/form-data"
# what cloud uploads are sent as; the server tells the format by the file name or the contents
CLOUD_MEDIA_TYPES = "application/x-ply, application/x-pcd, text/plain, application/octet-stream"
SECURITY_SCHEMES = {
    "bearer": {"type": "http", "scheme": "bearer"},
    "apiKey": {"type": "apiKey", "in": "header", "name": "X-API-Key"},
}


def install(app: FastAPI, settings: Settings) -> None:
    """Make ``app.openapi()`` return the refined schema (built once, as FastAPI's is)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            refine(FastAPI.openapi(app), settings)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def refine(spec: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """Apply the rules above to ``spec`` in place; returns it."""
    components = spec.setdefault("components", {})
    schemas = components.get("schemas", {})
    limits = limit_rules(settings)
    for path in spec["paths"].values():
        for op in path.values():
            content = op.get("requestBody", {}).get("content", {}).get(FORM)
            if content is not None:
                _refine_body(content, schemas, limits)
            if settings.api_keys and "401" in op.get("responses", {}):
                op["security"] = [{name: []} for name in SECURITY_SCHEMES]
    if settings.api_keys:
        components["securitySchemes"] = SECURITY_SCHEMES
    return spec


def _refine_body(content: dict[str, Any], schemas: dict[str, Any], limits: dict[str, dict[str, Any]]) -> None:
    ref = content["schema"].pop("$ref", None)
    body = schemas[ref.rsplit("/", 1)[1]] if ref else content["schema"]
    body.update(content["schema"])  # the operation's own rules (body_rules)
    content["schema"] = {"$ref": ref} if ref else body
    for name, prop in body.get("properties", {}).items():
        _drop_null(prop)
        prop.update(limits.get(name, {}))
        if prop.get("format") == "binary":
            content.setdefault("encoding", {})[name] = {"contentType": CLOUD_MEDIA_TYPES}


def _drop_null(prop: dict[str, Any]) -> None:
    """``anyOf: [X, null]`` -> X (keeping the field's other keywords), and no ``default: null``."""
    if "default" in prop and prop["default"] is None:
        del prop["default"]
    branches = prop.get("anyOf")
    if not branches or {"type": "null"} not in branches:
        return
    rest = [b for b in branches if b != {"type": "null"}]
    del prop["anyOf"]
    if len(rest) == 1:
        prop.update({k: v for k, v in rest[0].items() if k not in prop})
    else:
        prop["anyOf"] = rest
