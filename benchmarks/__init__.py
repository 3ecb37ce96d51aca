"""The performance suite of issue 6: the seed's experiments timed side by side.

Run `python -m benchmarks` (full) or `python -m benchmarks --quick` (CI smoke mode).
"""
import cosim  # noqa: F401  (configures numba's cache before anything here imports numba)
