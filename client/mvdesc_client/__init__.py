"""mvdesc_client: the Python SDK for the mvdesc service (httpx; no torch). Built in issue 3."""

__version__ = "0.1.0"
