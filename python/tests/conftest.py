"""Shared fixtures: a small synthetic scene set, its samples and a tiny trained run, made
once per session through the package itself."""

import os
import pathlib
import shutil

import pytest

import vehpose

#: A training configuration that trains in seconds (the CLI tests' `TINY`).
TINY = """preset = "tiny"
[train]
learning_rate = 1e-3
batch_size = 8
epochs = 1
max_batches = 2
max_validation = 16
"""


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("vehpose")


@pytest.fixture(scope="session")
def scenes(workdir):
    scene_set, _ = vehpose.synth(workdir / "scenes", {"scenes": 8, "seed": 5, "duration_s": 12.0})
    return scene_set


@pytest.fixture(scope="session")
def samples_dir(scenes, workdir):
    out = workdir / "samples"
    vehpose.segment(scenes.path, out, split=(0.5, 0.25), max_peds=2, max_vehicles=2)
    return out


@pytest.fixture(scope="session")
def run(samples_dir, workdir):
    config = workdir / "tiny.toml"
    config.write_text(TINY)
    return vehpose.train(samples_dir, workdir / "run", variant="full", config=config, seed=3)


@pytest.fixture(scope="session")
def cli():
    """The `vehpose` binary (`VEHPOSE_BIN`, or the workspace's debug build), or a skip."""
    path = os.environ.get("VEHPOSE_BIN")
    if path is None:
        root = pathlib.Path(__file__).resolve().parents[2]
        for candidate in (root / "target/debug/vehpose", root / "target/release/vehpose"):
            if candidate.is_file():
                path = str(candidate)
                break
    if path is None or shutil.which(path) is None:
        pytest.skip("no vehpose binary (build it with `cargo build`, or set VEHPOSE_BIN)")
    return path
