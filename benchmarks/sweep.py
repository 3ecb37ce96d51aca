"""Sweeps: runs per second of the sweep machinery on Dask against a plain loop, and a Monte Carlo.

`python -m benchmarks.sweep [--quick] [--runs N] [--monte-carlo N]` prints this section alone;
`python -m benchmarks` includes it. Measured: N joint-step runs (robot.scales.m2 drawn uniformly
in 0.75..1.25) as a plain loop of load() + simulate() in one process, through the sweep in this
process (scheduler sync), and on a LocalCluster of 1 and of 2 workers (warmed: each worker has
loaded and compiled the diagram before the timing); the memory of each worker; and a Monte
Carlo of the line move (plant and model masses +-25 % per link) on 2 workers.
"""
import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
JOINT = os.path.join(ROOT, "diagrams", "joint_step_tuned.toml")
LINE = os.path.join(ROOT, "diagrams", "trajectory_ab_tuned.toml")
MASSES = {f"{block}.scales.m{j}": "uniform(0.75, 1.25)" for block in ("robot", "controller") for j in (1, 2, 3)}


def _max_rss_mb():
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _plain(runs):
    """Seconds for a plain loop: load the diagram with the run's parameters, simulate."""
    import cosim
    from cosim.sweeps.space import overrides
    base = cosim.load(JOINT)
    start = time.perf_counter()
    for params in runs:
        cosim.load(JOINT, overrides(base, params)).simulate()
    return time.perf_counter() - start


def _swept(runs, scheduler):
    import cosim
    start = time.perf_counter()
    result = cosim.sweep(JOINT, runs=runs, scheduler=scheduler, progress=False)
    wall = time.perf_counter() - start
    if result.failed:
        raise RuntimeError(f"{len(result.failed)} runs failed: {result.failed[0]['status']}")
    return wall


def sweep_report(quick, log, runs=None, monte_carlo=None):
    """The sweep sections as (title, header, rows, notes) tuples."""
    import logging
    from cosim.sweeps import space
    from cosim.sweeps.run import Pool

    logging.getLogger("cosim").setLevel(logging.WARNING)
    n = runs or (8 if quick else 1000)
    n_mc = monte_carlo or (8 if quick else 10000)
    load = os.getloadavg()
    joint_runs = space.sample({"robot.scales.m2": "uniform(0.75, 1.25)"}, n, seed=1)
    warm = space.sample({"robot.scales.m2": "uniform(0.75, 1.25)"}, 4, seed=2)
    log(f"sweep benchmark: {n} joint-step runs (load average {load[0]:.2f})")
    _plain(warm)
    plain_before = _plain(joint_runs)
    log(f"  plain loop {plain_before:.3g} s")
    sync = _swept(joint_runs, "sync")
    log(f"  sweep, sync {sync:.3g} s")
    walls, memory = {}, {}
    for workers in (1, 2):
        with Pool("local", workers) as pool:
            _swept(warm * workers, pool)                 # every worker loads and compiles once
            walls[workers] = _swept(joint_runs, pool)
            memory[workers] = sorted(pool.client.run(_max_rss_mb).values())
            log(f"  {workers} worker(s) {walls[workers]:.3g} s")
            if workers == 2:
                mc_runs = space.sample(MASSES, n_mc, seed=1)
                start = time.perf_counter()
                import cosim
                mc = cosim.sweep(LINE, runs=mc_runs, scheduler=pool, progress=False)
                mc_wall = time.perf_counter() - start
                log(f"  Monte Carlo {n_mc} line moves {mc_wall:.3g} s")
    plain_after = _plain(joint_runs)                     # the load drifts: the plain loop before and after
    plain = (plain_before + plain_after) / 2
    log(f"  plain loop again {plain_after:.3g} s")
    rows = [["plain loop: load + simulate, one process (mean of before and after)", f"{plain:.3g}",
             f"{n / plain:.4g}", f"before {plain_before:.3g} s, after {plain_after:.3g} s", "-"],
            ["sweep, scheduler sync (this process)", f"{sync:.3g}", f"{n / sync:.4g}",
             f"{(sync - plain) / n * 1e3:.3g} ms ({(sync - plain) / plain * 100:+.1f} %)", "-"],
            ["sweep, LocalCluster 1 worker", f"{walls[1]:.3g}", f"{n / walls[1]:.4g}",
             f"{(walls[1] - plain) / n * 1e3:.3g} ms ({(walls[1] - plain) / plain * 100:+.1f} %)",
             ", ".join(f"{m:.0f}" for m in memory[1])],
            ["sweep, LocalCluster 2 workers", f"{walls[2]:.3g}", f"{n / walls[2]:.4g}",
             f"speed-up over 1 worker {walls[1] / walls[2]:.2f}x", ", ".join(f"{m:.0f}" for m in memory[2])]]
    worst = mc.worst()
    notes = [f"{n} runs of diagrams/joint_step_tuned.toml with robot.scales.m2 ~ uniform(0.75, 1.25); "
             f"per-run overhead = (sweep wall - plain wall) / runs, and in percent of the plain loop "
             f"(target <= 10 % on 1 worker); 2 workers target >= 1.7x one worker",
             f"load average when measured (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} "
             f"on {os.cpu_count()} cores (other processes share them)",
             f"Monte Carlo: {n_mc} line moves of diagrams/trajectory_ab_tuned.toml, robot and model masses "
             f"uniform +-25 % per link, on 2 workers: {mc_wall:.4g} s ({n_mc / mc_wall:.3g} runs/s), "
             f"{len(mc.failed)} failed; worst tool-path error "
             f"{worst['path.max_error_m'][0] * 1e3:.3g} mm" if "path.max_error_m" in worst else
             f"Monte Carlo: {n_mc} line moves in {mc_wall:.4g} s, {len(mc.failed)} failed"]
    return [("Sweeps on Dask (joint step runs per second)",
             ["execution", "wall (s)", "runs/s", "per-run overhead", "worker memory, max RSS (MB)"], rows, notes)]


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="8 runs of each kind (a smoke test)")
    parser.add_argument("--runs", type=int, help="joint-step runs (default 1000)")
    parser.add_argument("--monte-carlo", type=int, help="line-move runs of the Monte Carlo (default 10000)")
    args = parser.parse_args(argv)
    from .report import table

    for name, header, body, notes in sweep_report(args.quick, lambda m: print(m, file=sys.stderr, flush=True),
                                                  args.runs, args.monte_carlo):
        print(f"## {name}\n\n" + "\n".join(table(header, body)) + "\n\n" + "\n".join(f"- {n}" for n in notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
