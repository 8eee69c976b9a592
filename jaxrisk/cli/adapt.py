"""Adapt a bundle to new demonstrations in seconds, keeping what it knew.

    jaxrisk adapt --bundle B --recordings new1.npz new2/ --out B2 [--ratings ratings.csv]
        [--epochs 40 --anchor 1e-3 --replay 1 --lr 1e-3 --seed 0] [--overwrite]

The likelihood continues from B's weights on the new recordings' Bézier-CDF targets (the
same pipeline and target as B's training), mixing in B's replay sample of its own training
pairs and anchored to B's weights. Categories the bundle does not know enter the object LUT
(k-means centroids of their views) and, with ``--ratings``, the risk LUT (the rows naming a
new category; without it their pairs stay unrated, P(safe) 0.5). Prints the new rows' fit
before → after, the drift on B's held-out rows, and the time.
"""

import argparse

from jaxrisk.train.adapt_config import AdaptConfig


def add_arguments(p: argparse.ArgumentParser) -> None:
    from jaxrisk.cli.help import non_negative_float, non_negative_int, positive_float, positive_int

    p.add_argument("--bundle", required=True, help="the trained bundle to adapt")
    p.add_argument(
        "--recordings",
        nargs="+",
        required=True,
        metavar="PATH",
        help="the new demonstrations: .npz files, folders, quoted glob patterns or a folder "
        "of recordings (a dataset root)",
    )
    p.add_argument("--out", required=True, help="bundle to write (may be --bundle itself)")
    p.add_argument("--ratings", help="ratings CSV for the pairs of categories new to the bundle")
    d = AdaptConfig()
    p.add_argument("--epochs", type=positive_int, default=d.epochs, help="passes over the new rows")
    p.add_argument("--batch-size", type=positive_int, default=d.batch_size, help="rows per step")
    p.add_argument("--lr", type=positive_float, default=d.learning_rate, help="peak learning rate")
    p.add_argument(
        "--anchor",
        type=non_negative_float,
        default=d.anchor,
        help="L2-SP pull towards the bundle's weights (0: none)",
    )
    p.add_argument(
        "--replay",
        type=non_negative_float,
        default=d.replay,
        help="replayed training rows per new row (0: none)",
    )
    p.add_argument("--seed", type=non_negative_int, default=d.seed, help="dropout and order seed")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument(
        "--calibrate-prior",
        action="store_true",
        help="update the risk LUT by every demonstration's closest approaches, the bundle's "
        "and the new ones (docs/training.md, 'The prior learned from demonstrations')",
    )


def run(args: argparse.Namespace) -> int:
    """Adapt and save; print the report. Errors propagate (the CLI prints them)."""
    import os

    from jaxrisk.prior.calibration import (
        CALIBRATION_FILE,
        read_approaches,
        read_calibration,
    )
    from jaxrisk.readers.recording import read_recording
    from jaxrisk.storage.bundles import bundle_prior, extra_files, load_bundle, save_bundle
    from jaxrisk.storage.shipped import check_bundle_output
    from jaxrisk.train.adapt_bundle import adapt_bundle
    from jaxrisk.train.replay import read_replay

    same = os.path.realpath(args.out) == os.path.realpath(args.bundle)
    check_bundle_output(args.out, args.overwrite or same)
    cfg = AdaptConfig(
        epochs=args.epochs,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        anchor=args.anchor,
        replay=args.replay,
        seed=args.seed,
    )
    bundle = load_bundle(args.bundle)
    replay, held_out = read_replay(args.bundle)
    if replay is None and cfg.replay > 0:
        print(
            f"warning: {args.bundle} has no replay sample (replay.npz): adapting with the "
            "anchor alone",
            flush=True,
        )
    from jaxrisk.readers.datasets import expand_inputs

    recs = [read_recording(path) for _, path in expand_inputs(args.recordings, "--recordings")]
    adapted, r = adapt_bundle(
        bundle,
        recs,
        replay=replay,
        held_out=held_out,
        ratings=args.ratings,
        cfg=cfg,
        approaches=read_approaches(args.bundle),
        calibration=read_calibration(args.bundle),
        calibrate_prior=args.calibrate_prior,
    )
    drop = (CALIBRATION_FILE,) if args.calibrate_prior else ()
    files = {**extra_files(args.bundle, drop=drop), **r.pop("prior_files")}
    save_bundle(args.out, adapted, overwrite=True, prior=bundle_prior(args.bundle), files=files)
    fmt = lambda v: "-" if v is None else f"{v:.4g}"  # noqa: E731
    print(f"new rows (from {r['recordings']} recordings)  {r['new_rows']}")
    replayed = min(r["replay_rows"], round(cfg.replay * r["new_rows"]))
    print(f"replayed rows per epoch             {replayed}")
    before, after = fmt(r["new_mse_before"]), fmt(r["new_mse_after"])
    print(f"new rows' MSE                       {before} → {after}")
    print(
        f"held-out rows' MSE (drift)          {fmt(r['held_out_mse_before'])} → "
        f"{fmt(r['held_out_mse_after'])} ({r['held_out_rows']} rows)"
    )
    if r["members_new_mse_after"] is not None:
        each = " ".join(fmt(v) for v in r["members_new_mse_after"])
        print(f"ensemble members' new-row MSE       {each} ({r['ensemble']} members)")
    added = ", ".join(r["categories_added"]) or "none"
    print(f"categories added                    {added} ({r['ratings_taken']} pairs rated)")
    if r["categories_added"] and not args.ratings:
        print("warning: no --ratings: the new categories' pairs are unrated (P(safe) 0.5)")
    if args.calibrate_prior:
        c = adapted.training["prior_calibration"]
        print(f"prior calibration                   {c['note']}")
    print(
        f"bundle                              {args.out} ({r['seconds_total']:.1f} s: "
        f"{r['seconds_train']:.1f} s adapting)"
    )
    return 0


def add_parser(sub) -> None:
    name, text, examples = (
        "adapt", "adapt a trained bundle to new demonstrations in seconds", (
            "jaxrisk adapt --bundle B --recordings new1.npz new2/ --out B2",
            "jaxrisk adapt --bundle B --recordings new/ --ratings new.csv --out B2",
        ),
    )  # fmt: skip
    p = sub.add_parser(name, help=text, description=__doc__.split("\n\n")[0], examples=examples)
    add_arguments(p)
    p.set_defaults(func=run)
