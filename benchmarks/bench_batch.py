"""The dataset job (``jaxrisk batch``): 1 process × 2 threads against 2 processes × 1 thread,
and the job machinery's per-recording overhead against the compute.

A synthetic dataset in the original authors' folder layout (``rgb_png/``, 16-bit
``depth_png_mm/``, ``intrinsics.json``) is scored by the real command with a random
ViT-S/16-sized DINOv3 (c = 384, 12 layers, patch 16; random weights in ``save_pretrained``
layout) and a random likelihood of that width, float32, ``--distance depth``.

* ``1 × 1``: one process pinned to one core (the unit a larger machine multiplies).
* ``1 × 2``: one process, both cores (XLA's thread pool), ``--loaders 1``.
* ``2 × 1``: two processes under ``jax.distributed`` (coordinator on 127.0.0.1, gloo), each
  pinned to one core, each taking every other recording.

Each run is a fresh command in a fresh job folder; the table gives the whole command's
wall time (start-up, model load, compilation included), the scoring loop's wall time, the
compilation (first call of each process's first recording) and frames/s with and without
it. The overhead table reads the per-recording timings the job records (open + hash,
waiting for the loader, scoring, writing) and times, in this process, decoding alone,
hashing alone, the rerun check of a finished recording and the final merge.

    python benchmarks/bench_batch.py                          # 8 recordings × 24 frames
    python benchmarks/bench_batch.py --recordings 16 --frames 32 --height 240 --width 320
"""

import argparse
import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))

from bench_core import cpu_name  # noqa: E402


def make_dataset(root: str, n: int, frames: int, height: int, width: int) -> str:
    """``n`` authors' folders of ``frames`` frames and a manifest listing them."""
    rng = np.random.default_rng(0)
    lines = []
    for i in range(n):
        scene = os.path.join(root, "data", f"scene_{i:03d}")
        for sub in ("rgb_png", "depth_png_mm"):
            os.makedirs(os.path.join(scene, sub))
        for j in range(frames):
            blocks = rng.integers(0, 256, (height // 16, width // 16, 3), dtype=np.uint8)
            rgb = cv2.resize(blocks, (width, height), interpolation=cv2.INTER_NEAREST)
            depth = rng.integers(400, 1500, (height, width)).astype(np.uint16)
            cv2.imwrite(os.path.join(scene, "rgb_png", f"{j:06d}.png"), rgb)
            cv2.imwrite(os.path.join(scene, "depth_png_mm", f"{j:06d}.png"), depth)
        k = [[0.8 * width, 0, width / 2], [0, 0.8 * width, height / 2], [0, 0, 1]]
        with open(os.path.join(scene, "intrinsics.json"), "w") as f:
            json.dump({"K": k, "width": width, "height": height}, f)
        lines.append(f"data/scene_{i:03d}")
    manifest = os.path.join(root, "recordings.txt")
    with open(manifest, "w") as f:
        f.write("\n".join(lines) + "\n")
    return manifest


def make_models(root: str) -> tuple[str, str]:
    from jaxrisk import RiskFieldConfig, random_bundle, save_bundle
    from jaxrisk.backbone.config import DINOv3Config
    from jaxrisk.backbone.loading import random_checkpoint
    from jaxrisk.storage.shipped import categories

    dino = random_checkpoint(os.path.join(root, "dino"), DINOv3Config.vits16(), seed=0)
    names = ("solo cup", *[c for c in categories() if c != "solo cup"][:63])
    bundle = os.path.join(root, "bundle")
    save_bundle(bundle, random_bundle(RiskFieldConfig.tiny(features=384), names, seed=0))
    return dino, bundle


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_job(base: list[str], out: str, processes: int, pinned: bool) -> dict:
    """Run the command: ``processes`` of it, each pinned to one core if ``pinned``."""
    env = dict(os.environ, HF_HUB_OFFLINE="1", JAX_PLATFORMS="cpu")
    cores = sorted(os.sched_getaffinity(0))
    pipes = dict(env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    start = time.perf_counter()
    port, procs = _port(), []
    for i in range(processes):
        cmd = [*base, "--out", out]
        if processes > 1:
            cmd += ["--coordinator", f"127.0.0.1:{port}"]
            cmd += ["--num-processes", str(processes), "--process-id", str(i)]
        pin = ["taskset", "-c", str(cores[i % len(cores)])] if pinned else []  # one core
        procs.append(subprocess.Popen([*pin, *cmd], **pipes))
    errors = [p.communicate()[1] for p in procs]
    wall = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # largest child, MiB
    if any(p.returncode for p in procs):
        raise SystemExit(f"the job failed:\n{errors[0][-2000:]}")
    return dict(wall=wall, rss=rss, **job_stats(out, processes))


def job_stats(out: str, processes: int) -> dict:
    records = []
    for name in sorted(os.listdir(os.path.join(out, "recordings"))):
        with open(os.path.join(out, "recordings", name, "record.json")) as f:
            records.append(json.load(f))
    loops, compiles = [], []
    for i in range(processes):
        with open(os.path.join(out, "processes", f"{i}.json")) as f:
            loops.append(json.load(f)["wall"])
        mine = sorted((r for r in records if r["process"] == i), key=lambda r: r["finished"])
        compiles.append(mine[0]["timings"]["first_call"])
    frames = sum(r["frames"] for r in records)
    return dict(records=records, frames=frames, loop=max(loops), compile=max(compiles))


def overheads(manifest: str, out: str, records: list[dict], chunk: int) -> list[tuple]:
    """Mean seconds per recording of each part of the job."""
    from jaxrisk.jobs.digests import fingerprint
    from jaxrisk.jobs.folder import MARKER, unfinished
    from jaxrisk.jobs.manifest import read_manifest
    from jaxrisk.jobs.merge import merge_job
    from jaxrisk.readers.sources import open_recording

    entries = read_manifest(manifest)
    key = json.load(open(os.path.join(out, MARKER)))["key"]
    decode, hashing, check = [], [], []
    for e in entries:
        t = time.perf_counter()
        fingerprint(e.inputs)
        hashing.append(time.perf_counter() - t)
        t = time.perf_counter()
        for _ in open_recording(e.path).chunks(chunk):
            pass
        decode.append(time.perf_counter() - t)
        t = time.perf_counter()
        assert unfinished(out, e, key) is None
        check.append(time.perf_counter() - t)
    t = time.perf_counter()
    merge_job(out, entries, key, 1)
    merge = (time.perf_counter() - t) / len(entries)
    mean = lambda k: float(np.median([r["timings"][k] for r in records]))  # noqa: E731
    size = np.mean([r["fingerprint"]["bytes"] for r in records]) / 2**20
    first = min(records, key=lambda r: r["finished"])  # its first call compiled
    compute = [t["first_call"] + t["score"] for r in records if r is not first
               for t in [r["timings"]]]  # fmt: skip
    return [
        ("score (compute; the compiling recording left out)", float(np.median(compute or [0])),
         "main"),
        ("open + hash inputs (loader thread)", mean("open"), "overlapped"),
        ("  of which hashing alone", float(np.median(hashing)), f"{size:.1f} MiB/recording"),
        ("decode all chunks alone (loader thread)", float(np.median(decode)), "overlapped"),
        ("waiting for the loader (main)", mean("waiting"), "main"),
        ("write values.csv + record.json + output hashes", mean("write"), "main"),
        ("rerun check of a finished recording", float(np.median(check)), "at start"),
        ("merge, per recording", merge, "at end, process 0"),
    ]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--height", type=int, default=192)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--chunk", type=int, default=8)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        manifest = make_dataset(tmp, args.recordings, args.frames, args.height, args.width)
        dino, bundle = make_models(tmp)
        base = [sys.executable, "-m", "jaxrisk", "batch", "--backbone", dino, "--bundle", bundle]
        base += ["--manifest", manifest, "--distance", "depth", "--chunk", str(args.chunk)]
        runs = {}
        layouts = [("1 process × 1 thread", 1, True), ("1 process × 2 threads", 1, False),
                   ("2 processes × 1 thread", 2, True)]  # fmt: skip
        for k, (label, n, pinned) in enumerate(layouts):
            runs[label] = run_job(base, os.path.join(tmp, f"out{k}"), n, pinned)
        print(f"machine: {cpu_name()}, {os.cpu_count()} cores; float32; {args.recordings} "
              f"recordings × {args.frames} frames, {args.height}×{args.width} RGB-D PNG, "
              f"chunk {args.chunk}; random DINOv3 ViT-S/16 size (c=384, 12 layers), "
              f"--distance depth, 1 held object\n")  # fmt: skip
        print("layout                 | command s | loop s | compile s | frames/s | "
              "frames/s after compile")  # fmt: skip
        print("-----------------------|-----------|--------|-----------|----------|"
              "-----------------------")  # fmt: skip
        for label, r in runs.items():
            steady = r["frames"] / max(r["loop"] - r["compile"], 1e-9)
            print(f"{label:22} | {r['wall']:9.1f} | {r['loop']:6.1f} | {r['compile']:9.1f} | "
                  f"{r['frames'] / r['wall']:8.2f} | {steady:22.2f}")  # fmt: skip
        rss = max(r["rss"] for r in runs.values())
        print(f"\nlargest resident memory of one process: {rss:.0f} MiB")
        one = runs["1 process × 2 threads"]
        rows = overheads(manifest, os.path.join(tmp, "out1"), one["records"], args.chunk)
        print("\nper recording (1 × 2 run)                            | median s | where")
        print("-----------------------------------------------------|----------|------")
        for what, seconds, where in rows:
            print(f"{what:52} | {seconds:8.3f} | {where}")


if __name__ == "__main__":
    main()
