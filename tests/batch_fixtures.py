"""A dataset job's inputs without torch: a tiny random DINOv3 checkpoint, a bundle and small
synthetic recordings in the project's .npz format, and a manifest listing them."""

import os

import numpy as np

from jaxrisk import RiskFieldConfig, random_bundle, save_bundle
from jaxrisk.backbone.config import DINOv3Config
from jaxrisk.backbone.loading import random_checkpoint
from jaxrisk.readers.recording import Recording
from jaxrisk.writers.recording import write_npz
from tests.conftest import CATEGORIES

H, W = 24, 32
K = np.array([30.0, 31.0, 16.0, 12.0], np.float32)


def tiny_checkpoint(path: str, seed: int = 0) -> str:
    """A ``save_pretrained``-style folder (config.json, model.safetensors) of random weights."""
    return random_checkpoint(path, DINOv3Config.tiny(), seed)


def bundle(path: str, seed: int = 2) -> str:
    save_bundle(path, random_bundle(RiskFieldConfig.tiny(), CATEGORIES, seed=seed))
    return path


def recording(path: str, frames: int, seed: int) -> str:
    """A jaxrisk .npz recording: blocky colour, depth 0.4–1.5 m with a dead top row."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(0, 256, (frames, H // 8, W // 8, 3), dtype=np.uint8)
    rgb = np.repeat(np.repeat(blocks, 8, axis=1), 8, axis=2)
    depth = rng.uniform(0.4, 1.5, (frames, H, W)).astype(np.float32)
    depth[:, 0, :] = 0.0
    masks = np.zeros((frames, H, W), np.int32)
    masks[:, 8:16, 8:16] = 1
    rec = Recording(
        depth=depth,
        masks=masks,
        intrinsics=K,
        object_ids=np.array([1], np.int32),
        categories=("laptop",),
        held=np.full(frames, -1, np.int32),
        rgb=rgb,
    )
    write_npz(path, rec)
    return path


def dataset(root: str, lengths: list[int], corrupt: tuple[int, ...] = ()) -> str:
    """Recordings ``rec_00.npz`` … of the given lengths under ``root/data`` and a manifest
    (relative paths); the recordings numbered in ``corrupt`` are cut short (not readable)."""
    data = os.path.join(root, "data")
    os.makedirs(data, exist_ok=True)
    lines = ["# a test dataset"]
    for i, t in enumerate(lengths):
        path = recording(os.path.join(data, f"rec_{i:02d}.npz"), t, seed=100 + i)
        if i in corrupt:
            with open(path, "r+b") as f:
                f.truncate(os.path.getsize(path) // 2)
        lines.append(f"data/rec_{i:02d}.npz")
    manifest = os.path.join(root, "recordings.txt")
    with open(manifest, "w") as f:
        f.write("\n".join(lines) + "\n")
    return manifest
