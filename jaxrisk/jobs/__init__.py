"""Scoring many or long recordings: ``stream`` (recordings of any length in bounded memory)
and dataset jobs: ``manifest`` (which recordings) → ``prefetch`` (loader threads) →
``inputs`` (options, recordings opened and hashed with ``digests``) → ``job`` (every
recording scored, resumably, in ``folder``'s job layout) → ``merge`` (the merged table)
→ ``report_page`` (the job's report.html).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.jobs.inputs import BatchOptions as BatchOptions
    from jaxrisk.jobs.job import run_batch as run_batch
    from jaxrisk.jobs.manifest import read_manifest as read_manifest
    from jaxrisk.jobs.stream import GridScorer as GridScorer
    from jaxrisk.jobs.stream import score_recordings as score_recordings

_API = {
    "jaxrisk.jobs.stream": ("GridScorer", "score_recordings"),
    "jaxrisk.jobs.job": ("run_batch",),
    "jaxrisk.jobs.manifest": ("read_manifest",),
    "jaxrisk.jobs.inputs": ("BatchOptions",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
