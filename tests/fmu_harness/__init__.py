"""Helpers for the FMU tests: a small fmpy-based driver and the C leak-check harness (leakcheck.c)."""
