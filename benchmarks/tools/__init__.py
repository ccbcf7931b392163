"""Small helpers that compare results; each is a module: ``python -m benchmarks.tools.<name> --help``."""
