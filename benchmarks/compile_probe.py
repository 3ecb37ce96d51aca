"""Run in a fresh process: how long loading, compiling and a first and second run take.

    python benchmarks/compile_probe.py DIAGRAM T_END   -> one JSON line (seconds)

(run as a script, with the project root on PYTHONPATH, so that importing cosim is timed)

With empty NUMBA_CACHE_DIR and COSIM_CACHE this is the cold start; run again with the
same directories for the warm start.
"""
import json
import sys
import time


def main(argv):
    path, t_end = argv[0], float(argv[1])
    t0 = time.perf_counter()
    from cosim.loader import load
    t1 = time.perf_counter()
    diagram = load(path)
    t2 = time.perf_counter()
    diagram.simulate(t_end=t_end)
    t3 = time.perf_counter()
    diagram.simulate(t_end=t_end)
    t4 = time.perf_counter()
    print(json.dumps({"import": t1 - t0, "load": t2 - t1, "first": t3 - t2, "second": t4 - t3,
                      "compile": (t3 - t2) - (t4 - t3)}))


if __name__ == "__main__":
    main(sys.argv[1:])
