"""Benchmarks: each ``bench/bench_*.py`` has ``main(argv)`` that prints a table and writes JSON to bench/results/."""
