"""Benchmarks (speed targets live here, never in unit tests). Run all: python -m bench."""
