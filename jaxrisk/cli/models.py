"""What ``jaxrisk score`` builds from its options: the bundle, the backbone scorer, held objects."""

import sys
import time

import numpy as np


def bundle_from_args(path: str | None):
    from jaxrisk.io.bundles import load_bundle
    from jaxrisk.world.shipped import default_bundle

    """The bundle at ``path``, else the embedded default."""
    return load_bundle(path) if path else default_bundle()


def held_from_args(args, rgbd):
    from jaxrisk.io.inputs import read_image, read_mask

    if len(args.held_image) != len(args.held_mask):
        raise ValueError("give one --held-mask per --held-image")
    if not args.held_image:
        return rgbd.scorer.held(names=args.held or ["solo cup"])
    images = np.stack([read_image(p) for p in args.held_image])
    masks = np.stack([read_mask(p) for p in args.held_mask])
    if args.held is not None and len(args.held) != len(images):
        raise ValueError("give one --held name per --held-image, or none")
    return rgbd.held(images, masks, names=args.held)


def rgbd_from_args(args):
    from jaxrisk.backbone.dense import DenseConfig
    from jaxrisk.backbone.model import DINOv3
    from jaxrisk.backbone.rgbd import RGBDScorer
    from jaxrisk.core.config import ScoreConfig
    from jaxrisk.core.nn import parameter_count

    start = time.perf_counter()
    backbone = DINOv3.from_pretrained(args.backbone)
    print(
        f"backbone {args.backbone}: c = {backbone.config.hidden_size}, "
        f"{backbone.config.num_hidden_layers} layers, {parameter_count(backbone):,} parameters "
        f"(loaded in {time.perf_counter() - start:.1f} s)",
        file=sys.stderr,
    )
    cfg = ScoreConfig(distance=args.distance, outputs="images" if args.images else "values")
    dense = DenseConfig(
        target_height=args.height, stride=args.stride, matmul_dtype=args.matmul_dtype
    )
    return RGBDScorer(backbone, bundle_from_args(args.bundle), cfg, dense)
