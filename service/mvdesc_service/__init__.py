"""mvdesc_service: the descriptor HTTP service (FastAPI).

``create_app(settings)`` builds the app; ``mvdesc serve`` runs it with uvicorn.
"""

from .app import create_app
from .settings import Settings

__all__ = ["Settings", "create_app"]
