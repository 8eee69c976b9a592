"""``jaxrisk prior set``: a bundle's risk LUT replaced by a ratings CSV, or edited by rules,
in seconds (the likelihood and the object LUT are kept)."""

import os
import sys

from jaxrisk.cli.help import positive_int, rating_1_5
from jaxrisk.cli.options import add_ratings_options

EXAMPLES = """examples:
  jaxrisk prior set --bundle B --ratings prior/ratings.csv --out B2   # a whole new table
  jaxrisk prior set --bundle B --held knife --scene person --rating 1 --reason cut
  jaxrisk prior set --bundle B --held '@liquid>=2' --scene '@electronic' --at-most 2 \\
      --reason spillage --out B2           # every held liquid near every electronic
  jaxrisk prior set --bundle B --rules rules.csv --dry-run    # what would change
  jaxrisk prior show --bundle B --held knife                  # edited pairs marked
  jaxrisk prior diff B B2

patterns: a category name, a glob (*knife, *: every category) or @column>=n over the
shipped category degrees (liquid, wet_damage, mains, sharp, hot, value, fragile, heavy,
chemical, cuttable, flammable, support: 0-3; electronic, soft: 0/1).
rule file: CSV with columns held,scene and any of rating,at_least,at_most,reason,both_orders.
--ratings replaces the whole table first (its edit log starts again); rules apply after it.
"""


def _command_line_rule(args):
    from jaxrisk.prior.rules import PriorRule

    given = [args.held is not None, args.scene is not None]
    bounds = (args.rating, args.at_least, args.at_most)
    if not any(given) and bounds == (None, None, None) and args.reason is None:
        return []
    if not all(given):
        raise ValueError("give both --held and --scene for a rule on the command line")
    if bounds == (None, None, None):
        raise ValueError("give --rating, --at-least or --at-most with --held/--scene")
    return [
        PriorRule(
            args.held,
            args.scene,
            rating=args.rating,
            at_least=args.at_least,
            at_most=args.at_most,
            reason=args.reason,
            both_orders=args.both_orders,
            source="command line",
        )
    ]


def _edit_line(e) -> str:
    before = "not rated" if e.before is None else f"{e.before:g}"
    why = f"{e.reason_before or '-'} → {e.reason_after or '-'}"
    return f"  {e.held:20.20} {e.scene:22.22} {before:>9} → {e.after:<4g} {why}  [{e.source}]"


def _ratings_lut(args, bundle):
    """The risk LUT of ``--ratings`` over the bundle's categories."""
    from jaxrisk.prior.ratings import risk_lut_from_csv

    if not os.path.isfile(args.ratings):
        raise FileNotFoundError(f"--ratings {args.ratings!r}: no such file")
    lut = risk_lut_from_csv(
        args.ratings,
        bundle.categories,
        held=args.ratings_held,
        unknown=args.unknown,
        duplicates=args.ratings_duplicates,
    )
    q = len(bundle.categories)
    print(
        f"risk LUT from {args.ratings}: {int((lut.reason != -2).sum())} of {q * q} pairs "
        f"rated, {len(lut.reasons)} reasons"
    )
    return lut


def cmd_set(args) -> int:
    from jaxrisk.prior.edits import EDITS_FILE, edit_bundle, edit_log, read_edits, read_rules
    from jaxrisk.storage.bundles import bundle_prior, extra_files, load_bundle, save_bundle
    from jaxrisk.storage.shipped import refuse_embedded

    out = args.out or args.bundle
    same = os.path.realpath(out) == os.path.realpath(args.bundle)
    if not args.dry_run:
        refuse_embedded(out, "--out" if args.out else "--bundle")
    rules = [r for path in args.rules for r in read_rules(path)] + _command_line_rule(args)
    if not rules and args.ratings is None:
        raise ValueError(
            "nothing to set: give --ratings CSV, --held/--scene with "
            "--rating/--at-least/--at-most, or --rules FILE"
        )
    if not args.dry_run and os.path.lexists(out) and not (same or args.overwrite):
        raise FileExistsError(f"--out {out!r} exists; pass --overwrite to replace it")
    bundle = load_bundle(args.bundle)
    log = read_edits(args.bundle)
    replaced = args.ratings is not None
    if replaced:  # a new table: the old table's edit log does not describe it
        bundle, log = bundle.with_risk_lut(_ratings_lut(args, bundle)), []
    edited, edits, log = edit_bundle(bundle, rules, log)
    if rules:
        print(f"{len(rules)} rule{'s' * (len(rules) != 1)}: {len(edits)} pairs changed")
    if edits:
        print("  held                 scene                     before → after reason")
    for e in edits[: args.limit]:
        print(_edit_line(e))
    if len(edits) > args.limit:
        print(f"… {len(edits) - args.limit} more (--limit)", file=sys.stderr)
    if args.dry_run:
        print("dry run: nothing written")
        return 0
    if not edits and same and not replaced:
        print(f"{args.bundle} left as it was")
        return 0
    files = {**extra_files(args.bundle, drop=(EDITS_FILE,))}
    if log:
        import json

        files[EDITS_FILE] = json.dumps(edit_log(log), indent=1, ensure_ascii=False) + "\n"
    save_bundle(out, edited, overwrite=True, prior=bundle_prior(args.bundle), files=files)
    print(f"likelihood and object LUT kept; wrote {out} ({len(log)} edits in its log)")
    return 0


def add_parsers(commands) -> None:
    s = commands.add_parser(
        "set",
        help="replace a bundle's risk LUT (--ratings) or edit it with rules (seconds, no "
        "retraining)",
        description="Replace a bundle's risk LUT with a ratings CSV, and/or bound or set the "
        "rating of (held, scene) pairs with rules; the likelihood and the object LUT are "
        "kept, every pair a rule changes is logged in the bundle with its rule.",
        epilog=EXAMPLES,
    )
    s.add_argument("--bundle", required=True, help="bundle to edit")
    s.add_argument(
        "--ratings", help="ratings CSV replacing the whole table (e.g. from jaxrisk prior build)"
    )
    add_ratings_options(s)
    s.add_argument(
        "--unknown",
        choices=("error", "skip"),
        default="error",
        help="--ratings rows naming a category the bundle does not know",
    )
    s.add_argument("--held", help="held-object pattern of a command-line rule")
    s.add_argument("--scene", help="scene-object pattern of a command-line rule")
    s.add_argument("--rating", type=rating_1_5, help="set the pairs' rating (1 unsafe … 5 safe)")
    s.add_argument("--at-least", type=rating_1_5, help="raise ratings below this bound to it")
    s.add_argument("--at-most", type=rating_1_5, help="lower ratings above this bound to it")
    s.add_argument("--reason", help="hazard reason of the pairs the rule changes")
    s.add_argument("--both-orders", action="store_true", help="also (scene, held)")
    s.add_argument(
        "--rules", action="append", default=[], help="rule file (CSV; repeatable; applied first)"
    )
    s.add_argument("--out", help="bundle to write (default: --bundle itself, swapped whole)")
    s.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    s.add_argument("--dry-run", action="store_true", help="print the changes, write nothing")
    s.add_argument("--limit", type=positive_int, default=40, help="changed pairs to print")
    s.set_defaults(func=cmd_set)
