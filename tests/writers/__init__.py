"""Tests of jaxrisk.writers."""
