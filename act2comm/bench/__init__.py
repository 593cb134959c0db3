"""Benchmarks: ``act2comm bench NAME`` prints a table and writes JSON."""
