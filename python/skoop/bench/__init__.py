"""Benchmarks run by ``skoop bench``; each reports ratios against a baseline
measured in the same run, never absolute timings alone."""
