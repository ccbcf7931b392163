"""mvdesc_service: the descriptor HTTP service (FastAPI). Built in issue 3; nothing here yet."""
