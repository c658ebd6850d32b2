"""The inference-only computation paths give what the training paths give.

A live step runs the decoders' input Linear and first transposed conv as one Linear, their last
layer as a sub-pixel convolution and the classifiers with their BatchNorms folded (leapt.nets.subpixel_transpose, study.instrument.classifiers); these
tests hold them to the plain modules, including after the weights change.
"""

import numpy as np
import pytest
import torch
from torch import nn

from leapt.nets import ConvDecoder, linear_then_transpose, subpixel_transpose, subpixel_weight
from study.instrument.classifiers import Classifier, SmallCNN, folded_features, to_input


@pytest.mark.parametrize(("cin", "cout", "size"), [(16, 3, 8), (7, 5, 3), (32, 16, 4)])
def test_subpixel_transpose_is_the_transposed_convolution(cin, cout, size):
    torch.manual_seed(cin)
    layer = nn.ConvTranspose2d(cin, cout, 4, 2, 1)
    x = torch.randn(3, cin, size, size)
    with torch.no_grad():
        want = layer(x)
        got = subpixel_transpose(x, layer, {})
    assert got.shape == want.shape == (3, cout, 2 * size, 2 * size)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)


def test_linear_then_transpose_is_the_two_layers_folded():
    torch.manual_seed(3)
    linear, layer = nn.Linear(10, 6 * 16), nn.ConvTranspose2d(6, 4, 4, 2, 1)
    z, cache = torch.randn(7, 10), {}
    with torch.no_grad():
        want = layer(linear(z).reshape(-1, 6, 4, 4))
        got = linear_then_transpose(z, linear, layer, 6, cache)
        assert got.is_contiguous(memory_format=torch.channels_last)
        torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
        linear.bias.add_(0.5)  # in place: the fold must be rebuilt
        torch.testing.assert_close(linear_then_transpose(z, linear, layer, 6, cache),
                                   layer(linear(z).reshape(-1, 6, 4, 4)), atol=1e-5, rtol=1e-5)
        # a fold first built under bf16 autocast still holds the fp32 weight
        fresh = {}
        with torch.autocast("cpu", dtype=torch.bfloat16):
            linear_then_transpose(z, linear, layer, 6, fresh)
        assert fresh["fold"][1].dtype == torch.float32
        torch.testing.assert_close(linear_then_transpose(z, linear, layer, 6, fresh),
                                   layer(linear(z).reshape(-1, 6, 4, 4)), atol=1e-5, rtol=1e-5)


def test_subpixel_weight_puts_every_tap_once():
    # each of the 16 taps of every (in, out) pair lands in exactly one parity's 3x3 window
    w = torch.arange(2 * 3 * 16, dtype=torch.float32).reshape(2, 3, 4, 4) + 1
    k = subpixel_weight(w)
    assert k.shape == (12, 2, 3, 3)
    assert sorted(k[k != 0].tolist()) == sorted(w.flatten().tolist())


def test_subpixel_cache_follows_changed_weights():
    torch.manual_seed(0)
    layer = nn.ConvTranspose2d(8, 3, 4, 2, 1)
    x, cache = torch.randn(2, 8, 4, 4), {}
    with torch.no_grad():
        subpixel_transpose(x, layer, cache)
        layer.weight.mul_(-2.0)  # in place, as an optimizer step or load_state_dict does
        layer.bias.add_(1.0)
        torch.testing.assert_close(subpixel_transpose(x, layer, cache), layer(x), atol=1e-5, rtol=1e-5)
        other = nn.ConvTranspose2d(8, 3, 4, 2, 1)
        layer.load_state_dict(other.state_dict())
        torch.testing.assert_close(subpixel_transpose(x, layer, cache), other(x), atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("size", [8, 16, 32, 64])
def test_decoder_inference_matches_training_forward(size):
    torch.manual_seed(size)
    dec = ConvDecoder(12, (size, size, 3), (8, 16, 32, 32))
    z = torch.randn(5, 12)
    train_out = dec(z)
    assert train_out.requires_grad
    with torch.no_grad():
        got = dec(z)
        torch.testing.assert_close(got, train_out.detach(), atol=1e-5, rtol=1e-5)
        # new weights (a checkpoint loaded into the same module) are not served from the cache
        other = ConvDecoder(12, (size, size, 3), (8, 16, 32, 32))
        dec.load_state_dict(other.state_dict())
        torch.testing.assert_close(dec(z), other.convs(other.inp(z).reshape(-1, other.c0, 4, 4)),
                                   atol=1e-5, rtol=1e-5)


def _classifier(seed: int) -> Classifier:
    """A SmallCNN fitted briefly to tell the images' base colours apart (trained BatchNorm
    statistics, labels that differ between images)."""
    torch.manual_seed(seed)
    model = SmallCNN(5)
    images, labels = _images(seed + 100, 40)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    x, y = to_input(images), torch.as_tensor(labels)
    for _ in range(25):
        opt.zero_grad()
        nn.functional.cross_entropy(model(x), y).backward()
        opt.step()
    for m in model.modules():  # settle the running statistics on the final weights
        if isinstance(m, nn.BatchNorm2d):
            m.reset_running_stats()
            m.momentum = None
    with torch.no_grad():
        model(x)
    return Classifier("fetch_tool", "world", list("abcde"), model.eval(), 1.0, 0, 0, seed)


def _images(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Noise around a base colour per image, and the base's red level in five bins as the label."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (n, 1, 1, 3))
    images = np.clip(base + rng.integers(-40, 40, (n, 64, 64, 3)), 0, 255).astype(np.uint8)
    return images, np.minimum(base[:, 0, 0, 0] // 52, 4)


def _plain_labels(clf: Classifier, images: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return clf.model.eval()(to_input(images)).argmax(1).numpy()


def test_folded_classifier_gives_the_plain_logits_and_labels():
    clf = _classifier(0)
    x = to_input(_images(0, 24)[0])
    with torch.no_grad():
        want = clf.model(x)
        got = clf.model.head(folded_features(clf.model)(x))
    torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-4)
    assert len({int(v) for v in want.argmax(1)}) > 1  # the check is not one constant label


def test_classifier_predict_follows_training_and_repeated_batches(monkeypatch):
    clf = _classifier(2)
    images = _images(1, 16)[0]
    assert len(set(_plain_labels(clf, images))) > 1
    np.testing.assert_array_equal(clf.predict(images), _plain_labels(clf, images))
    # a training step changes weights and statistics in place: predict must not keep the old fold
    clf.model.train()
    with torch.no_grad():
        clf.model(to_input(images))
        clf.model.features[0].weight.mul_(-1.0)
    np.testing.assert_array_equal(clf.predict(images), _plain_labels(clf, images))
    # one image repeated (a deterministic model's samples: stride 0) is classified once, the same
    one = torch.as_tensor(images[3:4]).expand(10, 64, 64, 3)
    assert one.stride(0) == 0
    batches, features = [], clf._inference_features
    monkeypatch.setattr(clf, "_inference_features", lambda: lambda x: (batches.append(len(x)), features()(x))[1])
    np.testing.assert_array_equal(clf.predict(one), np.repeat(_plain_labels(clf, images[3:4]), 10))
    np.testing.assert_array_equal(clf.predict(np.asarray(one)), clf.predict(np.ascontiguousarray(one)))
    assert batches == [1, 1, 10]  # the stride-0 batches ran one image; the contiguous copy all ten


def _live_outputs(live, ds) -> list[dict]:
    """Every output of an episode's live steps: particles, y-hat, human views, human beliefs."""
    out = []
    for t in range(ds.T):
        step = {k: v[0, t] for k, v in ds.arrays.items()}
        out += [live.observe(step), live.sample_world(), live.predict_human_view(step["human_pose"]),
                live.predict_human_belief()]
    return out


def _fp32_models(method: str):
    """A small model and d_chi with fp32 weights that bf16 does not hold exactly, and their data."""
    from synthetic import make_dataset

    from leapt.models import ModelConfig, build_model
    from leapt.perspective import PerspectiveModel

    torch.set_num_threads(1)
    ds = make_dataset(episodes=1, T=3, size=32, seed=1)
    cfg = ModelConfig(channels=(8, 8, 16, 16), embed=32, hidden=32, s_dim=6, h_classes=8, heads=2, layers=1, max_len=8)
    torch.manual_seed(0)
    model, pt = build_model(method, ds.specs, cfg), PerspectiveModel(ds.specs, cfg)
    assert any(not torch.equal(p, p.bfloat16().float()) for p in model.parameters())
    return model, pt, ds


def _assert_same(got: list[dict], want: list[dict]) -> None:
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("method", ["leapt_transformer", "leapt_gru", "baseline_s"])
def test_bf16_weight_copies_give_the_autocast_bits(method, monkeypatch):
    # a copy whose weights are rounded up front must compute what autocast computes when it
    # rounds them at every call, the decoders' folds included
    import leapt.live
    from leapt.live import LiveBelief

    model, pt, ds = _fp32_models(method)
    copied = LiveBelief(model, pt, n=4, seed=2, bf16=True)
    assert copied.model is not model and copied.model.y_dec["world_image"].convs[-1].weight.dtype == torch.bfloat16
    assert all(p.dtype == torch.float32 for p in (*model.parameters(), *pt.parameters()))  # the originals untouched
    got = _live_outputs(copied, ds)
    monkeypatch.setattr(leapt.live, "with_bf16_weights", lambda module: module)
    _assert_same(got, _live_outputs(LiveBelief(model, pt, n=4, seed=2, bf16=True), ds))


def test_a_deterministic_model_runs_its_one_latent_in_fp32():
    from leapt.live import LiveBelief

    model, pt, ds = _fp32_models("baseline_d")
    live = LiveBelief(model, pt, n=4, seed=2, bf16=True)
    assert not live.bf16 and live.model is model
    _assert_same(_live_outputs(live, ds), _live_outputs(LiveBelief(model, pt, n=4, seed=2, bf16=False), ds))
