"""Tests of jaxrisk.readers."""
