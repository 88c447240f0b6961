"""experiments/phases.py: a tracker's frames by phase and by whether its box is on the target, checked by hand."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from helpers import REPO, load_script, one_error_line, write_square_clips


def test_phase_counts_by_hand():
    script = load_script("phases")
    phases = ["establishing", "following", "following", "searching", "searching", "searching", "shifting", "following"]
    overlaps = np.array([1.0, 0.05, 0.7, 0.8, 0.2, np.nan, 0.6, 0.0])
    counts = script.phase_counts(phases, overlaps)
    # frame 5 has no true box: not counted anywhere; searching on the target: frame 3 (0.8, not 4's 0.2);
    # off the target while not searching: frames 1 and 7 (0.05, 0.0)
    assert counts == {"establishing": 1, "following": 3, "shifting": 1, "searching": 2, "searching_on": 1,
                      "following_off": 2, "scored": 7}
    # the first frame is the start box: off the target there is not a drift (a start box the truth misses)
    assert script.phase_counts(["establishing", "following"], np.array([0.0, 0.9]))["following_off"] == 0


@pytest.fixture
def clips(tmp_path):
    # a 16 px red square moving 2 px right a frame over grey noise: target_aware follows it throughout
    return write_square_clips(tmp_path / "clips", [((40, 40, 200), 30, 30)], frames=8, size=(96, 128), side=16,
                              speed=2)


FOLLOWED = ["| clip0 | 8 | 1 | 7 | 0 | 0 | 0 | 0 |", "| **all clips** | **8** | **1** | **7** | **0** | **0** | **0** | **0** |"]


def test_a_clip_followed_throughout(clips, tmp_path, capsys):
    script = load_script("phases")
    out = tmp_path / "table.md"
    assert script.main(["--clips", str(clips), "--workers", "1", "--out", str(out), "tracker.particles=100"]) == 0
    table = capsys.readouterr().out
    assert table == out.read_text()
    assert table.splitlines()[2:] == FOLLOWED, table


def test_the_same_counts_from_spawned_workers(clips):
    # as a user runs it: the clips tracked in two spawned processes, which import the script by its path
    done = subprocess.run([sys.executable, str(REPO / "experiments" / "phases.py"), "--clips", str(clips),
                           "--workers", "2", "tracker.particles=100"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[2:] == FOLLOWED, done.stdout


@pytest.mark.parametrize("arguments, message", [
    (["--names", "nowhere"], "--names: no clip nowhere in"),
    (["--workers", "0"], "--workers: got 0, allowed: an integer >= 1"),
    (["tracker.particle=3"], "tracker.particle"),
])
def test_bad_input_is_named_in_one_line_and_exit_2(clips, capsys, arguments, message):
    script = load_script("phases")
    assert script.main(["--clips", str(clips), *arguments]) == 2
    assert message in one_error_line(capsys)
