"""Routers, one per endpoint group."""
