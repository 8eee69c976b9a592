"""Streaming a long recording: peak memory against recording length.

A synthetic recording in the original authors' array layout (``color.npy`` uint8 and
``depth.npy`` float32, memory-mapped) is scored by ``jaxrisk.jobs.stream`` with a random
DINOv3 (c = 64, 2 layers, patch 16) and a random ``tiny``-width likelihood, ``--chunk``
frames per compiled call. Each length runs in a fresh child process, whose peak resident
memory (``ru_maxrss``) is reported, together with a run that reads the whole recording
into one batch first (the eager way) at the shorter lengths, for contrast.

    python benchmarks/bench_stream.py                 # 1,000 and 10,000 frames at 64×96
    python benchmarks/bench_stream.py --frames 200 2000 --eager 200
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from bench_core import cpu_name  # noqa: E402

H, W = 64, 96


def make_recording(folder: str, frames: int) -> None:
    """color.npy [t, H, W, 3] and depth.npy [t, H, W], written in slices (bounded memory)."""
    os.makedirs(folder, exist_ok=True)
    color = np.lib.format.open_memmap(
        os.path.join(folder, "color.npy"), "w+", np.uint8, (frames, H, W, 3)
    )
    depth = np.lib.format.open_memmap(
        os.path.join(folder, "depth.npy"), "w+", np.float32, (frames, H, W)
    )
    rng = np.random.default_rng(0)
    for s in range(0, frames, 500):
        n = min(500, frames - s)
        color[s : s + n] = rng.integers(0, 256, (n, H, W, 3), dtype=np.uint8)
        depth[s : s + n] = rng.uniform(0.4, 1.5, (n, H, W)).astype(np.float32)
    color.flush()
    depth.flush()
    with open(os.path.join(folder, "intrinsics.json"), "w") as f:
        json.dump({"K": [[80, 0, W / 2], [0, 80, H / 2], [0, 0, 1]], "width": W, "height": H}, f)


def child(folder: str, chunk: int, eager: bool) -> dict:
    """Score the recording in this (fresh) process; report time and peak memory."""
    from flax import nnx

    from jaxrisk.backbone.config import DINOv3Config
    from jaxrisk.backbone.model import DINOv3
    from jaxrisk.backbone.rgbd import RGBDScorer
    from jaxrisk.core.bundle import random_bundle
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.inputs import held_objects
    from jaxrisk.core.likelihood import RiskFieldConfig
    from jaxrisk.jobs.stream import score_recordings
    from jaxrisk.readers.sources import open_recording
    from jaxrisk.storage.shipped import categories

    cfg = DINOv3Config(
        hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=2
    )
    backbone = DINOv3(cfg, rngs=nnx.Rngs(0))
    names = ("solo cup", *[n for n in categories() if n != "solo cup"][:31])
    bundle = random_bundle(RiskFieldConfig.tiny(features=64), names, seed=0)
    rgbd = RGBDScorer(backbone, bundle, ScoreConfig(distance="depth"))
    held = held_objects(rgbd.scorer.bundle, names=["solo cup"])
    source = open_recording(folder)
    start = time.perf_counter()
    if eager:
        batch = source.read()
        result = rgbd(batch.rgb[None], batch.depth[None], held)
        result.frame_values.block_until_ready()
        frames = len(batch)
        compile_s = None
    else:
        scores = score_recordings(rgbd, [source], held, chunk=chunk, progress=False)
        frames = scores.timings["frames"]
        compile_s = scores.timings["first call"]
    wall = time.perf_counter() - start  # eager: compilation and the whole batch together
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB → MiB
    return dict(frames=frames, wall_s=wall, first_call_s=compile_s, peak_mib=peak)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--eager", type=int, nargs="*", default=[250, 1000])
    ap.add_argument("--chunk", type=int, default=32)
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        folder, chunk, eager = args.child
        print(json.dumps(child(folder, int(chunk), eager == "1")))
        return
    runs = [(n, False) for n in args.frames] + [(n, True) for n in args.eager]
    print(f"machine: {cpu_name()}, {os.cpu_count()} cores; frames {H}×{W}, float32, ")
    print(f"DINOv3 c=64 ×2 layers (random), tiny likelihood (random), chunk {args.chunk}\n")
    print("mode      | frames | wall s | first call s | frames/s after it | peak RSS MiB")
    print("----------|--------|--------|--------------|-------------------|-------------")
    with tempfile.TemporaryDirectory() as tmp:
        for n, eager in runs:
            folder = os.path.join(tmp, f"rec{n}")
            if not os.path.isdir(folder):
                make_recording(folder, n)
            cmd = [
                sys.executable,
                __file__,
                "--child",
                folder,
                str(args.chunk),
                "1" if eager else "0",
            ]
            out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            mode = "eager" if eager else "streamed"
            rate, first = "-", "(one call)"
            if not eager:
                after = (r["frames"] - args.chunk) / max(r["wall_s"] - r["first_call_s"], 1e-9)
                rate, first = f"{after:.0f}", f"{r['first_call_s']:.2f}"
            print(
                f"{mode:9} | {r['frames']:6d} | {r['wall_s']:6.1f} | {first:>12} | {rate:>17} | "
                f"{r['peak_mib']:11.0f}"
            )


if __name__ == "__main__":
    main()
