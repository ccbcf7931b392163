"""The schedule: the published learning-rate decay and renderer steps, the schedulers that follow
it from any start, the seeded generators of the data streams and the weighted pair order."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from trainingdata import raises_code, tiny

from mvdesc.network import MVDescModel
from mvdesc.training import TrainConfig, load_config
from mvdesc.training.schedule import advance, epoch_order, lr_at, make_schedulers, pair_weights, renderer_due, step_rng
from mvdesc.training.setup import make_optimizers


def test_config_defaults_are_the_published_schedule():
    c = TrainConfig()
    assert (c.lr, c.renderer_lr, c.renderer_every, c.renderer_clip) == (1e-3, 1e-3, 10, 1e-3)
    assert (c.lr_decay, c.lr_decay_epochs, c.epochs, c.point_pairs, c.min_overlap) == (0.1, 4, 16, 24, 0.3)
    assert [lr_at(s, 1e-3, 100) for s in (0, 399, 400, 800, 1599)] == pytest.approx([1e-3, 1e-3, 1e-4, 1e-5, 1e-6])
    assert [renderer_due(s, 10) for s in (0, 8, 9, 19)] == [False, False, True, True]



def test_schedulers_give_lr_at_of_every_step_from_any_start():
    """LambdaLR on lr_at, positioned from the step (fresh or resumed), equals lr_at to the bit."""
    cfg = replace(TrainConfig(), lr=1e-3, renderer_lr=3e-2, lr_decay=0.1, lr_decay_epochs=2)
    spe = 3
    for start in (0, 4, 7):
        model = MVDescModel(cfg.model)
        opts = make_optimizers(model, cfg)
        scheds = make_schedulers(opts, cfg, spe, start)
        for step in range(start, start + 8):
            assert opts["net"].param_groups[0]["lr"] == lr_at(step, cfg.lr, spe, cfg.lr_decay, cfg.lr_decay_epochs)
            assert opts["renderer"].param_groups[0]["lr"] == lr_at(step, cfg.renderer_lr, spe, cfg.lr_decay,
                                                                     cfg.lr_decay_epochs)
            advance(scheds)


def test_data_stream_zero_keeps_the_old_draws_and_another_draws_new_batches():
    """Stream 0 is the generator key runs always used (their recipes replay unchanged); another
    stream gives a continuation run other pair orders and step draws at the same step numbers."""
    assert np.array_equal(epoch_order(50, 3, 0), np.random.default_rng([0, 1, 3]).permutation(50))
    assert np.array_equal(step_rng(0, 7, 0).random(4), np.random.default_rng([0, 2, 7, 0]).random(4))
    assert np.array_equal(epoch_order(50, 3, 0, stream=0), epoch_order(50, 3, 0))
    assert not np.array_equal(epoch_order(50, 3, 0, stream=1), epoch_order(50, 3, 0))
    assert not np.array_equal(step_rng(0, 7, 0, stream=1).random(4), step_rng(0, 7, 0).random(4))
    assert np.array_equal(step_rng(0, 7, 0, stream=1).random(4), step_rng(0, 7, 0, stream=1).random(4))
    assert load_config(None, ["data_stream=2"]).data_stream == 2


def test_weighted_epoch_order_favours_low_overlap_pairs():
    """A weighted order is a permutation, seeded, and its first steps visit a pair of weight w
    about w times as often; weight 1 everywhere keeps the plain permutation (recipes replay)."""
    overlaps = np.r_[np.full(20, 0.15), np.full(80, 0.6)]
    assert pair_weights(overlaps, 0.3, 1.0) is None
    weights = pair_weights(overlaps, 0.3, 4.0)
    assert np.array_equal(weights, np.r_[np.full(20, 4.0), np.ones(80)])
    order = epoch_order(100, 2, 0, weights=weights)
    assert sorted(order.tolist()) == list(range(100))
    assert np.array_equal(order, epoch_order(100, 2, 0, weights=weights))
    assert not np.array_equal(order, epoch_order(100, 3, 0, weights=weights))
    # share of the low-overlap pairs among an epoch's first 10 steps over many epochs: 20 x 4 / (20 x 4 + 80) = 0.5
    # for a with-replacement draw, a little less without replacement; 0.2 unweighted
    first = np.concatenate([epoch_order(100, e, 0, weights=weights)[:10] for e in range(400)])
    plain = np.concatenate([epoch_order(100, e, 0)[:10] for e in range(400)])
    assert 0.42 < np.mean(first < 20) < 0.52 and 0.17 < np.mean(plain < 20) < 0.23
    for bad in (np.ones(99), np.r_[np.zeros(1), np.ones(99)]):
        with pytest.raises(ValueError):
            epoch_order(100, 0, 0, weights=bad)
    with raises_code("bad_config"):
        tiny(low_overlap_weight=0)
    with raises_code("bad_config"):
        tiny(low_overlap=0)
