"""The semantic prior the paper's way: an LLM rates every (held, scene) pair of a category list.

One request asks one held object against a batch of scene objects (:mod:`jaxrisk.prior.prompts`);
requests run ``concurrency`` at a time; every answer is validated and cached on disk as
it arrives (:mod:`jaxrisk.prior.cache`), so an interrupted build continues where it stopped;
pairs answered badly (unknown names, ratings outside 1–5, hazards outside the pool,
missing) are asked again, up to ``attempts`` rounds, then reported. A ruleset fixes pairs
without asking (``tabletop``: a support surface is a safe neighbour, rating 5). The table
is written in the project's ratings CSV with a provenance file (:func:`write_prior`).
"""

import csv
import datetime
import io
import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field

from jaxrisk.core.prior import category_index
from jaxrisk.prior.cache import PairCache, pair_key
from jaxrisk.prior.llm import ChatEndpoint
from jaxrisk.prior.prompts import (
    HAZARDS,
    LISTING_SCHEMA,
    PROMPT_VERSION,
    Answer,
    listing_messages,
    parse_listing,
    parse_ratings,
    rating_messages,
    rating_schema,
)
from jaxrisk.writers.atomic import atomic_directory, check_output_set, write_atomic, write_json
from jaxrisk.writers.progress import bar as progress_bar

SUPPORT_RULE = "rule: a support surface (tabletop ruleset)"
SYMMETRY_GAP = 2


@dataclass
class PriorTable:
    """What a build produced.

    Attributes:
        names: the category list (scene objects).
        held: the held objects rated.
        answers: ``(held, scene) → Answer`` for every resolved pair.
        unresolved: ``(held, scene) → problem`` of pairs still bad after every round.
        by_rules: pairs fixed by the ruleset without asking.
        from_cache: pairs answered by an earlier (interrupted) run.
        requests: chat requests made by this run.
    """

    names: tuple[str, ...]
    held: tuple[str, ...]
    answers: dict = field(default_factory=dict)
    unresolved: dict = field(default_factory=dict)
    by_rules: int = 0
    from_cache: int = 0
    requests: int = 0

    def asymmetric(self, gap: int = SYMMETRY_GAP) -> list[tuple[str, str, int, int]]:
        """Pairs rated in both orders whose ratings differ by ``gap`` or more."""
        out = []
        for (a, b), ans in self.answers.items():
            other = self.answers.get((b, a))
            if a < b and other is not None and abs(ans.rating - other.rating) >= gap:
                out.append((a, b, ans.rating, other.rating))
        return sorted(out, key=lambda r: -abs(r[2] - r[3]))


def check_names(names, what: str = "categories") -> tuple[str, ...]:
    """Non-empty, distinct (case-insensitively) names, whitespace-normalised."""
    clean = [" ".join(str(n).split()) for n in names]
    if not clean or not all(clean):
        raise ValueError(f"{what} must be non-empty names, got {list(names)[:5]}")
    seen: dict[str, str] = {}
    for n in clean:
        if n.lower() in seen:
            raise ValueError(f"{what}: {n!r} is listed twice")
        seen[n.lower()] = n
    return tuple(clean)


def build_prior(
    endpoint: ChatEndpoint,
    names,
    held=None,
    *,
    cache: PairCache,
    batch: int = 25,
    concurrency: int = 4,
    attempts: int = 3,
    hazards: tuple[str, ...] = HAZARDS,
    support=(),
    progress: bool = True,
) -> PriorTable:
    """Rate ``held`` (default: every category) × every category with ``endpoint``.

    Args:
        support: scene categories the ruleset rates 5 without asking (tabletop surfaces).

    Raises:
        ValueError: bad names, held objects not in ``names``, bad sizes.
        EndpointError: the endpoint kept failing; what was answered is in the cache.
    """
    names = check_names(names)
    held = (
        names
        if held is None
        else tuple(dict.fromkeys(names[category_index(names, h)] for h in held))
    )
    if batch < 1 or concurrency < 1 or attempts < 1:
        got = (batch, concurrency, attempts)
        raise ValueError(f"batch, concurrency and attempts must be ≥ 1, got {got}")
    support = {names[category_index(names, s)] for s in support}
    table = PriorTable(names, held)
    todo = []
    for h in held:
        for s in names:
            key = pair_key(endpoint.model, PROMPT_VERSION, h, s)
            if s in support:
                table.answers[h, s] = Answer(5, None, SUPPORT_RULE)
                table.by_rules += 1
            elif (hit := cache.get(key)) is not None:
                table.answers[h, s] = hit
                table.from_cache += 1
            else:
                todo.append((h, s))
    asked = len(todo)
    bar = progress_bar(
        total=len(table.answers) + asked,
        initial=len(table.answers),
        desc="pairs",
        unit="pair",
        enabled=progress,
    )

    def ask(h: str, scene: list[str]) -> dict:
        messages = rating_messages(h, scene, hazards)
        text = endpoint.chat(messages, rating_schema(len(scene)), "ratings")
        answers, problems = parse_ratings(text, scene, hazards)
        key = lambda s: pair_key(endpoint.model, PROMPT_VERSION, h, s)  # noqa: E731
        cache.put_many([(key(s), a) for s, a in answers.items()])
        for s, a in answers.items():
            table.answers[h, s] = a
        bar.update(len(answers))
        return {(h, s): why for s, why in problems.items()}

    problems: dict = {}
    with ThreadPoolExecutor(max_workers=concurrency) as pool:
        for _ in range(attempts):
            if not todo:
                break
            groups: dict[str, list[str]] = {}
            for h, s in todo:
                groups.setdefault(h, []).append(s)
            jobs = [
                pool.submit(ask, h, scene[i : i + batch])
                for h, scene in groups.items()
                for i in range(0, len(scene), batch)
            ]
            table.requests += len(jobs)
            problems = {}
            try:
                for job in as_completed(jobs):
                    problems.update(job.result())
            except BaseException:
                for job in jobs:
                    job.cancel()
                raise
            todo = list(problems)
            bar.set_postfix(reasking=len(todo))
    bar.close()
    table.unresolved = {k: problems[k] for k in todo}
    return table


def ratings_csv(table: PriorTable) -> str:
    """The table as the project's ratings CSV (``object_a`` = held), plus ``rationale``."""
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(["object_a", "object_b", "rating_1_unsafe_5_safe", "reason", "rationale"])
    rows = sorted(table.answers.items(), key=lambda kv: (kv[0][0], kv[1].rating, kv[0][1]))
    for (h, s), a in rows:
        out.writerow([h, s, a.rating, a.hazard or "", a.rationale])
    return buf.getvalue()


def write_prior(out: str, table: PriorTable, endpoint: ChatEndpoint, **settings) -> list[str]:
    """``ratings.csv`` and ``provenance.json`` as one output set replacing ``out``."""
    check_output_set(out, "provenance.json", "prior")
    hazards = settings.get("hazards", HAZARDS)
    example = rating_messages(table.held[0], list(table.names[:3]), hazards)
    provenance = dict(
        model=endpoint.model,
        url=endpoint.url,
        prompt_version=PROMPT_VERSION,
        prompt_example=example,
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        settings={k: list(v) if isinstance(v, tuple | set) else v for k, v in settings.items()},
        counts=dict(
            categories=len(table.names),
            held=len(table.held),
            pairs=len(table.held) * len(table.names),
            rated=len(table.answers),
            by_rules=table.by_rules,
            from_cache=table.from_cache,
            requests=table.requests,
            unresolved=len(table.unresolved),
        ),
        unresolved=[
            dict(held=h, scene=s, problem=p) for (h, s), p in list(table.unresolved.items())[:200]
        ],
        asymmetric=[dict(a=a, b=b, a_near_b=x, b_near_a=y) for a, b, x, y in table.asymmetric()],
    )
    with atomic_directory(out, marker="provenance.json", what="prior", option="--out") as tmp:
        write_atomic(os.path.join(tmp, "ratings.csv"), ratings_csv(table))
        write_json(os.path.join(tmp, "provenance.json"), provenance)
    return [os.path.join(out, n) for n in ("ratings.csv", "provenance.json")]


def list_objects(endpoint: ChatEndpoint, settings, count: int = 40) -> dict[str, list[str]]:
    """Step 1 of the chain: the objects commonly found in each setting."""
    found = {}
    for setting in settings:
        text = endpoint.chat(listing_messages(setting, count), LISTING_SCHEMA, "objects")
        found[setting] = parse_listing(text)
    return found


def extend_categories(names, found: dict[str, list[str]]) -> tuple[list[str], list[str]]:
    """``(names + new ones, the new ones)``, case-insensitively de-duplicated."""
    have = {" ".join(n.lower().split()) for n in names}
    new = []
    for objects in found.values():
        for n in objects:
            if n not in have:
                have.add(n)
                new.append(n)
    return [*names, *new], new
