"""Tests of jaxrisk.jobs."""
