"""The experiment scripts run end to end on a small data set."""

from helpers import load_script, write_square_clips


def test_fig3_distribution(tmp_path, capsys, blob_images):
    images, masks = blob_images(tmp_path)
    out = tmp_path / "fig3"
    assert load_script("fig3_distribution").main(["--images", str(images), "--masks", str(masks), "--out", str(out)]) == 0
    assert {"table.csv", "table.md", "figure.png", "scatter.png", "per_image.csv"} <= {p.name for p in out.iterdir()}
    table = (out / "table.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in table[1:]] == ["distribution_segmentation", "distribution_gmm"]
    assert "segmentation better on" in capsys.readouterr().out


def test_fig3_bad_folder_is_one_line(tmp_path, capsys):
    assert load_script("fig3_distribution").main(["--images", str(tmp_path / "x"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def clip_folders(root, count=2, frames=6):
    """Folders of a red square moving on grey texture, with OTB ground truth."""
    return write_square_clips(root, [((30, 30, 220), 20, 18 + k) for k in range(count)], frames, (60, 80), 16, 2)


def test_compare_trackers_writes_tables_and_resumes(tmp_path, capsys):
    clips = clip_folders(tmp_path / "clips")
    out = tmp_path / "out"
    script = load_script("compare_trackers")
    args = ["--clips", str(clips), "--out", str(out), "--trackers", "saltorch,csrt,camshift", "--quiet"]
    assert script.main(args) == 0
    table = (out / "summary.csv").read_text().splitlines()
    assert table[0] == "tracker,clip,auc,precision_20,center_error,fps" and len(table) == 1 + 3 * 2
    assert all(float(line.split(",")[2]) > 0.3 for line in table[1:])  # a plain square: every tracker follows
    ratios = (out / "table.md").read_text()
    assert "AUC / CSRT's" in ratios and "| csrt |" in ratios and "| 1.00 |" in ratios
    boxes = out / "csrt" / "clip0.txt"
    stamp = boxes.stat().st_mtime_ns
    assert script.main(args) == 0 and boxes.stat().st_mtime_ns == stamp  # finished clips are kept, not redone
    assert (out / "summary.csv").read_text().splitlines()[1:] and (out / "success.png").stat().st_size > 0


def test_compare_trackers_bad_tracker_is_one_line(tmp_path, capsys):
    clips = clip_folders(tmp_path / "clips", count=1)
    assert load_script("compare_trackers").main(["--clips", str(clips), "--out", str(tmp_path / "o"),
                                                 "--trackers", "saltorch,nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--trackers: unknown tracker 'nope'" in err
