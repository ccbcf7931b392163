"""``python -m mvdesc.cli``: the ``mvdesc`` command (also what ``torchrun -m mvdesc.cli`` runs)."""

from __future__ import annotations

from . import main

main()
