"""``mvdesc`` command line: describe, register, reconstruct, import-weights, info, eval, train, distill, synth, fuse, serve.

One module per command group; each only parses its flags, calls the library and prints. Results
go to stdout (JSON) or files; progress and messages go to stderr. Bad input is exit 2 with one
line ``error: <code>: <message>``; a registration that did not succeed is exit 3. The library
is imported inside the commands, so ``mvdesc --help`` loads none of it.
"""

from __future__ import annotations

import typer

from .data import fuse, synth
from .describe import describe
from .distill import distill_cmd
from .evaluate import evaluate_cmd
from .reconstruct import reconstruct
from .register import register
from .serve import serve
from .train import train_cmd
from .weights import import_weights, info

__all__ = ["app", "main"]

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Learned multi-view descriptors for 3D point clouds.")

# registered in the order `mvdesc --help` lists them
app.command()(describe)
app.command()(register)
app.command()(reconstruct)
app.command("import-weights")(import_weights)
app.command()(info)
app.command("eval")(evaluate_cmd)
app.command("train")(train_cmd)
app.command("distill")(distill_cmd)
app.command()(synth)
app.command()(fuse)
app.command()(serve)


def main() -> None:  # pragma: no cover - console entry point
    _thread_lock_for_progress_bars()
    app()


def _thread_lock_for_progress_bars() -> None:
    """Give tqdm a thread lock before its first bar. Its default adds a multiprocessing RLock,
    whose import costs about 30 ms a process, for bars drawn by processes forked from this one;
    the command's bars are all drawn by its own process (workers, Ray's or torchrun's ranks, are
    processes of their own)."""
    import threading

    from tqdm.std import tqdm

    if "_lock" not in vars(tqdm):
        tqdm.set_lock(threading.RLock())
