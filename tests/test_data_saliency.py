"""Saliency image sets in the field's layouts: DUTS, images/ + masks/, any folder pair; masks as stored."""

import cv2
import numpy as np
import pytest

from saltorch.data.saliency import SaliencyError, SaliencyPair, SaliencySet, find_saliency_folders, read_mask, read_pair
from saltorch.evaluation.experiment import SHARED_DATA


def write_set(root, image_folder, mask_folder, stems=("a", "b"), size=(12, 16), soft=True):
    (root / image_folder).mkdir(parents=True)
    (root / mask_folder).mkdir(parents=True)
    rng = np.random.default_rng(0)
    masks = {}
    for stem in stems:
        cv2.imwrite(str(root / image_folder / f"{stem}.jpg"), rng.integers(0, 255, (*size, 3), dtype=np.uint8))
        mask = rng.integers(0, 256, size, dtype=np.uint8) if soft else np.where(rng.random(size) > 0.5, 255, 0)
        mask = mask.astype(np.uint8)
        cv2.imwrite(str(root / mask_folder / f"{stem}.png"), mask)
        masks[stem] = mask
    return masks


@pytest.mark.parametrize("images, masks, layout", [
    ("DUTS-TR-Image", "DUTS-TR-Mask", "duts-tr"),
    ("DUTS-TE-Image", "DUTS-TE-Mask", "duts-te"),
    ("images", "masks", "images-masks"),
    ("Imgs", "GT", "images-masks"),
])
def test_a_root_in_a_known_layout_is_found_and_soft_masks_kept(tmp_path, images, masks, layout):
    stored = write_set(tmp_path, images, masks)
    dataset = SaliencySet(tmp_path)
    assert (dataset.images, dataset.masks, dataset.layout) == (tmp_path / images, tmp_path / masks, layout)
    assert [pair.name for pair in dataset] == ["a.jpg", "b.jpg"]
    image, mask = dataset.load(1)
    assert image.shape == (12, 16, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(mask, stored["b"])  # every grey level as stored, not thresholded
    assert len(np.unique(mask)) > 2


def test_two_folders_pair_by_stem_whatever_the_extensions(tmp_path):
    write_set(tmp_path, "x", "y", stems=("0001", "0002"))
    (tmp_path / "y" / "0002.png").rename(tmp_path / "y" / "0002.bmp")
    dataset = SaliencySet(tmp_path / "x", tmp_path / "y")
    assert dataset.layout == "folders"
    assert [(p.image.name, p.mask.name) for p in dataset] == [("0001.jpg", "0001.png"), ("0002.jpg", "0002.bmp")]


def test_a_sixteen_bit_or_colour_mask_is_read_as_8_bit_grey(tmp_path):
    deep = np.array([[0, 65535], [257 * 100, 257 * 200]], np.uint16)
    cv2.imwrite(str(tmp_path / "deep.png"), deep)
    np.testing.assert_array_equal(read_mask(tmp_path / "deep.png"), [[0, 255], [100, 200]])
    colour = np.zeros((2, 2, 3), np.uint8)
    colour[0, 0] = 255
    cv2.imwrite(str(tmp_path / "colour.png"), colour)
    assert read_mask(tmp_path / "colour.png").tolist() == [[255, 0], [0, 0]]


def test_bad_sets_are_one_message_naming_the_file(tmp_path):
    write_set(tmp_path, "images", "masks", stems=("a", "b", "c"))
    (tmp_path / "masks" / "b.png").unlink()
    with pytest.raises(SaliencyError, match=r"b\.jpg: no mask of this stem in .*masks$"):
        SaliencySet(tmp_path)
    dataset = SaliencySet(tmp_path, skip_unmatched=True)
    assert [p.name for p in dataset] == ["a.jpg", "c.jpg"] and [p.name for p in dataset.unmatched] == ["b.jpg"]
    cv2.imwrite(str(tmp_path / "masks" / "c.png"), np.zeros((5, 5), np.uint8))
    with pytest.raises(SaliencyError, match=r"c\.png: mask is 5x5, image c\.jpg is 16x12"):
        dataset.load(1)
    (tmp_path / "images" / "a.jpg").write_bytes(b"not a jpeg")
    with pytest.raises(SaliencyError, match=r"a\.jpg: image does not decode"):
        dataset.load(0)
    (tmp_path / "masks" / "a.png").write_bytes(b"")
    with pytest.raises(SaliencyError, match=r"a\.png: mask does not decode"):
        read_pair(SaliencyPair(tmp_path / "images" / "c.jpg", tmp_path / "masks" / "a.png"))
    cv2.imwrite(str(tmp_path / "masks" / "c.bmp"), np.zeros((12, 16), np.uint8))
    with pytest.raises(SaliencyError, match=r"a second mask of stem 'c'"):
        SaliencySet(tmp_path, skip_unmatched=True)
    with pytest.raises(SaliencyError, match=r"no image and mask folders \(DUTS-TR-Image/ with DUTS-TR-Mask/"):
        find_saliency_folders(tmp_path / "images")
    with pytest.raises(SaliencyError, match=r"nowhere: not a folder"):
        SaliencySet(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SaliencyError, match=r"empty: no images \(\.jpg"):
        SaliencySet(tmp_path / "empty", tmp_path / "masks")


def test_the_shared_duts_sample_reads_with_its_soft_masks():
    root = SHARED_DATA / "saliency" / "DUTS-TR"
    if not root.is_dir():
        pytest.skip(f"no DUTS-TR sample at {root}")
    # the sample keeps the release's folders under images/ and masks/; the official release is DUTS-TR-Image/...
    dataset = SaliencySet(root)
    assert len(dataset) > 2000 and not dataset.unmatched
    image, mask = dataset.load(0)
    assert mask.shape == image.shape[:2] and max(mask.shape) == 256
    assert len(np.unique(mask)) > 2  # bilinear-resized: soft edges kept
