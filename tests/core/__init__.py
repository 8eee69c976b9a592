"""Tests of jaxrisk.core."""
