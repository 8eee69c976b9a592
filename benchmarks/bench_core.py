"""Throughput of the functional core against the original design, on this machine.

Prints one table. Everything is measured in this process and run (memory in child
processes, one per t, so each gets a clean peak). Compilation is timed separately; timed
calls are warmed up, ``block_until_ready``-ed, and the median of ``--repeats`` is reported.

    python benchmarks/bench_core.py            # full run (~10 min on 2 cores)
    python benchmarks/bench_core.py --quick    # small shapes, a smoke run of the script

Sections:
  matmul      float32 ``jnp.dot`` 2048³ (the machine's reference rate) and torch's
  likelihood  paper() RiskField pairs/s: JAX f32, JAX bf16 (with its error), PyTorch f32
              (same weights; interleaved rounds, median)
  scorer      frames/s at 512×896 with a 32×56 grid, m = 1 and 6, images and values-only
  memory      values-only working memory at t = 50 and t = 400 (child processes)
  grid        128×224: grid path vs per-pixel path (time ratio, risk-image difference)
"""

import argparse
import ctypes
import json
import os
import platform
import subprocess
import sys
import threading
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def quick_args(doc: str):
    """The common command line of a benchmark: ``--quick`` (small shapes) and
    ``--repeats`` (timed calls per case)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small shapes (smoke run)")
    parser.add_argument("--repeats", type=int, default=3)
    return parser.parse_args()


def cpu_name() -> str:
    """The CPU's model name and whether it multiplies bfloat16 natively."""
    from jaxrisk.core.hardware import native_bfloat16

    name = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    bf16 = {True: "bfloat16 units", False: "no bfloat16 units (emulated)", None: "bfloat16 ?"}
    return f"{name} ({bf16[native_bfloat16('cpu')]})"


def flops_per_pair(cfg) -> tuple[float, float]:
    """(nominal, executed) FLOPs per (held, scene) pair.

    Nominal counts the original's computation: both tokens through every layer's
    Q/K/V/O and square FFN, the projection of both tokens, the head MLP twice.
    Executed subtracts the exact savings jaxrisk takes: the held token's first-layer
    Q/K/V computed once per held object (not per pair), and the last block's W₂ folded
    into the c → p projection.
    """
    c, p, hid, n = cfg.features, cfg.projection, cfg.hidden, cfg.controls
    attn_core = 2 * 2 * 2 * c  # scores and weighted sums of 2 queries × 2 keys
    layer = 2 * (6 * c * c) + attn_core
    macs = cfg.layers * layer + 2 * c * p + 2 * (2 * p * hid + hid * n)
    saved = 3 * c * c + 2 * (c * c + c * p - 2 * c * p)
    return 2.0 * macs, 2.0 * (macs - saved)


def section_matmul(args, out):
    import jax
    import jax.numpy as jnp
    import torch

    x = jnp.asarray(np.random.default_rng(0).normal(size=(2048, 2048)), jnp.float32)
    f = jax.jit(jnp.dot)
    f(x, x).block_until_ready()
    secs = median_time(lambda: f(x, x).block_until_ready(), args.repeats + 2)
    out["matmul_gflops_jax"] = 2 * 2048**3 / secs / 1e9
    a = torch.from_numpy(np.array(x))
    with torch.inference_mode():
        a @ a
        secs = median_time(lambda: a @ a, args.repeats + 2)
    out["matmul_gflops_torch"] = 2 * 2048**3 / secs / 1e9


def torch_reference():
    """The tests' PyTorch twin of the likelihood (``tests/torch_reference.py``), loaded from
    its file: the checkout's root stays off ``sys.path`` (no stray top-level ``train``)."""
    import importlib.util

    path = os.path.join(os.path.dirname(HERE), "tests", "torch_reference.py")
    spec = importlib.util.spec_from_file_location("torch_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def section_likelihood(args, out):
    import jax
    import jax.numpy as jnp
    import torch
    from flax import nnx

    from jaxrisk.core.likelihood import RiskField, RiskFieldConfig

    twin_of = torch_reference().twin_of

    cfg = RiskFieldConfig.tiny(64) if args.quick else RiskFieldConfig.paper()
    pairs = 512 if args.quick else 4096
    model = RiskField(cfg, rngs=nnx.Rngs(0))
    graphdef, params = nnx.split(model, nnx.Param)

    def make(dtype):
        def run(params, held, scene):
            return nnx.merge(graphdef, params).pairs(held, scene, matmul_dtype=dtype)

        return jax.jit(run)

    rng = np.random.default_rng(0)
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    held = jnp.asarray(unit(rng.normal(size=(1, cfg.features))), jnp.float32)
    scene = jnp.asarray(unit(rng.normal(size=(pairs, cfg.features))), jnp.float32)
    f32, bf16 = make("float32"), make("bfloat16")
    for name, fn in (("f32", f32), ("bf16", bf16)):
        start = time.perf_counter()
        fn(params, held, scene).block_until_ready()
        out[f"likelihood_compile_s_{name}"] = time.perf_counter() - start

    net = twin_of(model)
    t_held = torch.from_numpy(np.broadcast_to(np.asarray(held), (pairs, cfg.features)).copy())
    t_scene = torch.from_numpy(np.asarray(scene).copy())
    times = {"jax": [], "jax_bf16": [], "torch": []}
    with torch.inference_mode():
        ref = net(t_held, t_scene).numpy()
        for _ in range(args.repeats):  # interleaved rounds: drift hits all three alike
            for key, fn in (
                ("jax", lambda: f32(params, held, scene).block_until_ready()),
                ("jax_bf16", lambda: bf16(params, held, scene).block_until_ready()),
                ("torch", lambda: net(t_held, t_scene)),
            ):
                start = time.perf_counter()
                fn()
                times[key].append(time.perf_counter() - start)
    got32 = np.asarray(f32(params, held, scene))
    got16 = np.asarray(bf16(params, held, scene))
    nominal, executed = flops_per_pair(cfg)
    out["likelihood_config"] = f"{'tiny(64)' if args.quick else 'paper()'} c={cfg.features}"
    out["likelihood_pairs_per_call"] = pairs
    out["flops_per_pair_nominal"] = nominal
    out["flops_per_pair_executed"] = executed
    for key, ts in times.items():
        out[f"pairs_per_s_{key}"] = pairs / float(np.median(ts))
    out["jax_vs_torch_f32"] = out["pairs_per_s_jax"] / out["pairs_per_s_torch"]
    out["jax_f32_max_abs_err_vs_torch"] = float(np.abs(got32 - ref).max())
    out["bf16_max_abs_err_vs_f32"] = float(np.abs(got16 - got32).max())
    out["bf16_mean_abs_err_vs_f32"] = float(np.abs(got16 - got32).mean())


def scene_batch(bundle, b, t, grid, size, m, seed=0):
    """Synthetic scene: object blobs on a table, smooth depth, held objects moving across."""
    rng = np.random.default_rng(seed)
    (h, w), (height, width) = grid, size
    lut = bundle.object_lut
    cents = np.asarray(lut.centroids)
    c = cents.shape[1]
    table = lut.index("table") if "table" in lut.names else 0
    cell_cat = np.full((h, w), table)
    for _ in range(5):  # rectangles of random categories
        y0, x0 = rng.integers(0, h - 2), rng.integers(0, w - 2)
        cell_cat[
            y0 : y0 + rng.integers(2, max(3, h // 3)), x0 : x0 + rng.integers(2, max(3, w // 3))
        ] = rng.integers(0, len(lut.names))
    first = np.array(
        [np.nonzero(np.asarray(lut.category) == k)[0][0] for k in range(len(lut.names))]
    )
    base = cents[first[cell_cat]]  # [h, w, c]
    feats = base[None, None] + 0.15 * rng.normal(size=(b, t, h, w, c))
    feats = (feats / np.linalg.norm(feats, axis=-1, keepdims=True)).astype(np.float32)
    rows = np.linspace(0.5, 1.6, height, dtype=np.float32)[:, None]
    depth = np.broadcast_to(rows, (b, t, height, width)).copy()
    depth[:, :, :, : width // 40] = 0.0  # an invalid border
    k = np.array([width * 0.9, width * 0.9, width / 2, height / 2], np.float32)
    pos = np.zeros((b, t, m, 3), np.float32)
    pos[..., 0] = np.linspace(-0.3, 0.3, t)[None, :, None]
    pos[..., 2] = 0.8
    return feats, depth, k, pos


def paper_bundle(quick):
    from jaxrisk import RiskFieldConfig, random_bundle
    from jaxrisk.storage.shipped import categories

    cfg = RiskFieldConfig.tiny(64) if quick else RiskFieldConfig.paper()
    return random_bundle(cfg, categories(), centroids_per_category=5)


def section_scorer(args, out):
    import jax

    from jaxrisk import ScoreConfig, Scorer, held_objects

    bundle = paper_bundle(args.quick)
    size, grid = ((64, 112), (4, 7)) if args.quick else ((512, 896), (32, 56))
    names = ["solo cup", "knife", "laptop", "mug", "bowl", "scissors"]
    for m in (1, 6):
        for outputs in ("images", "values"):
            t = 2 if m == 6 else 3
            feats, depth, k, pos = scene_batch(bundle, 1, t, grid, size, m)
            scorer = Scorer(bundle, ScoreConfig(outputs=outputs))
            held = held_objects(scorer.bundle, names=names[:m])
            dev = [jax.device_put(x) for x in (feats, depth, pos)]

            def call(dev=dev, scorer=scorer, held=held, k=k):
                r = scorer(dev[0], dev[1], held, intrinsics=k, held_position=dev[2])
                jax.block_until_ready(r)

            start = time.perf_counter()
            call()
            first = time.perf_counter() - start
            secs = median_time(call, max(2, args.repeats // 2))
            out[f"scorer_m{m}_{outputs}_frames_per_s"] = t / secs
            out[f"scorer_m{m}_{outputs}_compile_s"] = max(first - secs, 0.0)
    out["scorer_shape"] = f"{size[0]}x{size[1]} frames, {grid[0]}x{grid[1]} grid"


def section_memory(args, out):
    for t in (50, 400):
        cmd = [sys.executable, __file__, "--memory-child", str(t)] + (
            ["--quick"] if args.quick else []
        )
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        child = json.loads(res.stdout.strip().splitlines()[-1])
        out[f"memory_t{t}_rss_delta_mib"] = child["rss_delta_mib"]
        out[f"memory_t{t}_xla_temp_mib"] = child["xla_temp_mib"]
        out[f"memory_t{t}_inputs_mib"] = child["inputs_mib"]
        out[f"memory_t{t}_seconds"] = child["seconds"]


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def memory_child(t: int, quick: bool) -> None:
    """Working memory of one values-only call: peak RSS during the call minus RSS before."""
    import jax

    from jaxrisk import ScoreConfig, Scorer, held_objects, score

    bundle = paper_bundle(quick)
    size, grid = ((64, 112), (4, 7)) if quick else ((512, 896), (32, 56))
    feats, depth, k, pos = scene_batch(bundle, 1, 1, grid, size, 1)
    feats = np.broadcast_to(feats, (1, t, *feats.shape[2:]))
    depth = np.broadcast_to(depth, (1, t, *depth.shape[2:]))
    pos = np.broadcast_to(pos[:, :1], (1, t, 1, 3))
    scorer = Scorer(bundle, ScoreConfig(outputs="values"))
    held = held_objects(scorer.bundle, names=["solo cup"])
    dev = [jax.device_put(x) for x in (feats, depth, pos)]  # one copy each, no temporaries
    batch = scorer.batch(dev[0], dev[1], held, intrinsics=k, held_position=dev[2])
    args = (bundle, batch)
    program = jax.jit(score, static_argnames="config")  # the scorer's program
    compiled = program.lower(*args, config=scorer.config).compile()
    temp = compiled.memory_analysis().temp_size_in_bytes / 2**20
    # Baseline after inputs and compilation, with freed heap returned to the OS so that
    # reused memory shows up as growth; the first execution's peak above it is the working
    # memory the call allocates (nothing is cached from an earlier run).
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    before = rss_mib()
    peak = [before]
    done = threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], rss_mib())
            time.sleep(0.002)

    thread = threading.Thread(target=sample)
    thread.start()
    start = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    seconds = time.perf_counter() - start
    done.set()
    thread.join()
    inputs = sum(x.nbytes for x in dev) / 2**20
    print(
        json.dumps(
            dict(
                rss_delta_mib=peak[0] - before,
                xla_temp_mib=temp,
                inputs_mib=inputs,
                seconds=seconds,
            )
        )
    )


def section_grid(args, out):
    import jax

    from jaxrisk import ScoreConfig, Scorer, held_objects

    bundle = paper_bundle(args.quick)
    size, grid = ((48, 80), (3, 5)) if args.quick else ((128, 224), (8, 14))
    feats, depth, k, pos = scene_batch(bundle, 1, 1, grid, size, 1, seed=1)
    res, secs = {}, {}
    for resolution in ("grid", "pixel"):
        scorer = Scorer(bundle, ScoreConfig(outputs="images", resolution=resolution))
        held = held_objects(scorer.bundle, names=["solo cup"])

        def call(scorer=scorer, held=held):
            r = scorer(feats, depth, held, intrinsics=k, held_position=pos)
            return jax.block_until_ready(r)

        call()
        secs[resolution] = median_time(call, 2 if resolution == "pixel" else args.repeats)
        res[resolution] = call()
    ok = np.asarray(res["grid"].images.valid)
    diff = np.abs(np.asarray(res["grid"].images.risk) - np.asarray(res["pixel"].images.risk))[ok]
    out["grid_shape"] = f"{size[0]}x{size[1]} frame, {grid[0]}x{grid[1]} grid"
    out["grid_seconds"] = secs["grid"]
    out["pixel_seconds"] = secs["pixel"]
    out["pixel_over_grid_time"] = secs["pixel"] / secs["grid"]
    out["grid_vs_pixel_risk_mean_abs"] = float(diff.mean())
    out["grid_vs_pixel_risk_max_abs"] = float(diff.max())
    out["grid_vs_pixel_frame_value_abs"] = float(
        abs(np.asarray(res["grid"].frame_values) - np.asarray(res["pixel"].frame_values)).max()
    )


def report(out, args):
    import jax
    import torch

    rows = [
        (
            "machine",
            f"{cpu_name()}, {os.cpu_count()} cores; jax {jax.__version__} "
            f"({jax.default_backend()}), torch {torch.__version__}, float32 unless stated",
        )
    ]
    if "matmul_gflops_jax" in out:
        rows += [
            ("f32 matmul 2048³ (jnp.dot)", f"{out['matmul_gflops_jax']:.0f} GFLOP/s"),
            ("f32 matmul 2048³ (torch)", f"{out['matmul_gflops_torch']:.0f} GFLOP/s"),
        ]
    if "pairs_per_s_jax" in out:
        nom, exe = out["flops_per_pair_nominal"], out["flops_per_pair_executed"]
        frac = out["pairs_per_s_jax"] * nom / 1e9 / out.get("matmul_gflops_jax", float("nan"))
        rows += [
            (
                "likelihood model",
                f"{out['likelihood_config']}, {out['likelihood_pairs_per_call']} "
                f"pairs per call, {nom / 1e6:.2f} MFLOP/pair nominal, {exe / 1e6:.2f} executed",
            ),
            (
                "pairs/s JAX f32",
                f"{out['pairs_per_s_jax']:.0f}  (compile {out['likelihood_compile_s_f32']:.1f} s)",
            ),
            ("pairs/s PyTorch f32", f"{out['pairs_per_s_torch']:.0f}"),
            ("JAX / PyTorch f32", f"{out['jax_vs_torch_f32']:.2f}x  (target ≥ 1.3x)"),
            (
                "JAX f32 vs matmul rate",
                f"{100 * frac:.0f}% of jnp.dot 2048³ (nominal FLOPs; target ≥ 70%)",
            ),
            ("JAX f32 max |Δctrl| vs PyTorch", f"{out['jax_f32_max_abs_err_vs_torch']:.1e}"),
            (
                "pairs/s JAX bf16 matmuls",
                f"{out['pairs_per_s_jax_bf16']:.0f}  "
                f"({out['pairs_per_s_jax_bf16'] / out['pairs_per_s_jax']:.2f}x f32; |Δctrl| max "
                f"{out['bf16_max_abs_err_vs_f32']:.1e}, "
                f"mean {out['bf16_mean_abs_err_vs_f32']:.1e})",
            ),
        ]
    if "scorer_shape" in out:
        for m in (1, 6):
            for o in ("images", "values"):
                rows.append(
                    (
                        f"scorer m={m} {o}",
                        f"{out[f'scorer_m{m}_{o}_frames_per_s']:.3f} frames/s "
                        f"(compile {out[f'scorer_m{m}_{o}_compile_s']:.1f} s)",
                    )
                )
        rows.append(
            ("scorer shape", out["scorer_shape"] + ", random paper() weights, 338 categories × 5")
        )
    if "memory_t50_rss_delta_mib" in out:
        for t in (50, 400):
            rows.append(
                (
                    f"values-only t={t} working memory",
                    f"{out[f'memory_t{t}_rss_delta_mib']:.0f} MiB peak RSS above inputs "
                    f"(XLA temp {out[f'memory_t{t}_xla_temp_mib']:.0f} MiB; inputs "
                    f"{out[f'memory_t{t}_inputs_mib']:.0f} MiB; "
                    f"{out[f'memory_t{t}_seconds']:.0f} s)",
                )
            )
        rows.append(
            (
                "t=400 / t=50 working memory",
                f"{out['memory_t400_rss_delta_mib'] / out['memory_t50_rss_delta_mib']:.2f} "
                "(target ≤ 1.2)",
            )
        )
    if "grid_seconds" in out:
        rows += [
            ("grid vs per-pixel", out["grid_shape"]),
            (
                "  time grid / pixel",
                f"{out['grid_seconds']:.3f} s / {out['pixel_seconds']:.2f} s "
                f"= {out['pixel_over_grid_time']:.0f}x faster",
            ),
            (
                "  |Δrisk| over valid pixels",
                f"mean {out['grid_vs_pixel_risk_mean_abs']:.4f}, "
                f"max {out['grid_vs_pixel_risk_max_abs']:.4f}; |Δframe value| "
                f"{out['grid_vs_pixel_frame_value_abs']:.4f}",
            ),
        ]
    width = max(len(r[0]) for r in rows)
    print("\n".join(f"{a:<{width}} | {b}" for a, b in rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="tiny shapes: check the script runs")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--sections", default="matmul,likelihood,scorer,memory,grid")
    p.add_argument("--json", help="also write the raw numbers here")
    p.add_argument("--memory-child", type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.memory_child:
        memory_child(args.memory_child, args.quick)
        return
    out = {}
    sections = dict(
        matmul=section_matmul,
        likelihood=section_likelihood,
        scorer=section_scorer,
        memory=section_memory,
        grid=section_grid,
    )
    for name in args.sections.split(","):
        start = time.perf_counter()
        sections[name](args, out)
        print(f"[{name} done in {time.perf_counter() - start:.0f} s]", file=sys.stderr, flush=True)
    report(out, args)


if __name__ == "__main__":
    main()
