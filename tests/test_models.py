"""saltorch.saliency.models: the learned saliency map, its training script and its round trip through the config."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from saltorch.config import load_config
from saltorch.saliency.fusion import StaticSaliency, fuse_maps
from saltorch.saliency.models import TinySaliencyNet, saliency_loss

from saltorch.evaluation.experiment import ECSSD

from helpers import REPO, load_script


def test_tiny_net_maps_any_frame_size_into_zero_one():
    torch.manual_seed(0)
    net = TinySaliencyNet()
    for height, width in ((37, 50), (64, 64), (9, 13)):
        out = net(torch.rand(2, 3, height, width))
        assert out.shape == (2, 1, height, width) and (out > 0).all() and (out < 1).all()
    with pytest.raises(ValueError, match="RGB"):
        net(torch.rand(1, 1, 16, 16))
    with pytest.raises(ValueError, match="width"):
        TinySaliencyNet(width=0)


def test_saliency_loss_by_hand():
    logits = torch.tensor([[[[0.0, 2.0], [-1.0, 0.0]]]])
    masks = torch.tensor([[[[1.0, 0.0], [0.0, 0.0]]]])  # one positive, three negatives: weight 3
    log_sigmoid = torch.nn.functional.logsigmoid
    expected = -(3 * log_sigmoid(torch.tensor(0.0)) + log_sigmoid(torch.tensor(-2.0)) + log_sigmoid(torch.tensor(1.0))
                 + log_sigmoid(torch.tensor(0.0))) / 4
    assert saliency_loss(logits, masks).item() == pytest.approx(expected.item())
    with pytest.raises(ValueError, match="same shape"):
        saliency_loss(logits, masks[..., :1])


def test_round_trip_train_save_load_through_the_config(tmp_path, blob_images, capsys):
    images, masks = blob_images(tmp_path, count=4)
    out = tmp_path / "cnn"
    args = ["--data", str(images.parent), "--test", str(images.parent), "--out", str(out), "--epochs", "1",
            "--side", "32", "--batch-size", "2", "--model", "saltorch.saliency.models:TinySaliencyNet",
            "--validation-fraction", "0.25", "--learned-weight", "0.5", "--quiet"]
    assert load_script("train_saliency_cnn").main(args) == 0
    record = json.loads((out / "record.json").read_text())
    assert record["epochs_done"] == 1 and record["images_validation"] == 1 and record["images_train"] == 3
    assert 0.0 < record["test"]["with_learned"]["learned"]["max_f"] <= 1.0
    assert "fusion.learned.checkpoint=" in capsys.readouterr().out
    checkpoint = out / "best.pt"
    config = load_config(REPO / "configs" / "learned_map.yaml",
                         [f"fusion.learned.checkpoint={checkpoint}", "fusion.learned.weight=0.5"])
    saliency = StaticSaliency.from_config(config)
    assert saliency.names == ["contrast", "center_surround", "distribution", "learned"]
    assert saliency.weights.tolist() == pytest.approx([0.3, 0.45, 0.25, 0.5])
    net = TinySaliencyNet()
    net.load_state_dict(torch.load(checkpoint, weights_only=True))
    frames = torch.rand(2, 3, 40, 56, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        maps, fused = saliency(frames)
        assert maps.shape == (2, 4, 40, 56)
        assert torch.allclose(maps[:, 3:], net(frames), atol=1e-6)  # the trained weights, not fresh ones
        assert not torch.allclose(maps[:, 3:], TinySaliencyNet()(frames), atol=1e-3)
        assert torch.allclose(fused, fuse_maps(maps, torch.tensor([0.3, 0.45, 0.25, 0.5])))
    plain = StaticSaliency.from_config(load_config(None))
    assert plain.names == ["contrast", "center_surround", "distribution"] and plain.learned_map is None


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_tiny_net_on_cuda_matches_cpu():
    net = TinySaliencyNet()
    frames = torch.rand(2, 3, 40, 56)
    with torch.no_grad():
        assert torch.allclose(net.cuda()(frames.cuda()).cpu(), net.cpu()(frames), atol=1e-4)


SHIPPED = REPO / "saltorch" / "checkpoints" / "tiny_saliency_ecssd.pt"


def test_configs_learned_map_runs_out_of_the_box_with_the_shipped_checkpoint():
    config = load_config(REPO / "configs" / "learned_map.yaml")
    assert config.fusion.learned.checkpoint == "saltorch:checkpoints/tiny_saliency_ecssd.pt"
    saliency = StaticSaliency.from_config(config)
    net = TinySaliencyNet()
    net.load_state_dict(torch.load(SHIPPED, weights_only=True))
    frames = torch.rand(1, 3, 36, 48, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        assert torch.equal(saliency.learned_map(frames), net(frames))


@pytest.mark.skipif(not ECSSD.is_dir(), reason="needs ../shared/data/saliency/ECSSD (the shipped net's held-out images)")
def test_shipped_net_scores_its_held_out_images_as_recorded_and_beats_an_untrained_one():
    import cv2

    from saltorch.evaluation.metrics import max_f_measure
    from saltorch.data.saliency import SaliencyPair, read_pair

    record = json.loads(SHIPPED.with_suffix(".json").read_text())
    trained = TinySaliencyNet()
    trained.load_state_dict(torch.load(SHIPPED, weights_only=True))
    torch.manual_seed(record["seed"])
    untrained = TinySaliencyNet()  # the same start, before training
    scores = {"trained": [], "untrained": []}
    for name in record["heldout"]:
        image, mask = read_pair(SaliencyPair(ECSSD / "images" / name, ECSSD / "masks" / f"{Path(name).stem}.png"))
        mask = mask > 127
        small = torch.from_numpy(cv2.resize(image, (record["side"],) * 2, interpolation=cv2.INTER_AREA))
        frames = small.permute(2, 0, 1).float().div(255)[None]
        for key, net in (("trained", trained), ("untrained", untrained)):
            with torch.no_grad():
                full = torch.nn.functional.interpolate(net(frames), size=mask.shape, mode="bilinear",
                                                       align_corners=False)[0, 0].clamp(0, 1)
            scores[key].append(max_f_measure(full, torch.from_numpy(mask)))
    trained_f, untrained_f = (sum(v) / len(v) for v in (scores["trained"], scores["untrained"]))
    assert trained_f == pytest.approx(record["max_f_learned"], abs=1e-3)
    assert trained_f > untrained_f + 0.1, (trained_f, untrained_f)


DUTS_NET = REPO / "saltorch" / "checkpoints" / "saliency_unet_duts.pt"


@pytest.mark.slow
@pytest.mark.skipif(not ECSSD.is_dir(), reason="needs ../shared/data/saliency/ECSSD (the shipped net's test set)")
def test_the_duts_net_ships_and_scores_ecssd_as_its_record_says(tmp_path):
    """Loaded by name with no path, it gives the test figures of its training record (ECSSD, never trained or
    chosen on), above every hand-made map and the CRF, and lifts the fused map it joins."""
    from saltorch.evaluation.saliency import evaluate_folder
    from saltorch.saliency.models import DUTSSaliencyUNet, SaliencyUNet

    record = json.loads(DUTS_NET.with_suffix(".json").read_text())
    shipped = DUTSSaliencyUNet()
    plain = SaliencyUNet()
    plain.load_state_dict(torch.load(DUTS_NET, weights_only=True))
    assert all(torch.equal(a, b) for a, b in zip(shipped.state_dict().values(), plain.state_dict().values()))
    assert DUTS_NET.stat().st_size < 20e6 and record["parameters"] <= 5e6
    config = load_config(None, ["fusion.learned.module=saltorch.saliency.models:DUTSSaliencyUNet"])
    table, _ = evaluate_folder(ECSSD, None, tmp_path, config, maps=["fused"], show_progress=False)
    rows = {row["map"]: row for row in table}
    recorded = record["test"]["with_learned"]
    for name in ("learned", "fused"):
        for key in ("max_f", "s_measure", "mae"):
            assert rows[name][key] == pytest.approx(recorded[name][key], abs=1e-6), (name, key)
    hand_made = record["test"]["hand_made"]
    best_hand_made = max(hand_made[name]["max_f"] for name in hand_made if name != "millis")
    assert rows["learned"]["max_f"] > best_hand_made and rows["fused"]["max_f"] > hand_made["fused"]["max_f"]


def test_learned_saliency_configs_fuse_the_duts_net_and_track_on_it():
    """configs/learned_saliency.yaml: the shipped net is a fourth static map; ablations/learned_alone.yaml: the only
    one (no hand-made map is computed), its fused map the net's map stretched to [0, 1]; the paper's tracker runs
    on it."""
    from saltorch.data import load_clip
    from saltorch.saliency.features.utils import min_max_normalize
    from saltorch.saliency.models import DUTSSaliencyUNet
    from saltorch.tracking.tracker import SalientTracker

    fourth = StaticSaliency.from_config(load_config("learned_saliency"))
    assert fourth.names == ["contrast", "center_surround", "distribution", "learned"]
    assert torch.allclose(fourth.weights, torch.tensor([0.3, 0.45, 0.25, 0.25]))
    config = load_config("ablations/learned_alone", ["tracker.init=groundtruth", "data.synthetic.frames=6"])
    static = StaticSaliency.from_config(config)
    assert static.names == ["learned"] and not static.operators
    frames = torch.rand(2, 3, 48, 64, generator=torch.Generator().manual_seed(0))
    maps, fused = static(frames)
    with torch.no_grad():
        expected = DUTSSaliencyUNet()(frames)
    assert torch.allclose(maps, expected, atol=1e-6) and torch.allclose(fused, min_max_normalize(expected), atol=1e-6)
    clip = load_clip(config.data, config.seed)
    result = SalientTracker(config).run(clip)
    assert result.boxes.shape == (6, 4) and torch.isfinite(result.boxes).all()
