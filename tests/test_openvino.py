"""mvdesc._openvino: OpenVINO imported with its model-conversion API held back until first use.

Each check runs in a fresh interpreter: whether a module is imported is process state."""

from __future__ import annotations

import pytest
from fresh import run_fresh

from mvdesc.engines.cpu import openvino_available

pytestmark = pytest.mark.skipif(not openvino_available(), reason="OpenVINO is not installed")


def test_converter_deferred_until_used():
    out = run_fresh("""
        import json, sys
        from mvdesc._openvino import openvino
        ov = openvino()
        held = "openvino.tools.ovc" in sys.modules
        finders = [type(f).__name__ for f in sys.meta_path]
        core = ov.Core()  # the runtime works without it
        import torch
        model = ov.convert_model(torch.nn.Linear(3, 2).eval(), example_input=torch.zeros(1, 3))
        from openvino.tools.ovc import convert_model
        print(json.dumps({"held": held, "finders": finders, "devices": "CPU" in core.available_devices,
                          "model": type(model).__name__, "now_real": ov.convert_model is convert_model,
                          "same": openvino() is ov}))
    """)
    assert out["held"] is False
    assert "_HoldBack" not in out["finders"]
    assert out["devices"] and out["model"] == "Model"
    assert out["now_real"] and out["same"]


def test_an_openvino_imported_before_is_left_alone():
    out = run_fresh("""
        import json, sys
        import openvino
        from mvdesc._openvino import openvino as get
        print(json.dumps({"same": get() is openvino, "module": openvino.convert_model.__module__}))
    """)
    assert out["same"] and out["module"].startswith("openvino.tools.ovc")


def test_describe_process_does_not_import_the_converter(tiny_checkpoint, tmp_path):
    """A describe on the torch-free path, after the first run exported the checkpoint."""
    import numpy as np

    np.save(tmp_path / "c.npy", np.random.default_rng(0).random((3000, 3)))
    code = f"""
        import json, sys
        import numpy as np
        from mvdesc.model_file import read_model_file
        from mvdesc.inference import describe
        describe(np.load({str(tmp_path / "c.npy")!r}), np.arange(20), read_model_file({str(tiny_checkpoint)!r}), progress=False)
        print(json.dumps({{"converter": "openvino.tools.ovc" in sys.modules, "torch": "torch" in sys.modules}}))
    """
    run_fresh(code)  # the first run of a checkpoint exports it (torch and the converter, once)
    assert run_fresh(code) == {"converter": False, "torch": False}
