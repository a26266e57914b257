"""Benchmarks on the fixed protocols."""
