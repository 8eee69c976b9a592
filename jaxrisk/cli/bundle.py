"""``jaxrisk bundle import-original | info`` (a bundle's prior is changed by ``jaxrisk prior
set``)."""

import os

IMPORT_EXAMPLE = """examples:
  jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B
  jaxrisk score --backbone facebook/dinov3-vitl16-pretrain-lvd1689m --bundle B ...

The bundle keeps their tau and temperature (scoring with it uses them) and their reason
colours for legends.
"""


def _refuse_existing_out(out: str, overwrite: bool) -> None:
    """The CLI's wording of save_bundle's refusal, before any work."""
    from jaxrisk.storage.shipped import refuse_embedded

    refuse_embedded(out)
    if os.path.lexists(out) and not overwrite:
        raise FileExistsError(f"--out {out!r} exists; pass --overwrite to replace it")


def cmd_import_original(args) -> int:
    from jaxrisk.storage.bundles import save_bundle
    from jaxrisk.storage.original import import_original

    _refuse_existing_out(args.out, args.overwrite)
    bundle, prior, report = import_original(
        args.checkpoint, args.lut_model, heads=args.heads, max_distance=args.max_distance
    )
    save_bundle(args.out, bundle, overwrite=args.overwrite, prior=prior)
    cfg = bundle.config
    print(
        f"likelihood: c = {cfg.features}, {cfg.layers} layers, {cfg.heads} heads, "
        f"D = {cfg.max_distance} m\n"
        f"object LUT: {report['categories']} categories, {report['prototypes']} prototypes\n"
        f"risk LUT:   {report['pairs']} pairs ({report['skipped']} skipped: unknown ids), "
        f"{report['reasons']} reasons, symmetric={report['symmetric']}\n"
        f"prior:      tau = {report['tau']}, temperature = {report['temperature']}\n"
        f"wrote {args.out}"
    )
    return 0


def cmd_info(args) -> int:
    from jaxrisk.storage.bundles import load_bundle, read_meta

    load_bundle(args.bundle)  # every check a load makes: seal, checksums, shapes, values
    meta = read_meta(args.bundle)
    cfg = meta["likelihood"]
    print(f"bundle {args.bundle}")
    print("  likelihood: " + ", ".join(f"{k} = {v}" for k, v in cfg.items()))
    print(f"  categories: {len(meta['categories'])}, centroids: {meta['centroids']}")
    print(
        f"  reasons:    {len(meta['reasons'])}"
        + (" (own colours)" if meta.get("reason_palette") else "")
    )
    if meta.get("prior"):
        print("  prior:      " + ", ".join(f"{k} = {v}" for k, v in meta["prior"].items()))
    if meta.get("training"):
        print(f"  training:   {', '.join(sorted(meta['training']))}")
        steps = meta["training"].get("adaptations") or []
        if steps:
            added = sorted({c for s in steps for c in s.get("categories_added", [])})
            print(
                f"  adapted:    {len(steps)} time(s), "
                f"{sum(s.get('recordings', 0) for s in steps)} recordings"
                + (f", categories added: {', '.join(added)}" if added else "")
            )
    extras = {
        "replay.npz": "replay sample (jaxrisk adapt)",
        "prior_edits.json": "prior edit log (jaxrisk prior set)",
    }
    for name, what in extras.items():
        if os.path.exists(os.path.join(args.bundle, name)):
            print(f"  {what}: {name}")
    print(f"  format:     {meta['format']}, {len(meta.get('checksums', {}))} files verified")
    return 0


def add_parser(sub) -> None:
    bp = sub.add_parser(
        "bundle",
        help="import the original authors' model; inspect bundles",
        examples=(
            "jaxrisk bundle import-original --checkpoint best.pt --lut-model lut_model/ --out B",
            "jaxrisk bundle info B",
        ),
    )
    commands = bp.add_subparsers(dest="bundle_command", required=True, metavar="COMMAND")
    im = commands.add_parser(
        "import-original",
        help="the original likelihood checkpoint + lut_model/ → one bundle",
        epilog=IMPORT_EXAMPLE,
    )
    im.add_argument("--checkpoint", required=True, help="their torch checkpoint (best.pt)")
    im.add_argument(
        "--lut-model",
        required=True,
        metavar="DIR",
        help="their lut_model/ (object_lut/, pair_lut/, config.json)",
    )
    im.add_argument("--out", required=True, help="bundle directory to write")
    im.add_argument(
        "--heads",
        type=int,
        default=None,
        help="attention heads (default: from the checkpoint, else 8)",
    )
    im.add_argument(
        "--max-distance",
        type=float,
        default=None,
        help="D in metres (default: from the checkpoint, else 0.5)",
    )
    im.add_argument("--overwrite", action="store_true", help="replace an existing bundle")
    im.set_defaults(func=cmd_import_original)
    info = commands.add_parser(
        "info",
        help="print a bundle's configuration and contents",
        examples=("jaxrisk bundle info my_bundle/",),
    )
    info.add_argument("bundle", help="bundle directory")
    info.set_defaults(func=cmd_info)
