"""experiments/train_saliency_cnn.py and the network it trains: SaliencyUNet, the hybrid loss, the augmentation,
resuming after an interruption, bad input."""

import csv
import json

import pytest
import torch

from helpers import load_script
from saltorch.saliency.models import SaliencyUNet, hybrid_saliency_loss

SCRIPT = load_script("train_saliency_cnn")


class SmallUNet(SaliencyUNet):
    """A three-stage SaliencyUNet at the frames' own size, small enough for a test's training run."""

    def __init__(self) -> None:
        super().__init__((4, 8, 16), working_side=None)


MODEL = f"{__name__}:SmallUNet"


def blob_root(tmp_path, blob_images, count=8):
    images, _ = blob_images(tmp_path / "data", count)
    return images.parent


def arguments(root, out, *extra):
    return ["--data", str(root), "--test", str(root), "--out", str(out), "--model", MODEL, "--side", "32",
            "--batch-size", "4", "--lr", "0.01", "--validation-fraction", "0.25", "--quiet", *extra]


def weights(path):
    state = torch.load(path, weights_only=False)
    return state["model"] if "model" in state else state


def test_unet_maps_any_frame_size_and_resizes_to_its_working_side():
    torch.manual_seed(0)
    net = SaliencyUNet().eval()
    with torch.no_grad():
        for height, width in ((45, 60), (160, 160), (240, 320)):
            out = net(torch.rand(2, 3, height, width))
            assert out.shape == (2, 1, height, width) and (out > 0).all() and (out < 1).all()
        sides = net.side_logits(torch.rand(1, 3, 50, 70))
    assert [tuple(s.shape) for s in sides] == [(1, 1, 50, 70)] * 4
    with pytest.raises(ValueError, match="RGB"):
        net(torch.rand(1, 1, 32, 32))
    with pytest.raises(ValueError, match="widths"):
        SaliencyUNet((8,))
    with pytest.raises(ValueError, match="working_side"):
        SaliencyUNet((4, 8, 16), working_side=4)


def test_hybrid_loss_by_hand_and_its_gradient():
    masks = torch.zeros(1, 1, 16, 16)
    masks[..., 4:12, 4:12] = 1
    perfect = (masks * 2 - 1) * 30  # sigmoid ~ the mask itself
    assert hybrid_saliency_loss(perfect, masks).item() < 1e-3
    wrong = -perfect
    assert hybrid_saliency_loss(wrong, masks).item() > 3  # BCE ~30, 1 - IoU ~1, 1 - SSIM > 0
    logits = torch.randn(2, 1, 16, 16, generator=torch.Generator().manual_seed(0))
    single = hybrid_saliency_loss(logits, masks.expand(2, -1, -1, -1))
    both = hybrid_saliency_loss([logits, logits], masks.expand(2, -1, -1, -1))
    assert both.item() == pytest.approx(2 * single.item())
    # its BCE part is torch's: with the structure and overlap terms equal, the difference is BCE's
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, masks.expand(2, -1, -1, -1))
    assert single.item() > bce.item()
    small = torch.randn(1, 1, 12, 12, dtype=torch.float64, requires_grad=True)
    target = (torch.rand(1, 1, 12, 12, dtype=torch.float64) > 0.5).double()
    assert torch.autograd.gradcheck(lambda x: hybrid_saliency_loss(x, target), (small,))
    with pytest.raises(ValueError, match="same shape"):
        hybrid_saliency_loss(logits, masks)
    with pytest.raises(ValueError, match="non-empty"):
        hybrid_saliency_loss([], masks)


def test_augmentation_moves_the_mask_with_the_image():
    masks = torch.zeros(6, 1, 48, 48)
    masks[:, :, 10:30, 14:40] = 1
    images = masks.expand(-1, 3, -1, -1).clone()  # grey: the saturation jitter leaves it alone
    warped_images, warped_masks = SCRIPT.augment(images, masks, torch.Generator().manual_seed(3))
    assert warped_images.shape == images.shape and warped_masks.shape == masks.shape
    disagree = ((warped_images[:, 0] > 0.5) != (warped_masks[:, 0] > 0.5)).float().mean()
    assert disagree < 0.02  # only at the bilinear edges
    assert not torch.equal(warped_masks, masks)  # the geometry did change
    again = SCRIPT.augment(images, masks, torch.Generator().manual_seed(3))
    assert torch.equal(again[0], warped_images) and torch.equal(again[1], warped_masks)  # seeded


def test_training_lowers_the_loss_and_writes_its_record(tmp_path, blob_images):
    root = blob_root(tmp_path, blob_images)
    out = tmp_path / "run"
    assert SCRIPT.main(arguments(root, out, "--epochs", "20")) == 0
    with open(out / "train_log.csv") as handle:
        log = list(csv.DictReader(handle))
    assert [int(row["epoch"]) for row in log] == list(range(1, 21))
    assert float(log[-1]["loss"]) < 0.8 * float(log[0]["loss"])
    record = json.loads((out / "record.json").read_text())
    assert record["epochs_done"] == 20 and record["images_train"] == 6 and record["images_validation"] == 2
    assert record["validation_best_max_f"] == pytest.approx(max(float(row["validation_max_f"]) for row in log), abs=1e-4)
    learned = record["test"]["with_learned"]
    assert {"fused", "crf", "learned"} <= set(learned) and "learned" not in record["test"]["hand_made"]
    assert 0 < learned["learned"]["max_f"] <= 1 and learned["learned"]["s_measure"] > 0
    net = SmallUNet()
    net.load_state_dict(torch.load(out / "best.pt", weights_only=True))  # the checkpoint fusion.learned takes


def test_an_interrupted_run_resumes_to_the_weights_of_an_uninterrupted_one(tmp_path, blob_images, monkeypatch):
    root = blob_root(tmp_path, blob_images)
    assert SCRIPT.main(arguments(root, tmp_path / "whole", "--epochs", "2")) == 0
    calls = {"count": 0}
    real_loss = SCRIPT.hybrid_saliency_loss

    def interrupted(*args, **kwargs):
        calls["count"] += 1
        if calls["count"] == 3:  # in the second epoch (two batches an epoch)
            raise KeyboardInterrupt
        return real_loss(*args, **kwargs)

    monkeypatch.setattr(SCRIPT, "hybrid_saliency_loss", interrupted)
    out = tmp_path / "split"
    assert SCRIPT.main(arguments(root, out, "--epochs", "2")) == 130
    state = torch.load(out / "last.pt", weights_only=False)["state"]
    assert (state["epoch"], state["batch"], state["steps"]) == (1, 0, 2)
    monkeypatch.setattr(SCRIPT, "hybrid_saliency_loss", real_loss)
    assert SCRIPT.main(arguments(root, out, "--epochs", "2")) == 0
    for name in ("last.pt", "best.pt"):
        whole, resumed = weights(tmp_path / "whole" / name), weights(out / name)
        assert all(torch.equal(whole[key], resumed[key]) for key in whole), name


def test_bad_input_is_one_line(tmp_path, blob_images, capsys):
    root = blob_root(tmp_path, blob_images)
    assert SCRIPT.main(arguments(tmp_path / "nowhere", tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("saltorch: error: --data") and "not a folder" in err
    out = tmp_path / "run"
    assert SCRIPT.main(arguments(root, out, "--epochs", "1")) == 0
    capsys.readouterr()
    assert SCRIPT.main(arguments(root, out, "--epochs", "1", "--lr", "0.02")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "last.pt: made with other settings (lr)" in err
    assert SCRIPT.main(arguments(root, out, "--epochs", "1", "--lr", "0.02", "--restart")) == 0
    assert SCRIPT.main(arguments(root, tmp_path / "x", "--validation-fraction", "1.5")) == 2
    assert "--validation-fraction: got 1.5" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert SCRIPT.main(arguments(root, tmp_path / "x", "--device", "cuda")) == 2
        assert "--device cuda: no CUDA device here" in capsys.readouterr().err
