"""``jaxrisk prior build | list-objects | show | diff | set``: the semantic prior, built with an
LLM as in the paper, read, compared and changed in a bundle.

The endpoint is any OpenAI-compatible chat-completions API (hosted, or a local llama.cpp
server, vLLM, Ollama): ``--url`` (or ``JAXRISK_LLM_URL``), ``--model`` (or
``JAXRISK_LLM_MODEL``), and a key from ``JAXRISK_LLM_API_KEY`` or ``OPENAI_API_KEY`` when
the server needs one. Needs ``pip install 'jaxrisk[llm]'``.
"""

import os

from jaxrisk.cli.help import non_negative_int, positive_float, positive_int
from jaxrisk.cli.logs import log
from jaxrisk.cli.prior_diff import add_parsers as add_diff_parsers
from jaxrisk.cli.prior_set import add_parsers as add_set_parsers
from jaxrisk.cli.prior_show import add_parsers as add_show_parsers

EXAMPLES = """examples:
  jaxrisk prior build --url http://127.0.0.1:8080/v1 --model qwen2.5-7b-instruct --out prior/
  jaxrisk prior build --url https://api.openai.com/v1 --model gpt-4o-mini \\
      --held "solo cup" --held knife --out prior/      # 2 held objects × 338 categories
  jaxrisk prior list-objects --setting kitchen --setting office --out categories.txt
  jaxrisk train --recordings recs/ --ratings prior/ratings.csv --out B
  jaxrisk prior set --bundle B --ratings prior/ratings.csv --out B2   # likelihood kept
"""


def _endpoint(args):
    from jaxrisk.prior.llm import ChatEndpoint, api_key_from_environment

    url = args.url or os.environ.get("JAXRISK_LLM_URL")
    model = args.model or os.environ.get("JAXRISK_LLM_MODEL")
    if not url or not model:
        raise ValueError("give --url and --model (or set JAXRISK_LLM_URL and JAXRISK_LLM_MODEL)")
    return ChatEndpoint(
        url, model, api_key_from_environment(), timeout=args.timeout, retries=args.retries
    )


def _category_list(path: str | None) -> list[str]:
    from jaxrisk.storage.shipped import categories

    if path is None:
        return list(categories())
    try:
        with open(path, encoding="utf-8-sig") as f:
            return [line.strip() for line in f if line.strip() and not line.startswith("#")]
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text ({err.reason})") from err


def cmd_build(args) -> int:
    from jaxrisk.prior.attributes import load_attributes
    from jaxrisk.prior.build import build_prior, write_prior
    from jaxrisk.prior.cache import PairCache
    from jaxrisk.prior.llm import EndpointError
    from jaxrisk.prior.prompts import HAZARDS
    from jaxrisk.writers.atomic import check_output_set

    check_output_set(args.out, "provenance.json", "prior")
    names = _category_list(args.categories)
    endpoint = _endpoint(args)
    hazards = tuple(dict.fromkeys([*HAZARDS, *(h.strip().lower() for h in args.hazard)]))
    support = []
    if args.rules == "tabletop":
        attributes = load_attributes()
        lower = {n.lower() for n in names}
        support = [n for n in attributes.names if "support" in attributes.of(n) and n in lower]
    cache_path = args.cache or os.path.abspath(args.out).rstrip(os.sep) + ".cache.jsonl"
    cache = PairCache(cache_path)
    log().info(
        f"rating {len(args.held) or len(names)} held × {len(names)} scene categories with "
        f"{endpoint.model} at {endpoint.url}; {len(cache)} answers cached in {cache_path}",
    )
    try:
        table = build_prior(
            endpoint,
            names,
            args.held or None,
            cache=cache,
            batch=args.batch,
            concurrency=args.concurrency,
            attempts=args.attempts,
            hazards=hazards,
            support=support,
        )
    except EndpointError as err:
        raise OSError(
            f"{err}; {len(cache)} answers are cached in {cache_path}: run again to continue"
        ) from err
    finally:
        endpoint.close()
    if not table.answers:
        problem = next(iter(table.unresolved.values()), "no pair to rate")
        raise ValueError(
            f"no usable answer for any of {len(table.held) * len(table.names)} pairs (e.g. "
            f"{problem}); nothing written to {args.out} — check --model and the endpoint, "
            f"and run again ({len(cache)} answers cached in {cache_path})"
        )
    paths = write_prior(
        args.out,
        table,
        endpoint,
        hazards=hazards,
        rules=args.rules,
        batch=args.batch,
        attempts=args.attempts,
    )
    print(
        f"{len(table.answers)} pairs rated ({table.by_rules} by rules, {table.from_cache} from "
        f"the cache, {table.requests} requests); {len(table.asymmetric())} pairs rated ≥ 2 "
        f"apart in the two orders; wrote {', '.join(paths)}"
    )
    if table.unresolved:
        (h, s), why = next(iter(table.unresolved.items()))
        log().warning(
            f"{len(table.unresolved)} pairs stayed unresolved after {args.attempts} "
            f"rounds and are missing from the table (e.g. {h!r} near {s!r}: {why}); they are "
            "listed in provenance.json, and a rerun asks only them",
        )
    return 0


def cmd_list(args) -> int:
    from jaxrisk.prior.build import extend_categories, list_objects
    from jaxrisk.writers.atomic import write_atomic

    endpoint = _endpoint(args)
    try:
        found = list_objects(endpoint, args.setting, args.count)
    finally:
        endpoint.close()
    names, new = extend_categories(_category_list(args.categories), found)
    write_atomic(args.out, "".join(f"{n}\n" for n in names))
    for setting, objects in found.items():
        print(f"{setting}: {len(objects)} objects")
    print(f"{len(new)} new categories; wrote {len(names)} to {args.out}")
    return 0


def _endpoint_options(p) -> None:
    p.add_argument("--url", help="chat-completions API base (default: $JAXRISK_LLM_URL)")
    p.add_argument("--model", help="model name (default: $JAXRISK_LLM_MODEL)")
    p.add_argument("--timeout", type=positive_float, default=60.0, help="seconds per request")
    p.add_argument(
        "--retries", type=non_negative_int, default=4, help="retries on 429/5xx/timeouts"
    )
    p.add_argument("--categories", help="category list, one per line (default: the 338 shipped)")


def add_parser(sub) -> None:
    prior = sub.add_parser(
        "prior",
        help="the semantic prior (risk LUT): build it with an LLM, show, diff, set a bundle's",
        epilog=EXAMPLES,
    )
    commands = prior.add_subparsers(dest="prior_command", required=True)
    b = commands.add_parser(
        "build",
        help="rate held × scene pairs into a ratings CSV",
        examples=(
            "jaxrisk prior build --url http://127.0.0.1:8080/v1 --model qwen2.5-7b-instruct "
            "--out prior/",
            "jaxrisk prior build --url https://api.openai.com/v1 --model gpt-4o-mini "
            "--held knife --out prior/",
        ),
    )
    _endpoint_options(b)
    b.add_argument("--out", required=True, help="output directory (ratings.csv, provenance.json)")
    b.add_argument(
        "--held",
        action="append",
        default=[],
        help="held object (repeatable; default: every category)",
    )
    b.add_argument("--hazard", action="append", default=[], help="extra hazard type (repeatable)")
    b.add_argument(
        "--rules",
        choices=("tabletop", "none"),
        default="tabletop",
        help="tabletop: support surfaces are rated 5 without asking",
    )
    b.add_argument("--batch", type=positive_int, default=25, help="scene objects per request")
    b.add_argument("--concurrency", type=positive_int, default=4, help="requests in flight")
    b.add_argument("--attempts", type=positive_int, default=3, help="rounds for bad answers")
    b.add_argument("--cache", help="answer cache (default: OUT.cache.jsonl); reruns resume")
    b.set_defaults(func=cmd_build)
    ls = commands.add_parser(
        "list-objects",
        help="objects of settings, added to a category list",
        examples=(
            "jaxrisk prior list-objects --url http://127.0.0.1:8080/v1 --model M "
            "--setting kitchen --out categories.txt",
        ),
    )
    _endpoint_options(ls)
    ls.add_argument("--setting", action="append", required=True, help="e.g. kitchen (repeatable)")
    ls.add_argument("--count", type=positive_int, default=40, help="objects asked per setting")
    ls.add_argument("--out", required=True, help="category list to write")
    ls.set_defaults(func=cmd_list)
    add_show_parsers(commands)
    add_diff_parsers(commands)
    add_set_parsers(commands)
