"""DINOv3 backbone throughput: JAX vs transformers' PyTorch DINOv3ViTModel, same weights.

Everything runs in this process: a random-weight PyTorch model is written with
``save_pretrained`` and loaded by ``jaxrisk.backbone.DINOv3.from_pretrained``, so both
frameworks run identical float32 weights. Compilation is timed separately; the timed calls
are warmed up and interleaved (torch, JAX f32, JAX bf16, torch, ...) so the machine's speed
drift hits all of them alike; the median of ``--repeats`` rounds is reported.

    python benchmarks/bench_backbone.py            # ViT-S/16 and ViT-L/16, 224² and 512×896
    python benchmarks/bench_backbone.py --quick    # ViT-S only, smoke run

Sections:
  backbone    images/s, JAX f32 vs PyTorch f32 and JAX bf16-matmul vs PyTorch under
              torch.autocast (bfloat16), with each one's max per-token relative error
              against PyTorch f32
  end_to_end  RGB [b,t,512,896,3] + depth → frame values (ViT-S + small() likelihood,
              ViT-L + paper()), stride 16, and the shift trick at stride 8 and 4 for ViT-S:
              its cost and how much it changes features, risk images and frame values
              (random weights: indicative only)
"""

import argparse
import os
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from bench_core import cpu_name  # noqa: E402  (this folder is on sys.path when run as a script)


def interleaved(fns: dict, repeats: int) -> dict:
    """Median seconds per call of each function, timed in alternating rounds."""
    for fn in fns.values():
        fn()  # warm up
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - start)
    return {k: float(np.median(v)) for k, v in times.items()}


def torch_dinov3(cfg, seed: int = 0):
    import torch
    import transformers

    torch.manual_seed(seed)
    model = transformers.DINOv3ViTModel(transformers.DINOv3ViTConfig(**cfg.to_hf())).eval()
    with torch.no_grad():  # off-init values for LayerScale and norms, as trained weights have
        for name, p in model.named_parameters():
            if "lambda1" in name:
                p.copy_(0.1 + 0.05 * torch.rand_like(p))
    return model


def section_backbone(args, rows):
    import jax
    import torch
    from flax import nnx

    from jaxrisk.backbone import DINOv3, DINOv3Config
    from jaxrisk.core.hardware import native_bfloat16
    from jaxrisk.core.nn import Network, cast_kernels

    vits16, vitl16 = DINOv3Config.vits16(), DINOv3Config.vitl16()
    cases = [("ViT-S/16", vits16, (224, 224), 8), ("ViT-S/16", vits16, (512, 896), 1)]
    if not args.quick:
        cases += [("ViT-L/16", vitl16, (224, 224), 4), ("ViT-L/16", vitl16, (512, 896), 1)]
    for name, cfg, (height, width), b in cases:
        tm = torch_dinov3(cfg)
        with tempfile.TemporaryDirectory() as d:
            tm.save_pretrained(d)
            model = DINOv3.from_pretrained(d)
        x = np.random.default_rng(0).normal(size=(b, 3, height, width)).astype(np.float32)
        xt = torch.from_numpy(x)
        with torch.inference_mode():
            ref = tm(pixel_values=xt).last_hidden_state.numpy()
        fns, compile_s, err = {}, {}, {}
        for dtype in ("float32", "bfloat16"):
            # as RGBDScorer runs it: bfloat16 kernels cast once, outside the program
            net = (
                Network.of(model) if dtype == "float32" else cast_kernels(Network.of(model), dtype)
            )
            graphdef, state = net.graphdef, net.params
            fn = jax.jit(lambda s, x, g=graphdef, d=dtype: nnx.merge(g, s)(x, matmul_dtype=d))
            start = time.perf_counter()
            compiled = fn.lower(state, x).compile()
            compile_s[dtype] = time.perf_counter() - start
            out = np.asarray(compiled(state, x))
            rel = np.linalg.norm(out - ref, axis=-1) / np.linalg.norm(ref, axis=-1)
            err[dtype] = float(rel.max())
            fns[dtype] = lambda c=compiled, s=state, x=x: c(s, x).block_until_ready()

        def torch_call(tm=tm, xt=xt):
            with torch.inference_mode():
                tm(pixel_values=xt)

        def torch_bf16(tm=tm, xt=xt):
            with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
                return tm(pixel_values=xt).last_hidden_state

        fns["torch"] = torch_call
        # torch's emulated bfloat16 matmuls run at ~1 GFLOP/s (AVX2 EPYC): minutes per call
        autocast = native_bfloat16("cpu") is not False
        if autocast:
            fns["torch_bf16"] = torch_bf16
            auto = torch_bf16().float().numpy()
            err["torch_bf16"] = float(
                (np.linalg.norm(auto - ref, axis=-1) / np.linalg.norm(ref, axis=-1)).max()
            )
        secs = interleaved(fns, args.repeats)
        ips = {k: b / v for k, v in secs.items()}
        pt16 = (
            f"{ips['torch_bf16']:.3g} | {ips['bfloat16']:.3g} | "
            f"{ips['bfloat16'] / ips['torch_bf16']:.2f}×"
            if autocast
            else f"skipped (emulated) | {ips['bfloat16']:.3g} | n/a"
        )
        pt_err = f"{err['torch_bf16']:.1e}" if autocast else "n/a"
        rows.append(
            f"| {name} | {height}×{width} | {b} | {ips['torch']:.3g} | {ips['float32']:.3g} | "
            f"{ips['float32'] / ips['torch']:.2f}× | {pt16} | "
            f"{compile_s['float32']:.1f} | {err['float32']:.1e} | {err['bfloat16']:.1e} | "
            f"{pt_err} |"
        )
        print(rows[-1], flush=True)
        del tm, model, fns


def _scene(height: int, width: int, t: int, seed: int = 0):
    """Synthetic RGB-D frames: coloured boxes on a table plane, camera looking down."""
    rng = np.random.default_rng(seed)
    rgb = np.full((t, height, width, 3), 170, np.uint8)
    depth = np.full((t, height, width), 1.0, np.float32)
    for _ in range(8):
        y, x = rng.integers(0, height - 80), rng.integers(0, width - 120)
        hh, ww = rng.integers(40, 80), rng.integers(60, 120)
        rgb[:, y : y + hh, x : x + ww] = rng.integers(0, 256, 3)
        depth[:, y : y + hh, x : x + ww] = rng.uniform(0.8, 0.95)
    rgb = np.clip(rgb + rng.normal(0, 8, rgb.shape), 0, 255).astype(np.uint8)
    return rgb[None], depth[None]


def section_end_to_end(args, rows, shift_rows):
    import jax
    import torch  # noqa: F401  (transformers needs it for the random weights)

    from jaxrisk import RiskFieldConfig, ScoreConfig, held_objects, random_bundle
    from jaxrisk.backbone import DINOv3, DINOv3Config
    from jaxrisk.backbone.dense import DenseConfig
    from jaxrisk.backbone.rgbd import RGBDScorer
    from jaxrisk.storage.shipped import categories

    height, width = (256, 448) if args.quick else (512, 896)
    t = 2
    rgb, depth = _scene(height, width, t)
    cases = [("ViT-S/16", DINOv3Config.vits16(), RiskFieldConfig.small(384), (16, 8, 4))]
    if not args.quick:
        cases.append(("ViT-L/16", DINOv3Config.vitl16(), RiskFieldConfig.paper(), (16,)))
    for name, cfg, likelihood, strides in cases:
        tm = torch_dinov3(cfg)
        with tempfile.TemporaryDirectory() as d:
            tm.save_pretrained(d)
            backbone = DINOv3.from_pretrained(d)
        del tm
        bundle = random_bundle(likelihood, categories(), seed=0)
        results = {}
        for stride in strides:
            rgbd = RGBDScorer(
                backbone,
                bundle,
                ScoreConfig(distance="depth", outputs="images"),
                DenseConfig(stride=stride, images_per_chunk=2),
            )
            held = held_objects(rgbd.scorer.bundle, names=["solo cup"])
            start = time.perf_counter()
            result = rgbd(rgb, depth, held)
            jax.block_until_ready(result)
            first = time.perf_counter() - start
            secs = interleaved(
                {"call": lambda r=rgbd, h=held: jax.block_until_ready(r(rgb, depth, h))},
                max(1, args.repeats - 1),
            )["call"]
            grid = rgbd.grid_shape(height, width)
            rows.append(
                f"| {name} + {likelihood.features}-d likelihood | {height}×{width} | {stride} | "
                f"{grid[0]}×{grid[1]} | {t / secs:.3g} | {first - secs:.1f} |"
            )
            print(rows[-1], flush=True)
            results[stride] = (np.asarray(rgbd.features(rgb)), result)
        if len(strides) > 1:
            base_feat, base = results[16]
            for stride in strides[1:]:
                feat, res = results[stride]
                up = np.repeat(np.repeat(base_feat, 16 // stride, 2), 16 // stride, 3)
                cos = float(np.mean(np.sum(up * feat, -1)))
                drisk = np.abs(np.asarray(res.images.risk) - np.asarray(base.images.risk))
                dval = np.abs(np.asarray(res.frame_values) - np.asarray(base.frame_values))
                shift_rows.append(
                    f"| {name} | 16 → {stride} | {cos:.4f} | {drisk.mean():.4f} | "
                    f"{drisk.max():.4f} | {dval.max():.4f} |"
                )


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sections", default="backbone,end_to_end")
    args = p.parse_args()
    import jax
    import torch

    print(
        f"machine: {cpu_name()}, {os.cpu_count()} cores; jax {jax.__version__} "
        f"({jax.devices()[0].platform}), torch {torch.__version__} "
        f"({torch.get_num_threads()} threads); float32 inputs"
    )
    sections = args.sections.split(",")
    if "backbone" in sections:
        rows = [
            "| model | image | batch | PyTorch f32 img/s | JAX f32 img/s | JAX/PT f32 | "
            "PyTorch bf16 autocast img/s | JAX bf16 img/s | JAX/PT bf16 | JAX compile s | "
            "rel err f32 | rel err bf16 | rel err PT autocast |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        print("\n".join(rows), flush=True)
        section_backbone(args, rows)
    if "end_to_end" in sections:
        rows = [
            "| pipeline | rgb | stride | feature grid | frames/s | compile s |",
            "|---|---|---|---|---|---|",
        ]
        shift_rows = [
            "| backbone | stride | mean cos(upsampled stride-16, finer) | mean |Δrisk| | "
            "max |Δrisk| | max |Δ frame value| |",
            "|---|---|---|---|---|---|",
        ]
        print("\n".join(rows), flush=True)
        section_end_to_end(args, rows, shift_rows)
        print("\nshift trick: what it changes (random weights, indicative only)")
        print("\n".join(shift_rows))


if __name__ == "__main__":
    main()
