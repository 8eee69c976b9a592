"""Planning on imagined frames at control rate: replans/s and where the time goes.

The demo's table (six objects, a held cup of water) with one more object moving across the
carry (the world-model demo's speaker, carried by a second arm), the embedded trained
bundle, the synthetic world's camera (96 × 128 depth, 12 × 16 feature cells),
``jaxrisk.plan.imagined.IMAGINED_CONFIG`` (cells as points, the centroid likelihood, P99
per frame), float32. MPPI with N = 256 candidates × T = 8 steps, 1–3 iterations per
replan, warm (compilation timed apart).

Three ways to imagine and score:

- ``hidden``: :func:`jaxrisk.world.world_model` as the planner uses it — the held object is
  not drawn, so a step's frame is the scene's own motion and the same for every candidate:
  vmapped over candidates, each step's frame is imagined and its cells' likelihood computed
  once per iteration, and each candidate costs its distances and posterior only;
- ``shown``: ``show_held=True`` — the held object drawn (its pixels invalid), so every
  candidate has frames of its own, as a learned world model conditioned on the actions
  gives them: N × T frames imagined and scored per iteration;
- ``shown, shortlist``: the same with ``ScoreConfig(search="shortlist")`` (each frame's
  cells searched against its own shortlist of centroids);
- ``…, α-balls``: with the closed-loop protocol's clearance term (weight 1,000, α = 0.1,
  4 cm margin): every imagined frame's α-ball radii and each step's clearance, from the
  same cell fields as the value (one search per frame; held object shown: 1 iteration).

Columns: replans/s (the target: ≥ 10 at N = 256, T = 8); per iteration the time to imagine
the N × T frames (vmapped over candidates, as in the planner), to score them given the
frames, and the rest (sampling, the update: the iteration less both); candidate frames
scored per second.

    python benchmarks/bench_imagined.py           # ~2 min on 2 cores
    python benchmarks/bench_imagined.py --quick   # small shapes, a smoke run of the script
"""

import dataclasses
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from bench_core import cpu_name, quick_args  # noqa: E402
from bench_map import timed  # noqa: E402


def loop_setup():
    """The demo loop's scene (:func:`jaxrisk.world.demo_loop.loop_scene`), the embedded
    bundle and the planning params of the benchmark."""
    import jax.numpy as jnp

    import jaxrisk
    from jaxrisk.core.stages import centroid_curves
    from jaxrisk.plan import ImaginedParams
    from jaxrisk.plan.imagined import IMAGINED_CONFIG
    from jaxrisk.world import Camera, SceneState, World, demo
    from jaxrisk.world.demo_loop import loop_scene

    world = World()
    bundle = jaxrisk.default_bundle()
    boxes, velocity = loop_scene(world)
    camera = Camera.of(world)
    held = jaxrisk.held_objects(bundle, [demo.HELD])
    params = ImaginedParams(
        bundle,
        held,
        SceneState.of(world, boxes, held=0, velocity=velocity),
        jnp.asarray(demo.GOAL, jnp.float32),
        jnp.asarray(camera.intrinsics),
        centroid_curves(bundle, held, IMAGINED_CONFIG),
    )
    return camera, params


def main():
    args = quick_args(__doc__)
    import jax
    import jax.numpy as jnp

    from jaxrisk.plan import MPPI, ImaginedCost, Problem, imagined_problem, integrator
    from jaxrisk.plan.imagined import IMAGINED_CONFIG, step_limit
    from jaxrisk.world import world_model

    camera, params = loop_setup()
    n, horizon = (32, 4) if args.quick else (256, 8)
    iterations = (1,) if args.quick else (1, 2, 3)
    step = 0.03
    goal = np.asarray(params.goal)
    start = np.asarray(params.scene.center[0])
    direction = (goal - start) / np.linalg.norm(goal - start)
    u0 = jnp.tile(jnp.asarray(step * direction, jnp.float32), (horizon, 1))
    x0 = params.scene.center[0]
    noise = jax.random.normal(jax.random.key(1), (n, horizon, 2)) * 0.01
    candidates = u0[None] + noise

    device = jax.devices()[0]
    print(f"device: {device.platform} ({device.device_kind}); CPU: {cpu_name()}; "
          f"jax {jax.__version__}, float32; N = {n}, T = {horizon}")  # fmt: skip
    # the planner's own work per iteration: MPPI on a cost that reads no frames
    bare = Problem(lambda p, x, u: jnp.sum(u**2), integrator(1.0), step_limit(step))
    bare_plan = jax.jit(MPPI(samples=n, iterations=1, noise=0.01).plan)
    _, t_update = timed(
        lambda: jax.block_until_ready(bare_plan(bare, params, x0, u0, jax.random.key(0)).controls),
        args.repeats,
    )
    rows, split = [], []
    settings = (
        (False, "exact", False),
        (True, "exact", False),
        (True, "shortlist", False),
        (False, "exact", True),
        (True, "exact", True),
    )
    for shown, search, balls in settings:
        name = ("shown" if shown else "hidden") + (", shortlist" if search != "exact" else "")
        name += ", α-balls" if balls else ""
        model = world_model(camera, show_held=shown)
        config = dataclasses.replace(IMAGINED_CONFIG, search=search)
        terms = dict(clearance_weight=1000.0, alpha=0.1, margin=0.04) if balls else {}
        problem = imagined_problem(model, config, max_step=step, **terms)
        each = jax.vmap(lambda u, model=model: model(params.scene, u))
        frames = jax.jit(each)(candidates)
        # timed as the planner runs it: summed in the program, so frames the candidates
        # share are imagined once, as in the plan, not copied out N times
        imagine = jax.jit(lambda u, each=each: sum(jnp.sum(x) for x in each(u)))
        given = ImaginedCost(lambda frames, u: frames, config, **terms)  # the score part alone

        def scored(frames, shown=shown, given=given):
            def one(f, d, p, u):
                out = given.values(dataclasses.replace(params, scene=(f, d, p)), u)
                return out["value"] + jnp.sum(out.get("clearance", 0.0))

            axis = 0 if shown else None  # hidden: one frame per step, shared
            return jax.vmap(one, in_axes=(axis, axis, 0, 0))(*frames, candidates)

        if not shown:
            frames = (frames[0][0], frames[1][0], frames[2])
        score = jax.jit(scored)
        _, t_imagine = timed(lambda i=imagine: jax.block_until_ready(i(candidates)), args.repeats)
        _, t_score = timed(lambda f=frames, s=score: jax.block_until_ready(s(f)), args.repeats)
        split.append((name, t_imagine, t_score, t_update))
        for it in iterations if not (balls and shown) else iterations[:1]:
            plan = jax.jit(MPPI(samples=n, iterations=it, noise=0.01, decay=1.0).plan)
            keys = iter(range(1000))

            def replan(plan=plan, keys=keys, problem=problem):
                out = plan(problem, params, x0, u0, jax.random.key(next(keys)))
                jax.block_until_ready(out.controls)

            compile_s, t_plan = timed(replan, args.repeats)
            rows.append((name, it, compile_s, t_plan, n * horizon * it / t_plan))

    print(f"{'world model':<25} {'iterations':>10} {'compile s':>9} {'replan ms':>9} "
          f"{'replans/s':>9} {'frames/s':>9}")  # fmt: skip
    for name, it, compile_s, t_plan, fps in rows:
        print(f"{name:<25} {it:>10} {compile_s:>9.1f} {1e3 * t_plan:>9.1f} "
              f"{1 / t_plan:>9.1f} {fps:>9.0f}")  # fmt: skip
    print("\nper iteration, each part alone (the plan's program fuses them: its time differs)")
    print(f"{'world model':<25} {'imagine ms':>10} {'score ms':>9} {'update ms':>9}")
    for name, t_imagine, t_score, t_update in split:
        print(f"{name:<25} {1e3 * t_imagine:>10.1f} {1e3 * t_score:>9.1f} {1e3 * t_update:>9.1f}")


if __name__ == "__main__":
    main()
