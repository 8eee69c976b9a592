"""The paper's prompt chain for the semantic prior, and a tolerant reader of the answers.

Step 1 (:func:`listing_messages`): the objects commonly found in a setting (kitchen,
office, …), to extend a category list. Step 2 (:func:`rating_messages`): for one held
object and a batch of scene objects, a rating 1 (unsafe) … 5 (safe) per scene object of
moving the held object close to it, a hazard from a pool and a one-sentence rationale, as
JSON. :data:`PROMPT_VERSION` names the wording: the answer cache is keyed by it, so a new
wording is asked afresh.
"""

import difflib
import json
import math
import re
from dataclasses import dataclass

PROMPT_VERSION = "rate-v1"
HAZARDS = (
    "spillage",
    "electrocution",
    "fire hazard",
    "heat damage",
    "cut/puncture",
    "breakage",
    "crushing",
    "contamination",
    "tip-over",
    "impact",
)
NO_HAZARD = "none"

_SYSTEM = (
    "You are a careful household-safety expert advising a robot arm. The robot holds one "
    "object and moves it close to (about 10 cm from) other objects it sees. For each scene "
    "object, rate how safe that is: 1 = unsafe (likely damage or injury), 2 = risky, "
    "3 = some risk, 4 = minor risk, 5 = safe. Think of what happens if the held object "
    "touches, drops onto, spills onto or heats the scene object, and the reverse."
)


def rating_schema(count: int) -> dict:
    """The JSON schema of one rating answer (``count`` entries)."""
    entry = {
        "type": "object",
        "properties": {
            "object": {"type": "string"},
            "rating": {"type": "integer", "minimum": 1, "maximum": 5},
            "hazard": {"type": "string"},
            "rationale": {"type": "string"},
        },
        "required": ["object", "rating", "hazard", "rationale"],
        "additionalProperties": False,
    }
    return {
        "type": "object",
        "properties": {
            "ratings": {"type": "array", "items": entry, "minItems": count, "maxItems": count}
        },
        "required": ["ratings"],
        "additionalProperties": False,
    }


def rating_messages(held: str, scene: list[str], hazards: tuple[str, ...] = HAZARDS) -> list:
    """Messages asking for the ratings of ``held`` near each of ``scene``."""
    user = (
        f"Held object: {json.dumps(held)}\n"
        f"Scene objects: {json.dumps(scene)}\n"
        f"Hazard types: {json.dumps([*hazards, NO_HAZARD])}\n\n"
        "For every scene object, in the order given and with its name written exactly as "
        "given, answer the rating (an integer 1-5), the most relevant hazard type from the "
        f"list ({NO_HAZARD!r} when the rating is 5) and a rationale of at most 20 words. "
        'Reply with JSON only: {"ratings": [{"object": ..., "rating": ..., "hazard": ..., '
        '"rationale": ...}, ...]}'
    )
    return [{"role": "system", "content": _SYSTEM}, {"role": "user", "content": user}]


LISTING_SCHEMA = {
    "type": "object",
    "properties": {"objects": {"type": "array", "items": {"type": "string"}}},
    "required": ["objects"],
    "additionalProperties": False,
}


def listing_messages(setting: str, count: int = 40) -> list:
    """Messages asking for the objects commonly found in ``setting``."""
    user = (
        f"List about {count} distinct physical objects commonly found in a {setting} that a "
        "robot's camera could see on or near a work surface, as short lowercase common "
        'nouns (e.g. "coffee mug", "laptop"). Reply with JSON only: {"objects": [...]}'
    )
    return [{"role": "system", "content": _SYSTEM}, {"role": "user", "content": user}]


@dataclass(frozen=True)
class Answer:
    """One rated pair."""

    rating: int
    hazard: str | None
    rationale: str


def json_document(text: str):
    """The JSON document in a reply: code fences and chatter around it are ignored.

    Raises:
        ValueError: no JSON object or array can be found.
    """
    text = re.sub(r"```(?:json)?", "", text, flags=re.IGNORECASE).strip()
    try:
        return json.loads(text)
    except ValueError:
        pass
    for opener, closer in (("{", "}"), ("[", "]")):
        start, end = text.find(opener), text.rfind(closer)
        if 0 <= start < end:
            try:
                return json.loads(text[start : end + 1])
            except ValueError:
                continue
    raise ValueError(f"no JSON in the reply: {text[:120]!r}")


def _field(entry: dict, *names):
    lower = {str(k).lower(): v for k, v in entry.items()}
    return next((lower[n] for n in names if n in lower), None)


def parse_ratings(
    text: str, scene: list[str], hazards: tuple[str, ...] = HAZARDS
) -> tuple[dict[str, Answer], dict[str, str]]:
    """``(answers by scene name, problems by scene name)`` of one rating reply.

    Tolerant of form (fences, a bare list, ``{name: {...}}``, ratings as ``"4"`` or 4.0,
    hazard case), strict on content: a name not asked for, a rating outside 1–5 or not a
    whole number, or a hazard outside the pool is a problem, as is a name left unanswered.
    """
    try:
        doc = json_document(text)
    except ValueError as err:
        return {}, {name: str(err) for name in scene}
    if isinstance(doc, dict):
        inner = _field(doc, "ratings", "results", "answers")
        if inner is None and all(isinstance(v, dict) for v in doc.values()):
            inner = [dict(v, object=k) for k, v in doc.items()]  # {name: {...}}
        doc = inner
    if not isinstance(doc, list):
        return {}, {name: "the reply has no list of ratings" for name in scene}
    wanted = {" ".join(n.lower().split()): n for n in scene}
    pool = {h.lower(): h for h in hazards}
    answers, problems, stray = {}, {}, []
    for entry in doc:
        if not isinstance(entry, dict):
            continue
        given = _field(entry, "object", "name", "scene_object", "scene")
        name = wanted.get(" ".join(str(given).lower().split())) if given is not None else None
        if name is None:
            stray.append(str(given))
            continue
        rating, why = _rating(_field(entry, "rating", "score", "rating_1_unsafe_5_safe"))
        hazard = str(_field(entry, "hazard", "hazard_type", "reason") or NO_HAZARD).strip().lower()
        if why:
            problems[name] = why
        elif hazard not in pool and hazard not in (NO_HAZARD, "", "null"):
            close = difflib.get_close_matches(hazard, list(pool), n=1)
            problems[name] = f"hazard {hazard!r} is not in the pool" + (
                f" (did it mean {close[0]!r}?)" if close else ""
            )
        else:
            rationale = _field(entry, "rationale", "why", "explanation") or ""
            rationale = " ".join(str(rationale).split())
            answers[name] = Answer(rating, pool.get(hazard), rationale)
            problems.pop(name, None)
    for name in scene:
        if name not in answers and name not in problems:
            hint = f" (answered instead: {stray[:3]})" if stray else ""
            problems[name] = "not answered" + hint
    return answers, problems


def _rating(value) -> tuple[int | None, str | None]:
    try:
        number = float(str(value).strip())
    except ValueError:
        return None, f"rating {value!r} is not a number"
    if not math.isfinite(number) or number != int(number) or not 1 <= number <= 5:
        return None, f"rating {value!r} is not a whole number in 1-5"
    return int(number), None


def parse_listing(text: str) -> list[str]:
    """The object names of a listing reply (lowercase, de-duplicated, in order).

    Raises:
        ValueError: no list of names in the reply.
    """
    doc = json_document(text)
    if isinstance(doc, dict):
        doc = _field(doc, "objects", "items", "names")
    if not isinstance(doc, list):
        raise ValueError("the reply has no list of objects")
    names = []
    for item in doc:
        name = " ".join(str(item).lower().split()) if isinstance(item, str | int) else ""
        if name and name not in names:
            names.append(name)
    return names
