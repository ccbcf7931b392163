"""Tests of mvdesc.reconstruct (a package, so its conftest and test modules do not shadow the top-level ones)."""
