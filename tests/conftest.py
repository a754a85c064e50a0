"""Shared fixtures: the real reference files and the paper's five scenes (docs/architecture.md, "Reference scenes")."""
from __future__ import annotations

from pathlib import Path

import pytest

REFERENCE_DIR = Path(__file__).parents[1].parent / "shared" / "reference"

# docs/architecture.md "Reference scenes" (paper Table 4): f (px), tilt (rad), pan (rad), h (m), image (w, h)
PAPER_SCENES = {
    "A": (2878.13, 0.17874, 0.26604, 10.11908, (1920, 1080)),
    "B": (3994.17, 0.15717, 0.35346, 8.07100, (1920, 1080)),
    "C": (3384.25, 0.26295, -0.24869, 8.12649, (1920, 1080)),
    "D": (3743.78, 0.11225, -0.07516, 7.35340, (1080, 720)),
    "E": (1142.26, 0.33372, 0.14387, 7.16644, (1080, 720)),
}


@pytest.fixture(scope="session", autouse=True)
def scene_plates():
    """Build the plates of the scenes over real views once, by their own ``background.plate_command``, when the
    reference files are there and the plate is not (a fresh clone): such a scene loads only with its plate."""
    if not REFERENCE_DIR.is_dir():
        return
    import shlex
    import subprocess
    import sys

    import yaml

    root = Path(__file__).parents[1]
    for path in sorted((root / "scenes").glob("*.yaml")):
        background = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("background") or {}
        command = background.get("plate_command")
        if not command or (path.parent / background["plate"]).exists():
            continue
        args = shlex.split(command)
        subprocess.run([str(Path(sys.executable).with_name(args[0])), *args[1:]], cwd=root, check=True,
                       stdout=subprocess.DEVNULL)


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """``shared/reference`` beside the repository root; tests using it skip when it is absent."""
    if not REFERENCE_DIR.is_dir():
        pytest.skip(f"real reference files not found at {REFERENCE_DIR} (expected ../shared/reference beside the repo root)")
    return REFERENCE_DIR


@pytest.fixture(scope="session")
def svld3d_dir(reference_dir) -> Path:
    path = reference_dir / "svld3d"
    if not path.is_dir():
        pytest.skip(f"SVLD-3D reference excerpt not found at {path}")
    return path


@pytest.fixture(scope="session")
def brno_session(brno_reference_session) -> Path:
    """The BrnoCompSpeed reference session (gt_data.pkl, system_*.json, screen.png, video_mask.png)."""
    return brno_reference_session("session0_left")


@pytest.fixture(scope="session")
def brno_reference_session(reference_dir):
    """Factory: ``../shared/reference/brnocompspeed/{name}`` holding ``needs`` (default gt_data.pkl); skips naming it when absent."""

    def get(name: str, needs: str = "gt_data.pkl") -> Path:
        path = reference_dir / "brnocompspeed" / name
        if not (path / needs).is_file():
            pytest.skip(f"BrnoCompSpeed reference session not found: {path / needs}")
        return path

    return get


@pytest.fixture(scope="session")
def paper_scenes() -> dict:
    """``{name: (focal px, tilt rad, pan rad, height m, (width, height) px)}`` of the paper's scenes."""
    return dict(PAPER_SCENES)


@pytest.fixture
def scene_camera(paper_scenes):
    """Factory: the :class:`CameraModel` of a paper scene by name."""
    from centerloc3d.geometry import CameraModel

    def make(name: str, **overrides):
        f, tilt, pan, h, size = paper_scenes[name]
        args = dict(focal=f, tilt=tilt, pan=pan, height=h, image_size=size)
        args.update(overrides)
        return CameraModel(**args)

    return make


SMALL_SCENE = """name: {name}
camera: {{focal: {focal}, tilt: {tilt}, pan: 0.26604, height: 10.11908, image_size: [{w}, {h}]}}
region: {{along: {along}, across: 25}}
road:
  carriageways:
    - {{lanes: 2, direction: toward, offset: 0.5}}
    - {{lanes: 2, direction: away, offset: 10.0}}
traffic: {traffic}
"""


@pytest.fixture(scope="session")
def small_scene_yaml():
    """Factory: the YAML text of scene A's view at a small size (the focal scales with the width) for fast tests."""

    def make(name: str, *, width: int = 480, tilt: float = 0.17874, along: float = 80,
             traffic: str = "{vehicles: [5, 8]}") -> str:
        return SMALL_SCENE.format(name=name, focal=round(2878.13 * width / 1920, 4), tilt=tilt, w=width,
                                  h=width * 9 // 16, along=along, traffic=traffic)

    return make


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory, small_scene_yaml):
    """Factory: generate ``frames`` frames of a small scene (see ``small_scene_yaml``); returns ``(scene_yaml, root)``."""

    def make(name: str, frames: int, seed: int = 0, **scene) -> tuple[Path, Path]:
        from simgen.dataset import generate

        folder = tmp_path_factory.mktemp(name)
        path = folder / f"{name}.yaml"
        path.write_text(small_scene_yaml(name, **scene))
        generate(path, frames, folder / "data", seed=seed, progress=False)
        return path, folder / "data"

    return make


# a tiny training run, shared by the engine and CLI tests
CONFIG = """seed: 3
data:
  train: [{{root: {root}}}]
  input_size: [128, 96]
  resize: resize
  max_objects: 16
  workers: 0
model: {{backbone: resnet18}}
schedule: {{epochs: {epochs}, frozen_epochs: {frozen}, batch_size_frozen: 2, batch_size: 2, steps_per_epoch: {steps}, lr: {lr}, max_nonfinite_steps: 2{schedule}}}
log: {{tensorboard: {tb}, images: 1}}
"""


def tiny_train_config(root, epochs=2, lr=1e-3, tb="false", frozen=1, steps=2, schedule="") -> str:
    """YAML of a ResNet-18 run at 128x96 over ``root`` (a few seconds an epoch); ``schedule``: more
    ``schedule`` keys, e.g. ``", lr_schedule: cosine"``."""
    return CONFIG.format(root=root, epochs=epochs, lr=lr, tb=tb, frozen=frozen, steps=steps, schedule=schedule)


@pytest.fixture(scope="session")
def train_config_text():
    return tiny_train_config
