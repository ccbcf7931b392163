"""A bounded, content-addressed cache of prepared cloud uploads, shared by the inference workers.

An upload is read (the library's one reader), unit-checked and wrapped in a
:class:`~mvdesc.inference.CachedCloud`, which keeps what the renderer draws of it whatever the
keypoints (canonical sample, radii, neighbour search) once a describe call has built it. The key
is the SHA-256 of the uploaded bytes and every setting that changes what the reader makes of
them (the form field, which names the cloud in messages; the file name's suffix, which picks the
format; the server's point limit), so a client describing many keypoint subsets of one cloud
pays the preparation once, with the same descriptors bit for bit. Entries are evicted least
recently used first once their approximate size (:attr:`CachedCloud.nbytes`) passes the bound;
a bound of 0 disables the cache. A cloud being prepared by one worker is awaited by the others
asking for it rather than prepared twice.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mvdesc.inference import CachedCloud

from .metrics import Metrics


@dataclass(frozen=True)
class PreparedUpload:
    """A read and checked upload: the cloud and the warnings of the units check."""

    cloud: CachedCloud
    warnings: tuple[str, ...]

    @property
    def nbytes(self) -> int:
        return self.cloud.nbytes


def upload_key(data: bytes, field: str, filename: str | None, max_points: int) -> str:
    """The cache key of an upload: its bytes' SHA-256 and the settings its reading depends on."""
    suffix = Path(filename).suffix.lower() if filename else ""
    return f"{hashlib.sha256(data).hexdigest()}|{field}|{suffix}|{max_points}"


class CloudCache:
    """LRU of :class:`PreparedUpload` by key, bounded by ``max_bytes`` (0: nothing is kept)."""

    def __init__(self, max_bytes: int, metrics: Metrics):
        self.max_bytes = max_bytes
        self.metrics = metrics
        self._entries: OrderedDict[str, tuple[PreparedUpload, int]] = OrderedDict()
        self._pending: dict[str, threading.Event] = {}
        self._bytes = 0
        self._lock = threading.Lock()

    @property
    def enabled(self) -> bool:
        return self.max_bytes > 0

    @property
    def nbytes(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: str, make: Callable[[], PreparedUpload]) -> tuple[PreparedUpload, bool]:
        """``(upload, hit)``: the entry for ``key``, else ``make()``'s (kept when it fits). An
        error of ``make`` is raised and nothing is kept; a thread waiting for the same key then
        tries itself."""
        if not self.enabled:
            return make(), False
        while True:
            with self._lock:
                found = self._entries.get(key)
                if found is not None:
                    self._entries.move_to_end(key)
                    self.metrics.cloud_cache_hits.inc()
                    return found[0], True
                event = self._pending.get(key)
                if event is None:
                    event = self._pending[key] = threading.Event()
                    break
            event.wait()
        try:
            self.metrics.cloud_cache_misses.inc()
            upload = make()
            with self._lock:
                self._store(key, upload)
            return upload, False
        finally:
            with self._lock:
                del self._pending[key]
            event.set()

    def settle(self, key: str) -> None:
        """Count an entry's size again (its cloud keeps what describe built) and evict to fit."""
        if not self.enabled:
            return
        with self._lock:
            found = self._entries.get(key)
            if found is not None:
                self._store(key, found[0])

    def _store(self, key: str, upload: PreparedUpload) -> None:
        """Insert or re-measure ``key`` as most recent, then evict the least recent to fit (lock held)."""
        old = self._entries.pop(key, None)
        if old is not None:
            self._bytes -= old[1]
        size = upload.nbytes
        if size <= self.max_bytes:
            self._entries[key] = (upload, size)
            self._bytes += size
        while self._bytes > self.max_bytes and self._entries:
            _, (_, dropped) = self._entries.popitem(last=False)
            self._bytes -= dropped
            self.metrics.cloud_cache_evictions.inc()
        self.metrics.cloud_cache_bytes.set(self._bytes)
        self.metrics.cloud_cache_entries.set(len(self._entries))
