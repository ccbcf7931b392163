"""What the engines build for a model, kept in memory with the model object: one entry per
(model, key), refreshed when the model's tensors change. Models are never mutated, so what is
built from one (an export, a copy on another device) is shared by every caller of that object."""

from __future__ import annotations

import threading
import weakref
from typing import TYPE_CHECKING, Callable

from ..model_file import ModelFile

if TYPE_CHECKING:
    from torch import nn

_cache: "weakref.WeakKeyDictionary[nn.Module | ModelFile, dict]" = weakref.WeakKeyDictionary()
_lock = threading.RLock()


def fingerprint(net) -> tuple:
    """Changes whenever a parameter or buffer is replaced or modified in place (a torch model);
    a :class:`~mvdesc.model_file.ModelFile`'s tensors are read-only: its digest."""
    if isinstance(net, ModelFile):
        return (net.sha256,)
    return tuple((t.data_ptr(), t._version, t.device.type) for t in net.state_dict(keep_vars=True).values())


def cached(net, key: tuple, build: Callable[[], object]):
    """The value kept for ``(net, key)``, built with ``build()`` when there is none or ``net``'s
    tensors changed since (:func:`fingerprint`)."""
    fp = fingerprint(net)
    with _lock:
        entries = _cache.setdefault(net, {})
        hit = entries.get(key)
        if hit is not None and hit[0] == fp:
            return hit[1]
        value = build()
        entries[key] = (fp, value)
        return value
