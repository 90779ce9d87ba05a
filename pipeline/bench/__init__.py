"""Benchmarks (``python -m pipeline bench``): kernel throughput against NumPy
(:mod:`.engine`), and error against cost per quantity (:mod:`.accuracy`)."""

from .engine import EngineRow, bench_engine, bench_scaling, main

__all__ = ["EngineRow", "bench_engine", "bench_scaling", "main"]
