"""Load, check and plan one diagram file in a fresh process: prints JSON (times in s, peak
resident memory in MB). Used by the scaling report: `python load_probe.py FILE`."""
import json
import sys
import time


def main(path):
    t0 = time.perf_counter()
    from cosim.loader import load
    t1 = time.perf_counter()
    diagram = load(path)
    t2 = time.perf_counter()
    diagram.check()
    t3 = time.perf_counter()
    plan = diagram.compile(fast=False)
    t4 = time.perf_counter()
    fused = diagram.compile()          # the default: the fused program
    t5 = time.perf_counter()
    if fused.fused is None:
        raise SystemExit(f"{path}: the default plan is not fused")
    print(json.dumps({"import": t1 - t0, "load": t2 - t1, "check": t3 - t2, "plan": t4 - t3,
                      "fused plan": t5 - t4, "blocks": len(plan.entries),
                      "peak_mb": _peak_mb()}))


def _peak_mb():
    """Peak resident memory of this process since its exec (VmHWM; ru_maxrss would count the
    parent that forked it)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")


if __name__ == "__main__":
    main(sys.argv[1])
