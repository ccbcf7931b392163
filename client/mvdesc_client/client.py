"""``Client`` (sync) and ``AsyncClient`` for the mvdesc service.

Both retry with exponential backoff on 503 (honouring Retry-After) and on connection errors,
then raise a typed :mod:`~mvdesc_client.errors` exception carrying the server's error code.
"""

from __future__ import annotations

import asyncio
import io
import itertools
import json
import time
from typing import Any, Sequence

import httpx
import numpy as np

from .errors import ConnectionFailed, MVDescError, Timeout, from_response
from .models import DescribeResult, Registration
from .ply import CloudInput, encode_cloud

NPY = "application/x-npy"


def _indices(value) -> str | None:
    if value is None:
        return None
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError("keypoints must be a 1-D sequence of integer point indices")
    return json.dumps([int(v) for v in arr])


def _form(**fields: Any) -> dict[str, str]:
    out = {}
    for k, v in fields.items():
        if v is None:
            continue
        if isinstance(v, bool):
            out[k] = "true" if v else "false"
        elif isinstance(v, (list, tuple, np.ndarray)):
            out[k] = json.dumps([float(x) for x in v])
        else:
            out[k] = str(v)
    return out


def _describe_request(cloud, keypoints, num_keypoints, seed, radius, dist_factor, sensor_origin, normals, frame=None):
    if (keypoints is None) == (num_keypoints is None):
        raise ValueError("give exactly one of keypoints or num_keypoints")
    name, data = encode_cloud(cloud, normals)
    files = {"cloud": (name, data, "application/octet-stream")}
    form = _form(keypoints=_indices(keypoints), num_keypoints=num_keypoints, seed=seed, radius=radius,
                 dist_factor=dist_factor, sensor_origin=sensor_origin, frame=frame)
    return files, form


def _register_request(source, target, source_keypoints, target_keypoints, num_keypoints, distance, max_iterations,
                      confidence, seed, icp, radius, dist_factor, sensor_origin, free_space_check=True, frame=None,
                      estimator=None, candidates=None, verify=None):
    sname, sdata = encode_cloud(source)
    tname, tdata = encode_cloud(target)
    files = {"source": (sname, sdata, "application/octet-stream"), "target": (tname, tdata, "application/octet-stream")}
    form = _form(source_keypoints=_indices(source_keypoints), target_keypoints=_indices(target_keypoints),
                 num_keypoints=num_keypoints, distance=distance, max_iterations=max_iterations, confidence=confidence,
                 seed=seed, icp=icp, radius=radius, dist_factor=dist_factor, sensor_origin=sensor_origin,
                 free_space_check=free_space_check, frame=frame, estimator=estimator, candidates=candidates,
                 verify=verify)
    return files, form


def _error_for(resp: httpx.Response) -> MVDescError | None:
    """The typed error of a 4xx/5xx answer, None for success."""
    if resp.status_code < 400:
        return None
    try:
        err = resp.json()["error"]
        code, message = str(err["code"]), str(err["message"])
    except Exception:
        code, message = "http_error", resp.text[:500] or resp.reason_phrase
    retry = resp.headers.get("retry-after")
    return from_response(resp.status_code, code, message, float(retry) if retry and retry.isdigit() else None)


def _describe_result(resp: httpx.Response, keypoints) -> DescribeResult:
    if resp.headers.get("content-type", "").startswith(NPY):
        desc = np.load(io.BytesIO(resp.content), allow_pickle=False)
        return DescribeResult(desc, np.asarray(keypoints, dtype=np.int64), int(desc.shape[1]),
                              resp.headers.get("x-mvdesc-model", ""), None, [],
                              {"total": float(resp.headers.get("x-mvdesc-timing-ms", "nan"))})
    return DescribeResult.from_json(resp.json())


class _Base:
    def __init__(self, base_url: str, api_key: str | None, timeout: float, retries: int, backoff: float):
        self.base_url = base_url.rstrip("/")
        self.retries = retries
        self.backoff = backoff
        self.headers = {"User-Agent": "mvdesc-client"}
        if api_key:
            self.headers["Authorization"] = f"Bearer {api_key}"
        self.timeout = timeout

    def _retry_delay(self, attempt: int, error: MVDescError) -> float | None:
        """Seconds to wait before retry ``attempt + 1``, or None to give up: 503 answers (their
        Retry-After, else exponential backoff) and connection errors are retried."""
        if attempt >= self.retries or not (error.status == 503 or isinstance(error, ConnectionFailed)):
            return None
        return float(error.retry_after) if error.retry_after else self.backoff * (2 ** attempt)

    def _transport_error(self, exc: httpx.TransportError) -> MVDescError:
        if isinstance(exc, httpx.TimeoutException):
            return Timeout(f"no answer within {self.timeout} s ({exc})", code="client_timeout")
        return ConnectionFailed(f"{self.base_url}: {exc}", code="connection_failed")


class Client(_Base):
    """Synchronous client. ``Client("http://127.0.0.1:8000", api_key=None, timeout=600)``.

    Clouds may be a path, PLY bytes or an (N, 3) numpy array in metres.
    """

    def __init__(self, base_url: str, api_key: str | None = None, timeout: float = 600.0, retries: int = 3,
                 backoff: float = 0.5, transport: httpx.BaseTransport | None = None):
        super().__init__(base_url, api_key, timeout, retries, backoff)
        self._http = httpx.Client(base_url=self.base_url, headers=self.headers, timeout=timeout, transport=transport)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _request(self, method: str, path: str, **kwargs) -> httpx.Response:
        for attempt in itertools.count():
            try:
                resp = self._http.request(method, path, **kwargs)
                error = _error_for(resp)
            except httpx.TransportError as exc:
                error = self._transport_error(exc)
            if error is None:
                return resp
            delay = self._retry_delay(attempt, error)
            if delay is None:
                raise error
            time.sleep(delay)

    def health(self) -> bool:
        return self._request("GET", "/healthz").json().get("status") == "ok"

    def ready(self) -> bool:
        try:
            return self._http.get("/readyz").status_code == 200
        except httpx.TransportError:
            return False

    def model(self) -> dict[str, Any]:
        return self._request("GET", "/v1/model").json()

    def describe(self, cloud: CloudInput, keypoints: Sequence[int] | np.ndarray | None = None,
                 num_keypoints: int | None = None, *, seed: int | None = None, radius: float | str | None = None,
                 dist_factor: float | None = None, sensor_origin: Sequence[float] | None = None,
                 normals: np.ndarray | None = None, npy: bool = False, frame: str | None = None) -> DescribeResult:
        """Descriptors of ``keypoints`` (or of ``num_keypoints`` sampled by the server).
        ``frame``: ``"up"`` (upright scans) or ``"local"`` (each keypoint's
        own frame: for scans that are not upright); None: the frame the server's model was trained in."""
        files, form = _describe_request(cloud, keypoints, num_keypoints, seed, radius, dist_factor, sensor_origin, normals,
                                        frame)
        if npy and keypoints is None:
            raise ValueError("npy=True needs explicit keypoints (the .npy body carries only descriptors)")
        headers = {"Accept": NPY} if npy else None
        resp = self._request("POST", "/v1/describe", files=files, data=form, headers=headers)
        return _describe_result(resp, keypoints)

    def register(self, source: CloudInput, target: CloudInput, *, source_keypoints=None, target_keypoints=None,
                 num_keypoints: int | None = None, distance: float | None = None, max_iterations: int | None = None,
                 confidence: float | None = None, seed: int | None = None, icp: bool = True,
                 radius: float | str | None = None, dist_factor: float | None = None,
                 sensor_origin: Sequence[float] | None = None, free_space_check: bool = True,
                 frame: str | None = None, estimator: str | None = None, candidates: str | None = None,
                 verify: int | None = None) -> Registration:
        """Register ``source`` onto ``target``; ``transformation`` maps source into target's frame.
        ``sensor_origin``: where each cloud's sensor was, in its own frame (normals face it, the
        free-space check looks from it); ``free_space_check=False`` for clouds not in their sensor's
        frame; ``frame`` as for :meth:`describe`; ``estimator`` ``"sc2"`` (the server's default) or
        ``"ransac"`` (``max_iterations``, ``confidence``), ``candidates`` ``"both"`` (default) or ``"mutual"``;
        ``verify``: distinct hypotheses scored on the clouds before the best is refined (None: the server's default)."""
        files, form = _register_request(source, target, source_keypoints, target_keypoints, num_keypoints, distance,
                                        max_iterations, confidence, seed, icp, radius, dist_factor, sensor_origin,
                                        free_space_check, frame, estimator, candidates, verify)
        return Registration.from_json(self._request("POST", "/v1/register", files=files, data=form).json())


class AsyncClient(_Base):
    """Asynchronous client with the same methods as :class:`Client` (awaitable)."""

    def __init__(self, base_url: str, api_key: str | None = None, timeout: float = 600.0, retries: int = 3,
                 backoff: float = 0.5, transport: httpx.AsyncBaseTransport | None = None):
        super().__init__(base_url, api_key, timeout, retries, backoff)
        self._http = httpx.AsyncClient(base_url=self.base_url, headers=self.headers, timeout=timeout, transport=transport)

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    async def _request(self, method: str, path: str, **kwargs) -> httpx.Response:
        for attempt in itertools.count():
            try:
                resp = await self._http.request(method, path, **kwargs)
                error = _error_for(resp)
            except httpx.TransportError as exc:
                error = self._transport_error(exc)
            if error is None:
                return resp
            delay = self._retry_delay(attempt, error)
            if delay is None:
                raise error
            await asyncio.sleep(delay)

    async def health(self) -> bool:
        return (await self._request("GET", "/healthz")).json().get("status") == "ok"

    async def ready(self) -> bool:
        try:
            return (await self._http.get("/readyz")).status_code == 200
        except httpx.TransportError:
            return False

    async def model(self) -> dict[str, Any]:
        return (await self._request("GET", "/v1/model")).json()

    async def describe(self, cloud: CloudInput, keypoints=None, num_keypoints: int | None = None, *,
                       seed: int | None = None, radius: float | str | None = None, dist_factor: float | None = None,
                       sensor_origin: Sequence[float] | None = None, normals: np.ndarray | None = None,
                       npy: bool = False, frame: str | None = None) -> DescribeResult:
        files, form = _describe_request(cloud, keypoints, num_keypoints, seed, radius, dist_factor, sensor_origin, normals,
                                        frame)
        if npy and keypoints is None:
            raise ValueError("npy=True needs explicit keypoints (the .npy body carries only descriptors)")
        headers = {"Accept": NPY} if npy else None
        resp = await self._request("POST", "/v1/describe", files=files, data=form, headers=headers)
        return _describe_result(resp, keypoints)

    async def register(self, source: CloudInput, target: CloudInput, *, source_keypoints=None, target_keypoints=None,
                       num_keypoints: int | None = None, distance: float | None = None,
                       max_iterations: int | None = None, confidence: float | None = None, seed: int | None = None,
                       icp: bool = True, radius: float | str | None = None, dist_factor: float | None = None,
                       sensor_origin: Sequence[float] | None = None, free_space_check: bool = True,
                       frame: str | None = None, estimator: str | None = None,
                       candidates: str | None = None, verify: int | None = None) -> Registration:
        files, form = _register_request(source, target, source_keypoints, target_keypoints, num_keypoints, distance,
                                        max_iterations, confidence, seed, icp, radius, dist_factor, sensor_origin,
                                        free_space_check, frame, estimator, candidates, verify)
        return Registration.from_json((await self._request("POST", "/v1/register", files=files, data=form)).json())
