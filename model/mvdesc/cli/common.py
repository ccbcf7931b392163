"""What the ``mvdesc`` commands share: the option enums and help texts, the one-line error and
warning output, checkpoint loading and the parsing of values the library does not parse itself.

Every failure is one ``error: <message>`` line on stderr and an exit code (2: bad input);
results go to stdout (JSON) or files, progress and messages to stderr.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import NoReturn, Optional

import typer

from .. import CHECKPOINT_ENV

CHECKPOINT_HELP = (f"Checkpoint: an mvdesc .safetensors file, the published weights folder, or a bundled checkpoint's "
                   f"name (default: fast, any orientation; local-frame: 4 in-plane rotations, a little more accurate, "
                   f"twice the network's work; upright: for upright scans only) "
                   f"(default ${CHECKPOINT_ENV}, else the bundled default checkpoint when the package has one).")
EXIT_BAD_INPUT = 2
EXIT_REGISTRATION_FAILED = 3


class Device(str, Enum):
    cpu = "cpu"
    cuda = "cuda"


class Precision(str, Enum):
    auto = "auto"
    fp32 = "fp32"
    bf16 = "bf16"
    int8 = "int8"


class Engine(str, Enum):
    auto = "auto"
    torch = "torch"
    openvino = "openvino"


class Frame(str, Enum):
    up = "up"
    local = "local"


class Estimator(str, Enum):
    sc2 = "sc2"
    ransac = "ransac"


class Candidates(str, Enum):
    both = "both"
    mutual = "mutual"
    top2 = "top2"


FRAME_HELP = ("Keypoint frame (default: the one the model was trained in): up (the checkpoint's up vector, the cloud's "
              "-y axis: for upright scans) or local (each keypoint's own tangent axis within 0.3 m: the same descriptor "
              "however the cloud is turned, for scans that are not upright).")
PRECISION_HELP = ("Network precision (auto: int8 for the bundled default on a CPU with AVX2 or better, else fp32; "
                  "fp32: the reference; bf16: OpenVINO or torch where the hardware has it, opt-in; int8: OpenVINO on "
                  "the CPU, shipped for the bundled default, made once for other checkpoints: "
                  "docs/usage.md#engines-and-precision).")
ENGINE_HELP = "Network engine (auto: OpenVINO on CPU when installed, else torch; torch on CUDA)."
ESTIMATOR_HELP = ("Pose estimator: sc2 (second-order spatial compatibility: seeds grown into consensus sets, "
                  "default) or ransac (Open3D's correspondence RANSAC: --max-iterations, --confidence).")
CANDIDATES_HELP = ("Correspondences the estimator sees: both (each keypoint's nearest neighbour in descriptor space, "
                   "from both clouds; default) or mutual (mutual nearest neighbours only).")
EXACT_HELP = "Reference path: the cloud as given (no sampling), whole-cloud normals and rendering, torch fp32 (slower; for checking)."
VOXEL_HELP = ("Canonical input sampling in metres: the cloud is drawn as the centroids of its points per voxel "
              "(default: the model's, from its checkpoint; 0: the cloud as given). Keypoints stay indices into CLOUD.")


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``error: <message>`` on stderr and leave with exit ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def _fail_input(exc) -> NoReturn:
    """An :class:`~mvdesc.errors.InputError` as its ``error: <code>: <message>`` line, exit 2."""
    _fail(f"{exc.code}: {exc.message}")


def _warn(warnings: list[str]) -> None:
    for w in warnings:
        typer.echo(f"warning: {w}", err=True)


def _load(checkpoint: Optional[Path], device: str):
    """Load the model (--checkpoint, else $MVDESC_CHECKPOINT, else the bundled default) onto
    ``device``; every failure is one ``error: <code>: <message>`` line and exit 2."""
    from ..checkpoint import CheckpointError, load_model
    from ..errors import InputError

    try:
        return load_model(checkpoint, device=device)
    except CheckpointError as exc:
        _fail(f"{exc.code}: {exc}")
    except InputError as exc:  # device_unavailable: CUDA asked of a CPU-only torch or machine
        _fail_input(exc)


def _load_file(checkpoint: Optional[Path]):
    """The checkpoint read without torch (:func:`~mvdesc.model_file.read_model_file`: describe
    then imports torch only if it must), or, for what that reader does not take (the published
    weights' folder), the torch model (:func:`_load`); failures as :func:`_load`'s."""
    from ..model_file import CheckpointError, read_model_file, resolve_checkpoint

    try:
        path = resolve_checkpoint(checkpoint)
        if path.is_dir():
            return _load(checkpoint, "cpu")
        return read_model_file(path)
    except CheckpointError as exc:
        _fail(f"{exc.code}: {exc}")


def _load_for(checkpoint: Optional[Path], device: str):
    """The model for describing on ``device``: on the CPU read without torch (:func:`_load_file`,
    the default path then needs none), else the torch model (:func:`_load`)."""
    return _load_file(checkpoint) if device == "cpu" else _load(checkpoint, device)


def _options(**kwargs):
    """A checked :class:`~mvdesc.inference.DescribeOptions` of the raw flag values; a bad value
    (its ``InputError``) is one error line and exit 2."""
    from ..errors import InputError
    from ..inference import DescribeOptions

    try:
        return DescribeOptions(**kwargs)
    except InputError as exc:
        _fail_input(exc)


def _radius(value: Optional[str]):
    """--radius as :func:`~mvdesc.inference.parse_radius` reads it: None, 'per-point' or metres."""
    from ..errors import InputError
    from ..inference import parse_radius

    try:
        return parse_radius(value, "--radius")
    except InputError as exc:
        _fail_input(exc)


def _origin(value: str) -> tuple[float, float, float]:
    """--sensor-origin as :func:`~mvdesc.inference.parse_origin` reads it: 'x,y,z' metres."""
    from ..errors import InputError
    from ..inference import parse_origin

    try:
        return parse_origin(value, "--sensor-origin")
    except InputError as exc:
        _fail_input(exc)


def _numbers(value: str, count: int, what: str, cast=float) -> tuple:
    """``count`` comma-separated numbers of ``value`` (each through ``cast``), else exit 2 naming ``what``."""
    try:
        vals = tuple(cast(v) for v in value.split(","))
    except ValueError:
        vals = ()
    if len(vals) != count:
        _fail(f"{what} must be {count} comma-separated numbers, got {value!r}")
    return vals
