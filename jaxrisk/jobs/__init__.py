"""Scoring many or long recordings: ``stream`` (recordings of any length in bounded memory)
and dataset jobs: ``manifest`` (which recordings) → ``prefetch`` (loader threads) →
``inputs`` (options, recordings opened and hashed with ``digests``) → ``job`` (every
recording scored, resumably, in ``folder``'s job layout) → ``merge`` (the merged table)
→ ``report_page`` (the job's report.html).
"""
