"""Benchmarks run by ``warpskin bench FAMILY``; one module per kernel family."""
