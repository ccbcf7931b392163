"""Benchmark harnesses, accuracy runs, studies and tools, run from the repository root as modules
(``python -m benchmarks.speed --help``) so that they share :mod:`benchmarks.common`.

Top level: the maintained harnesses (``make bench``'s speed, memory and load runs; the Kitchen and
held-out accuracy runs). ``studies/``: experiments run to settle one question (int8 fidelity, the
local frame, the success rule). ``tools/``: small helpers that compare results. Paths are taken
from the working directory; most harnesses write their JSON under ``benchmarks/results/`` (ignored
by git) unless given ``--out``.
"""
