"""Experiments run to settle one question; each is a module: ``python -m benchmarks.studies.<name> --help``."""
