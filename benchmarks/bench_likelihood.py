"""The likelihood network against the machine's matmul rates and the original module.

One child process per checkout measures, in interleaved rounds (the host's speed drifts
more than the differences measured): ``jnp.dot`` 2048³ in float32 and in bfloat16 with
float32 accumulation (the machine's reference rates: the best of 3 calls back to back in
each round), ``paper()`` RiskField inference on
4096 (held, scene) pairs in float32 and bfloat16 (the scorer's way: chunks of
``--chunk`` pairs, weights prepared once), and the PyTorch module of the original
architecture with the same weights in float32 and under ``torch.autocast`` (bfloat16).
Medians of ``--rounds`` rounds (the % of a dot rate: the median of each round's ratio);
compilation is timed separately. Where the CPU has no bfloat16 units (emulated: torch's
bfloat16 matmuls then run at ~1 GFLOP/s) the autocast column is skipped (NaN).

    python benchmarks/bench_likelihood.py                    # this checkout
    git worktree add /tmp/base <commit>
    python benchmarks/bench_likelihood.py --ab /tmp/base     # before → after, alternating

Accuracy: max and mean |Δctrl| of bfloat16 against float32 (JAX, and torch autocast
against torch float32), and JAX float32 against torch float32.
"""

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

CHILD = r"""
import json, sys, time
sys.path[:0] = [ROOT + "/benchmarks"]
import numpy as np
import jax, jax.numpy as jnp
import torch
from flax import nnx
from jaxrisk.core.chunking import chunked
from jaxrisk.core.likelihood import RiskField, RiskFieldConfig
from bench_core import cpu_name, flops_per_pair, torch_reference
twin_of = torch_reference().twin_of
from jaxrisk.core.hardware import native_bfloat16

cfg = RiskFieldConfig.tiny(64) if QUICK else RiskFieldConfig.paper()
pairs = 512 if QUICK else 4096
model = RiskField(cfg, rngs=nnx.Rngs(0))
rng = np.random.default_rng(0)
unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)
held = jnp.asarray(unit(rng.normal(size=(1, cfg.features))), jnp.float32)
scene = jnp.asarray(unit(rng.normal(size=(pairs, cfg.features))), jnp.float32)
graphdef, params = nnx.split(model, nnx.Param)

def program(dtype):
    arg = model.inference_weights(dtype)  # kernels prepared once, as the scorer does
    def run(w, h, s):
        net = nnx.merge(graphdef, params)
        return chunked(lambda x: net.cross(h, x, matmul_dtype=dtype, weights=w)[0], s, CHUNK)
    start = time.perf_counter()
    compiled = jax.jit(run).lower(arg, held, scene).compile()
    return compiled, arg, time.perf_counter() - start

out = {"config": f"{'tiny(64)' if QUICK else 'paper()'} c={cfg.features}", "pairs": pairs}
fns = {}
x32 = jnp.asarray(rng.normal(size=(2048, 2048)), jnp.float32)
x16 = x32.astype(jnp.bfloat16)
dot32 = jax.jit(jnp.dot)
dot16 = jax.jit(lambda a, b: jnp.dot(a, b, preferred_element_type=jnp.float32))
def best_of_3(f):  # the reference rates are the machine's best: 3 calls back to back
    def run():
        ts = []
        for _ in range(3):
            start = time.perf_counter()
            f()
            ts.append(time.perf_counter() - start)
        return min(ts)
    return run
fns["dot_f32"] = best_of_3(lambda: dot32(x32, x32).block_until_ready())
fns["dot_bf16"] = best_of_3(lambda: dot16(x16, x16).block_until_ready())
ctrl = {}
for name, dtype in (("jax_f32", "float32"), ("jax_bf16", "bfloat16")):
    compiled, arg, secs = program(dtype)
    out[f"compile_s_{name}"] = secs
    ctrl[name] = np.asarray(compiled(arg, held, scene))
    fns[name] = lambda c=compiled, a=arg: c(a, held, scene).block_until_ready()
net = twin_of(model)
t_held = torch.from_numpy(np.broadcast_to(np.asarray(held), (pairs, cfg.features)).copy())
t_scene = torch.from_numpy(np.asarray(scene).copy())

def torch_f32():
    with torch.inference_mode():
        return net(t_held, t_scene)

def torch_bf16():
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        return net(t_held, t_scene)

ctrl["torch_f32"] = torch_f32().float().numpy()
fns["torch_f32"] = torch_f32
# where bfloat16 is emulated torch's matmuls run at ~1 GFLOP/s (AVX2 EPYC): minutes per call
AUTOCAST = native_bfloat16("cpu") is not False
if AUTOCAST:
    ctrl["torch_bf16"] = torch_bf16().float().numpy()
    fns["torch_bf16"] = torch_bf16
out["machine"] = cpu_name()
times = {k: [] for k in fns}
for fn in fns.values():
    fn()
for _ in range(ROUNDS):
    for k, fn in fns.items():
        start = time.perf_counter()
        best = fn()
        times[k].append(best if k.startswith("dot") else time.perf_counter() - start)
secs = {k: float(np.median(v)) for k, v in times.items()}
flops = flops_per_pair(cfg)[1]
out["gflops_dot_f32"] = 2 * 2048**3 / secs["dot_f32"] / 1e9
out["gflops_dot_bf16"] = 2 * 2048**3 / secs["dot_bf16"] / 1e9
# % of the dot rate: the median of each round's ratio (the host drifts between rounds)
for k, ref in (("jax_f32", "dot_f32"), ("jax_bf16", "dot_bf16")):
    ratios = [pairs * flops / t / (2 * 2048**3 / r) for t, r in zip(times[k], times[ref])]
    out[f"pct_of_dot_{k}"] = 100 * float(np.median(ratios))
for k in ("jax_f32", "jax_bf16", "torch_f32", "torch_bf16"):
    out[f"pairs_per_s_{k}"] = pairs / secs[k] if k in secs else float("nan")
    out[f"gflops_{k}"] = pairs * flops / secs[k] / 1e9 if k in secs else float("nan")
diff = lambda a, b: (float(np.abs(a - b).max()), float(np.abs(a - b).mean()))
out["err_jax_f32_vs_torch_f32"] = diff(ctrl["jax_f32"], ctrl["torch_f32"])
out["err_jax_bf16_vs_jax_f32"] = diff(ctrl["jax_bf16"], ctrl["jax_f32"])
out["err_torch_bf16_vs_torch_f32"] = (
    diff(ctrl["torch_bf16"], ctrl["torch_f32"]) if AUTOCAST else (float("nan"),) * 2
)
print(json.dumps(out))
"""


def child(root: str, quick: bool, rounds: int, chunk: int) -> dict:
    src = f"ROOT = {root!r}\nQUICK = {quick}\nROUNDS = {rounds}\nCHUNK = {chunk}\n" + CHILD
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    res = subprocess.run(
        [sys.executable, "-c", src], capture_output=True, text=True, env=env, check=False
    )
    if res.returncode:
        sys.exit(f"error: the benchmark child for {root} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--ab", metavar="OTHER_CHECKOUT", help="compare with another checkout")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds per child")
    p.add_argument("--runs", type=int, default=1, help="children per checkout (alternating)")
    p.add_argument("--chunk", type=int, default=512, help="pairs per network call")
    p.add_argument("--quick", action="store_true", help="tiny shapes: check the script runs")
    args = p.parse_args()
    here = os.path.dirname(HERE)
    roots = {"this": here} if not args.ab else {"A (other)": os.path.abspath(args.ab), "B": here}
    first = True
    print(
        "| checkout | dot f32 | dot bf16 | JAX f32 pairs/s (% of f32 dot) | "
        "JAX bf16 pairs/s (% of bf16 dot) | torch f32 | torch bf16 autocast | "
        "JAX/torch f32 | JAX/torch bf16 | bf16 vs f32 max / mean |Δctrl| |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for _ in range(args.runs):
        for name, root in roots.items():
            r = child(root, args.quick, args.rounds, args.chunk)
            if first:
                print(f"<!-- machine: {r['machine']}; NaN: torch autocast skipped -->")
                first = False
            e = r["err_jax_bf16_vs_jax_f32"]
            print(
                f"| {name} | {r['gflops_dot_f32']:.0f} GFLOP/s | {r['gflops_dot_bf16']:.0f} "
                f"GFLOP/s | {r['pairs_per_s_jax_f32']:.0f} "
                f"({r['pct_of_dot_jax_f32']:.0f} %) | "
                f"{r['pairs_per_s_jax_bf16']:.0f} "
                f"({r['pct_of_dot_jax_bf16']:.0f} %) | "
                f"{r['pairs_per_s_torch_f32']:.0f} | {r['pairs_per_s_torch_bf16']:.0f} | "
                f"{r['pairs_per_s_jax_f32'] / r['pairs_per_s_torch_f32']:.2f}× | "
                f"{r['pairs_per_s_jax_bf16'] / r['pairs_per_s_torch_bf16']:.2f}× | "
                f"{e[0]:.1e} / {e[1]:.1e} |",
                flush=True,
            )
            print(
                f"<!-- {name}: {r['config']}, {r['pairs']} pairs; compile f32 "
                f"{r['compile_s_jax_f32']:.1f} s, bf16 {r['compile_s_jax_bf16']:.1f} s; "
                f"JAX f32 vs torch f32 max {r['err_jax_f32_vs_torch_f32'][0]:.1e}; torch "
                f"autocast vs torch f32 max / mean {r['err_torch_bf16_vs_torch_f32'][0]:.1e} / "
                f"{r['err_torch_bf16_vs_torch_f32'][1]:.1e} -->",
                flush=True,
            )


if __name__ == "__main__":
    main()
