"""``python -m jaxrisk`` is the ``jaxrisk`` command."""

from jaxrisk.cli import entry

entry()
