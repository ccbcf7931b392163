"""scripts/bundle_checkpoint.py's lineage rule: what may become a bundled checkpoint of ours."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bundle_checkpoint", ROOT / "scripts" / "bundle_checkpoint.py")
B = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(B)

SCRATCH = {"source": "mvdesc train"}
TEACHERS = {"mvdesc-aaaaaaaaaaaa": {"source": "mvdesc train", "init": {"meta": SCRATCH}}}


def trained_from(meta: dict) -> dict:
    return {"source": "mvdesc train", "init": {"path": "x.safetensors", "meta": meta}}


def distilled(teacher: str) -> dict:
    return {"source": "mvdesc distill", "teacher": teacher}


def test_a_chain_of_training_runs_from_scratch_is_ours():
    assert B.ours(SCRATCH, TEACHERS)
    assert B.ours(trained_from(trained_from(SCRATCH)), TEACHERS)


def test_a_chain_that_starts_from_anything_else_is_not():
    assert not B.ours({"source": "mvdesc train", "init": {"path": "published.pth"}}, TEACHERS)  # weights of unknown origin
    assert not B.ours(trained_from({"source": "published"}), TEACHERS)
    assert not B.ours(trained_from({}), TEACHERS)


def test_a_student_of_a_bundled_checkpoint_of_ours_is_ours_and_so_is_training_on_from_it():
    assert B.ours(distilled("mvdesc-aaaaaaaaaaaa"), TEACHERS)
    assert B.ours(trained_from(trained_from(distilled("mvdesc-aaaaaaaaaaaa"))), TEACHERS)


def test_a_student_of_any_other_teacher_is_not():
    assert not B.ours(trained_from(distilled("mvdesc-a01acd4437ba")), TEACHERS)  # e.g. the published weights' id
    assert not B.ours(distilled(None), TEACHERS)
    bad = {"mvdesc-bbbbbbbbbbbb": {"source": "mvdesc train", "init": {"path": "published.pth"}}}
    assert not B.ours(distilled("mvdesc-bbbbbbbbbbbb"), bad)  # a bundled teacher whose own lineage fails
    loop = {"mvdesc-cccccccccccc": distilled("mvdesc-cccccccccccc")}
    assert not B.ours(distilled("mvdesc-cccccccccccc"), loop)  # a teacher that is its own student


def test_training_with_a_teacher_is_held_to_the_students_rule():
    taught = {"source": "mvdesc train", "teacher": "mvdesc-aaaaaaaaaaaa", "init": {"path": "s.safetensors", "meta": SCRATCH}}
    assert B.ours(taught, TEACHERS)
    assert B.ours(trained_from(taught), TEACHERS)
    for bad in ("mvdesc-a01acd4437ba", None):  # the published weights' id, or a teacher with no id
        assert not B.ours(dict(taught, teacher=bad), TEACHERS)
        assert not B.ours(trained_from(dict(taught, teacher=bad)), TEACHERS)


def test_the_bundled_checkpoints_and_the_one_rotation_lineage_pass():
    teachers = B.bundled_teachers()
    assert {"mvdesc-03c2a31aebb1", "mvdesc-d128ca6d88c2", "mvdesc-110ee73fac43"} <= set(teachers)
    assert all(B.ours(m, teachers) for m in teachers.values())
    from mvdesc.model_file import read_model_file

    for run in ("r10-onerot", "r13-onerot"):
        (path,) = (ROOT / "training" / run).glob("best-step_*.safetensors")
        assert B.ours(read_model_file(path).meta, teachers), run
