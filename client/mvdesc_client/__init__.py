"""mvdesc_client: the Python SDK for the mvdesc service (httpx, numpy, pydantic; no torch).

>>> from mvdesc_client import Client
>>> with Client("http://127.0.0.1:8000") as c:
...     res = c.describe("cloud_bin_0.ply", keypoints=[0, 17, 256])
...     reg = c.register("cloud_bin_1.ply", "cloud_bin_0.ply", num_keypoints=1000, seed=0)
"""

from .client import AsyncClient, Client
from .errors import (
    ConnectionFailed,
    InvalidInput,
    MVDescError,
    Overloaded,
    PayloadTooLarge,
    ServerError,
    Timeout,
    Unauthorized,
)
from .models import DescribeResult, Registration
from .ply import array_to_ply

__version__ = "0.1.0"

__all__ = [
    "AsyncClient", "Client", "ConnectionFailed", "DescribeResult", "InvalidInput", "MVDescError", "Overloaded",
    "PayloadTooLarge", "Registration", "ServerError", "Timeout", "Unauthorized", "array_to_ply",
]
