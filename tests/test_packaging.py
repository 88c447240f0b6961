"""A non-editable install carries what a user names: the configs and the checkpoint are package data, so
``python -m saltorch.run target_aware ...`` works from an empty directory of a fresh virtual environment."""

import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from saltorch.config import CONFIGS, named_configs
from saltorch.evaluation.experiment import TRACKING_CLIPS

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # built from a copy: a build in the checkout leaves build/ behind, whose stale files a later wheel would take
    source = tmp_path_factory.mktemp("source") / "saltorch"
    shutil.copytree(REPO, source, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "results", "__pycache__", ".pytest_cache"))
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(source)], check=True,
                   capture_output=True)
    (found,) = out.glob("saltorch-*.whl")
    return found


@pytest.mark.slow
def test_the_wheel_holds_every_named_config_and_the_checkpoint(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name, path in named_configs().items():
        assert f"saltorch/configs/{name}.yaml" in names, name
    assert "saltorch/configs/sweeps/fusion_weights.yaml" in names
    assert {"saltorch/checkpoints/tiny_saliency_ecssd.pt", "saltorch/checkpoints/tiny_saliency_ecssd.json",
            "saltorch/checkpoints/saliency_unet_duts.pt", "saltorch/tables/color_names.npz"} <= names
    assert "saltorch/integrations/got10k.py" in names
    assert not any(name.startswith(("tests/", "configs/", "docs/")) for name in names)
    assert CONFIGS == REPO / "saltorch" / "configs" and (REPO / "configs").resolve() == CONFIGS


@pytest.mark.slow
def test_a_fresh_install_runs_a_named_config_from_an_empty_directory(wheel, tmp_path):
    clip = TRACKING_CLIPS / "Couple"
    if not clip.is_dir():
        pytest.skip(f"the dev clip is not at {clip}")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   capture_output=True)
    # saltorch from the wheel; torch, kornia, OpenCV ... from this environment (a path line in a .pth file)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    Path(site, "outer.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    empty = tmp_path / "empty"
    empty.mkdir()

    def run(*args):
        return subprocess.run([str(python), *args], cwd=empty, capture_output=True, text=True, timeout=300)

    where = run("-c", "import saltorch, saltorch.config as c; print(saltorch.__file__); print(c.CONFIGS)")
    module, configs = where.stdout.split()
    assert module.startswith(str(venv)) and configs.startswith(str(venv)), where.stdout
    done = run("-m", "saltorch.run", "target_aware", f"data.path={clip}", "tracker.init=groundtruth",
               "data.max_frames=6", "output.video=false", "output.plots=false", "--quiet")
    assert done.returncode == 0, done.stderr
    boxes = (empty / "results" / "target_aware-Couple_0-6" / "boxes.txt").read_text().splitlines()  # frames 0-6
    assert len(boxes) == 6
    unknown = run("-m", "saltorch.run", "target_awar", f"data.path={clip}")
    assert unknown.returncode == 2
    assert unknown.stderr.startswith("saltorch: error: target_awar: neither a config file nor a named config; "
                                     "known names: default, ") and unknown.stderr.count("\n") == 1
