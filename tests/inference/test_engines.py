"""Network engines and the shared-model rule: describe() never modifies the model it is given."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
import torch
from test_inference import cloud, model  # noqa: F401  (the same module-scoped fixtures)

from mvdesc import engines
from mvdesc.checkpoint import load_checkpoint
from mvdesc.errors import InputError
from mvdesc.inference import DescribeStats, describe

needs_openvino = pytest.mark.skipif(not engines.openvino_available(), reason="openvino is not installed")


@pytest.fixture()
def fresh_model(tiny_checkpoint):
    return load_checkpoint(tiny_checkpoint)  # for the tests that change the model


KP = np.array([0, 50, 400, 1200, 2500, 3000, 10])


def _snapshot(net):
    return {k: (v.detach().clone(), v.device, v.requires_grad) for k, v in net.state_dict(keep_vars=True).items()}


@pytest.mark.parametrize("engine", ["torch", pytest.param("openvino", marks=needs_openvino)])
def test_describe_leaves_the_model_untouched(fresh_model, cloud, engine):
    model = fresh_model
    net = model.model
    net.train()  # a model in training mode stays in training mode
    before = _snapshot(net)
    describe(cloud, KP, model, engine=engine)
    assert net.training and all(m.training for m in net.modules())
    after = _snapshot(net)
    assert before.keys() == after.keys()
    for k, (value, device, grad) in before.items():
        assert torch.equal(value, after[k][0]) and device == after[k][1] and grad == after[k][2], k
    net.eval()
    describe(cloud, KP, model, engine=engine, exact=engine == "torch")
    assert not net.training and not any(m.training for m in net.modules())


def _in_threads(work, n: int) -> list:
    """``work()`` on ``n`` threads started together: their results (the first error raised)."""
    results, errors, start = [None] * n, [], threading.Barrier(n)

    def run(i):
        try:
            start.wait()
            results[i] = work()
        except Exception as exc:  # pragma: no cover - raised below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return results


def test_concurrent_describes_agree(model, cloud):
    """The service's worker threads share one model: results from threads equal a serial run."""
    ref = describe(cloud, KP, model, batch_size=3)
    for res in _in_threads(lambda: describe(cloud, KP, model, batch_size=3), 4):
        np.testing.assert_array_equal(res, ref)


def test_mode_dependent_layers_run_in_eval_on_a_copy(fresh_model, cloud):
    """A model whose training mode changes its output (dropout) is copied in eval mode."""
    model = fresh_model
    net = model.model
    ref = describe(cloud, KP, model, engine="torch")
    net.embed.append(torch.nn.Dropout(0.9))  # identity in eval mode, random in training mode
    net.train()
    out = describe(cloud, KP, model, engine="torch")
    assert net.training
    np.testing.assert_allclose(out, ref, atol=1e-6)


def test_engine_resolution_and_fallback(monkeypatch):
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert engines.resolve_engine("auto", "auto", cuda) == ("torch", "fp32")
    assert engines.resolve_engine("torch", "bf16", cpu) == ("torch", "bf16")
    monkeypatch.setattr(engines.selection, "openvino_available", lambda: False)
    assert engines.resolve_engine("auto", "auto", cpu) == ("torch", "fp32")  # not installed: torch
    with pytest.raises(InputError) as err:
        engines.resolve_engine("openvino", "auto", cpu)
    assert err.value.code == "engine_unavailable"
    for bad in (("tensorrt", "auto"), ("auto", "int4")):
        with pytest.raises(InputError) as err:
            engines.resolve_engine(*bad, cpu)
        assert err.value.code == "bad_parameter"


@pytest.mark.parametrize("native", [False, True])
def test_auto_precision_is_bf16_on_openvino_for_measured_networks_where_the_cpu_has_it(monkeypatch, native):
    """``precision="auto"``: bf16 on OpenVINO for a network listed in ``BF16_NETWORKS`` (none
    today; a listed digest stands in) where the CPU reports bf16 arithmetic (AMX or AVX-512
    bf16); fp32 where it would be emulated, for any other network, on torch and on CUDA; an
    explicit precision is kept."""
    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    feats = {**engines.cpu_features(), "native_bf16": native}
    monkeypatch.setattr(engines.selection, "cpu_features", lambda: feats)
    monkeypatch.setattr(engines.selection, "openvino_available", lambda: True)
    default = "1" * 64
    monkeypatch.setattr(engines.selection, "BF16_NETWORKS", frozenset({default}))
    assert engines.resolve_engine("auto", "auto", cpu, default) == ("openvino", "bf16" if native else "fp32")
    assert engines.resolve_engine("openvino", "auto", cpu, default) == ("openvino", "bf16" if native else "fp32")
    for other in (None, "0" * 64):
        assert engines.resolve_engine("auto", "auto", cpu, other) == ("openvino", "fp32")
    assert engines.resolve_engine("openvino", "fp32", cpu, default) == ("openvino", "fp32")
    assert engines.resolve_engine("torch", "auto", cpu, default) == ("torch", "fp32")
    assert engines.resolve_engine("auto", "auto", cuda, default) == ("torch", "fp32")


@needs_openvino
def test_auto_engine_is_openvino_on_cpu(model, cloud):
    st = DescribeStats()
    describe(cloud, KP[:2], model, stats=st)
    assert st.extra["engine"] == "openvino" and st.extra["precision"] == "fp32"  # a network bf16 was not measured on
    st = DescribeStats()
    describe(cloud, KP[:2], model, stats=st, exact=True)
    assert st.extra == {"engine": "torch", "precision": "fp32", "exact": True, "voxel_size": 0.0, "drawn_points": len(cloud),
                        "torch_free": False, "renderer": "torch"}
    with pytest.raises(InputError):
        describe(cloud, KP[:2], model, exact=True, engine="openvino")


@needs_openvino
def test_openvino_matches_torch(model):
    """The exported graph (rotations as flips/transposes) computes the torch network."""
    net = model.model
    g = torch.Generator().manual_seed(0)
    images = torch.rand(5, net.cfg.render.num_views, 64, 64, generator=g) * 2.0
    images[images < 0.6] = 0.0
    ref = engines.network_engine(net, "torch", "fp32")(images)
    fp32 = engines.network_engine(net, "openvino", "fp32")(images)
    assert (ref * fp32).sum(1).min() > 0.9999
    bf16 = engines.network_engine(net, "openvino", "bf16")(images)
    assert (ref * bf16).sum(1).min() > 0.98
    np.testing.assert_allclose(torch.linalg.norm(bf16, dim=1), 1.0, atol=1e-5)


@needs_openvino
def test_engine_cache_per_model_and_refresh_on_new_weights(fresh_model):
    net = fresh_model.model
    a = engines.network_engine(net, "openvino", "fp32")
    assert engines.network_engine(net, "openvino", "fp32") is a  # compiled once per model
    images = torch.rand(2, net.cfg.render.num_views, 64, 64)
    before = a(images)
    with torch.no_grad():
        net.embed[0].bias.add_(1.0)  # in-place change, as an optimiser step does
    b = engines.network_engine(net, "openvino", "fp32")
    assert b is not a
    ref = engines.network_engine(net, "torch", "fp32")(images)
    assert (b(images) * ref).sum(1).min() > 0.9999
    assert not torch.allclose(before, b(images), atol=1e-3)


@needs_openvino
def test_the_disk_cached_network_is_the_converted_one_and_bad_entries_are_rebuilt(fresh_model, tmp_path, monkeypatch):
    monkeypatch.setenv("MVDESC_CACHE_DIR", str(tmp_path))
    net = fresh_model.model
    cfg = net.cfg.render
    images = torch.rand(3, cfg.num_views, cfg.image_size, cfg.image_size) * 2.0
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("")  # a cache "folder" that cannot be created (chmod does not stop root)
    uncached = engines.OpenVINOEngine(engines.openvino_model(net, cfg.image_size, cfg.num_views, folder=blocked),
                                      "fp32")(images)  # converted, through a private temporary copy
    reference = engines.network_engine(net, "torch", "fp32")(images)
    assert (reference * uncached).sum(1).min() > 0.9999
    first = engines.openvino_model(net, cfg.image_size, cfg.num_views)  # converts and writes the entry
    (entry,) = (tmp_path / "openvino").iterdir()
    assert json.loads((entry / "key.json").read_text())["network_sha256"] == engines.cache.network_sha256(net)
    calls = []
    monkeypatch.setattr(engines.openvino_engine, "convert", lambda *a: calls.append(a) or pytest.fail("converted again"))
    second = engines.openvino_model(net, cfg.image_size, cfg.num_views)  # read back, not converted
    for m in (first, second):
        assert torch.equal(engines.OpenVINOEngine(m, "fp32")(images), uncached)  # bit-identical descriptors
    monkeypatch.undo()
    monkeypatch.setenv("MVDESC_CACHE_DIR", str(tmp_path))
    (entry / "network.bin").write_bytes(b"not a network")  # corrupt
    assert torch.equal(engines.OpenVINOEngine(engines.openvino_model(net, cfg.image_size, cfg.num_views), "fp32")(images),
                       uncached)
    key = json.loads((entry / "key.json").read_text())
    (entry / "key.json").write_text(json.dumps({**key, "network_sha256": "0" * 64}))  # foreign
    engines.openvino_model(net, cfg.image_size, cfg.num_views)
    assert json.loads((entry / "key.json").read_text()) == key  # rebuilt with the right key


def test_cpu_features_are_booleans_and_native_bf16_and_int8_follow_them():
    feats = engines.cpu_features()
    assert set(feats) == {"amx_bf16", "amx_int8", "avx2", "avx512_bf16", "avx512f", "avx512_vnni", "avx_vnni", "native_bf16",
                          "native_int8", "fast_int8"}
    assert all(isinstance(v, bool) for v in feats.values())
    assert feats["native_bf16"] == (feats["amx_bf16"] or feats["avx512_bf16"])
    assert feats["native_int8"] == (feats["avx512_vnni"] or feats["avx_vnni"] or feats["amx_int8"])
    assert feats["fast_int8"] == (feats["native_int8"] or feats["avx2"])


@needs_openvino
@pytest.mark.parametrize("native", [False, True])
def test_openvino_bf16_warns_where_the_cpu_emulates_it(fresh_model, monkeypatch, native):
    import warnings

    monkeypatch.setattr(engines.openvino_engine, "openvino_native_bf16", lambda core: native)
    net = fresh_model.model
    if native:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            engines.network_engine(net, "openvino", "bf16")
    else:
        with pytest.warns(RuntimeWarning, match="no bf16 arithmetic in hardware"):
            engines.network_engine(net, "openvino", "bf16")
    with warnings.catch_warnings():  # fp32 never warns
        warnings.simplefilter("error", RuntimeWarning)
        engines.network_engine(net, "openvino", "fp32")


@needs_openvino
def test_bf16_keeps_the_bundled_default_descriptors_and_every_model_kind_its_bits(cloud):
    """``auto`` never runs the bundled default in bf16 (it is not in ``BF16_NETWORKS``; int8 where the
    CPU's int8 kernels beat fp32, fp32 elsewhere: tests/inference/test_int8.py); its opt-in bf16
    path, held to fp32: cosine at least 0.995 for every keypoint and 0.9995 at the median; the same
    bits run to run and from a checkpoint read without torch (a ModelFile) as from the torch model."""
    import warnings

    from mvdesc.checkpoint import load_model
    from mvdesc.model_file import read_model_file, resolve_checkpoint

    kp = np.random.default_rng(1).choice(len(cloud), 16, replace=False)
    loaded = load_model(None)
    mf = read_model_file(resolve_checkpoint(None))
    for m in (loaded, mf):
        st = DescribeStats()
        describe(cloud, kp[:2], m, stats=st)
        assert st.extra["precision"] == ("int8" if engines.cpu_features()["fast_int8"] else "fp32"), st.extra
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # emulated bf16 on CPUs without it: slower, same test
        fp32 = describe(cloud, kp, loaded, precision="fp32")
        bf16 = describe(cloud, kp, loaded, precision="bf16")
        again = describe(cloud, kp, mf, precision="bf16")
    cos = (fp32 * bf16).sum(1)
    assert cos.min() >= 0.995 and np.median(cos) >= 0.9995, (cos.min(), np.median(cos))
    np.testing.assert_array_equal(again, bf16)
    assert not np.array_equal(fp32, bf16)


@needs_openvino
def test_openvino_engine_takes_the_worker_threads_and_keeps_its_bits(model, monkeypatch):
    """An engine built under ``OMP_NUM_THREADS`` (what a pool worker sets) uses that many inference
    threads, is a separate engine from the unpinned one, and gives the same bits."""
    net = model.model
    g = torch.Generator().manual_seed(3)
    images = torch.rand(4, net.cfg.render.num_views, net.cfg.render.image_size, net.cfg.render.image_size, generator=g)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    free = engines.network_engine(net, "openvino", "fp32")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    one = engines.network_engine(net, "openvino", "fp32")
    assert one is not free and one.threads == 1 and free.threads is None
    assert one.compiled.get_property("INFERENCE_NUM_THREADS") == 1
    np.testing.assert_array_equal(one(images).numpy(), free(images).numpy())


@needs_openvino
def test_openvino_engine_keeps_its_requests_and_serves_threads_alike(model):
    """Infer requests are kept and reused (batches of other sizes among them), each call's output
    is its own array, and calls from several threads at once give the serial bits."""
    net = model.model
    g = torch.Generator().manual_seed(5)
    cfg = net.cfg.render
    images = torch.rand(12, cfg.num_views, cfg.image_size, cfg.image_size, generator=g).numpy()
    eng = engines.OpenVINOEngine(engines.openvino_model(net, cfg.image_size, cfg.num_views), "fp32")
    first = eng.embed(images[:5])
    serial = [eng.embed(images[a:a + 3]) for a in range(0, 12, 3)]
    assert len(eng._idle) == 1  # one request served every call
    np.testing.assert_array_equal(eng.embed(images[:5]), first)  # after batches of another size
    assert first is not eng.embed(images[:5]) and first.flags.owndata
    out = _in_threads(lambda: [eng.embed(images[a:a + 3]) for a in range(0, 12, 3)], 8)
    assert all(np.array_equal(a, b) for res in out for a, b in zip(res, serial, strict=True))
    assert 1 <= len(eng._idle) <= 8
