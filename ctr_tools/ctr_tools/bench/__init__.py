"""Benchmarks of each package, each figure against a baseline run in the same process
(scripts/bench)."""
