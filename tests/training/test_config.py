"""The training configuration: config files (TOML, JSON, YAML) and overrides, and clear errors."""

from __future__ import annotations

import json

import pytest
from trainingdata import raises_code

from mvdesc.errors import InputError
from mvdesc.training import TrainConfig, load_config


def test_config_file_and_overrides(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('lr = 0.01\nval_scenes = ["x"]\n[model.net]\nfusion = "max"\n[model.render]\nviewpoints = "orbit"\n')
    cfg = load_config(toml, ["model.net.fusion=mean", "epochs=3", "precision=bf16", "val_fraction=0.2"])
    assert (cfg.lr, cfg.epochs, cfg.precision, cfg.val_scenes, cfg.val_fraction) == (0.01, 3, "bf16", ("x",), 0.2)
    assert (cfg.model.net.fusion, cfg.model.render.viewpoints) == ("mean", "orbit")
    js = tmp_path / "c.json"
    js.write_text(json.dumps({"margin": 0.5, "model": {"render": {"num_views": 9, "viewpoints": "clustered"}}}))
    assert load_config(js).model.render.num_views == 9
    yml = tmp_path / "c.yaml"
    yml.write_text("seed: 5\nmodel:\n  net:\n    desc_dim: 16\n")
    assert load_config(yml).model.net.desc_dim == 16
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    for bad, code in ((["nope=1"], "bad_config"), (["lr=fast"], "bad_config"), (["epochs"], "bad_override"),
                      (["model.net.fusion=sum"], "bad_config"), (["progress=1"], "bad_config"),
                      (["device=tpu"], "bad_config")):
        with pytest.raises(InputError) as err:
            load_config(None, bad)
        assert err.value.code == code, bad
    with raises_code("config_not_found"):
        load_config(tmp_path / "missing.toml")
