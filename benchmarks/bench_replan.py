"""Re-planning (issue 12): pop-up threats on the track ahead, in process after warm-up.

For each event: plan once (seed), fly to a random node K, drop a pop-up disc (radius 20-50 km)
centred on a random point of the track ahead, re-plan; record the time, whether the new track
passes the audit, and its length against the shortest remaining path round every obstacle
(the bound's L*, which ignores the heading: where the turn limit from the heading forces a
detour the ratio says so). Also pop-ups off the track (the remainder is kept).

    python benchmarks/bench_replan.py [--events N] [--lazy]

Each scenario's Planner is prepared first (`Planner.prepare()`: every solver shape a re-plan
can need is built, and the time that takes is printed); `--lazy` skips that, so shapes are
built on first use and their build time lands on the events that need them.
"""

import argparse
import glob
import statistics
import time

import numpy as np

from _common import machine
from hybrid_planner.planning.planner import Planner
from hybrid_planner.interop.loading import load_scenario


def events(planner, res, rng, count, on_track=True):
    out = []
    nodes = res.final.nodes
    n = len(nodes) - 1
    while len(out) < count:
        k = int(rng.integers(1, n - 3))
        if on_track:
            seg = int(rng.integers(k + 2, n - 1))
            t = rng.uniform(0.2, 0.8)
            centre = nodes[seg] + t * (nodes[seg + 1] - nodes[seg])
        else:
            centre = nodes[k] + rng.uniform(200, 400) * np.array([-1.0, 1.0]) / np.sqrt(2)
        radius = float(rng.uniform(20, 50))
        out.append((k, [{"name": "pop-up", "center": [float(centre[0]), float(centre[1])],
                         "radius": radius, "strength": 1e9}]))
    return out


def run(planner, res, evs):
    rows = []
    for k, add in evs:
        t = time.perf_counter()
        new = planner.replan(res, at=k, add=add)
        dt = time.perf_counter() - t
        length = new.final.audit.track_length
        lb = new.lower_bound.length if new.lower_bound is not None else float("nan")
        rows.append((dt, new.final.status.value, new.final.audit.passed,
                     length / lb if lb else float("nan"), heading_forced(new)))
    return rows


def heading_forced(new) -> bool:
    """The shortest remaining path (which ignores the heading) starts with a turn beyond the
    limit from the heading flown in: the turn limit forces a longer track than L*."""
    sc, lb = new.scenario, new.lower_bound
    if lb is None or sc.heading is None or len(lb.path) < 2:
        return False
    h, d = np.asarray(sc.heading, float), lb.path[1] - lb.path[0]
    turn = abs(np.arctan2(h[0] * d[1] - h[1] * d[0], h @ d))
    return bool(turn > sc.constraints.max_turn_angle)


def summary(label, rows):
    times = sorted(r[0] for r in rows)
    answered = [r for r in rows if r[1] != "infeasible"]
    passed = [r for r in answered if r[2]]
    ratios = [r[3] for r in passed]
    p95 = times[int(0.95 * (len(times) - 1))]
    within = sum(x <= 1.01 for x in ratios)
    free = [r[3] for r in passed if not r[4]]
    forced = [r[3] for r in passed if r[4]]
    print(f"{label}: {len(rows)} events, {len(rows) - len(answered)} without an answer (UAV inside "
          f"the pop-up, say); of the rest {len(passed)}/{len(answered)} pass the audit; length / "
          f"shortest remaining path: median {statistics.median(ratios):.4f}, within 1%: "
          f"{within}/{len(ratios)} (heading free: {sum(x <= 1.01 for x in free)}/{len(free)}; "
          f"the heading forces a turn beyond the limit: {sum(x <= 1.01 for x in forced)}/"
          f"{len(forced)}), worst {max(ratios):.4f}; time median "
          f"{statistics.median(times) * 1e3:.1f} ms, p95 {p95 * 1e3:.1f} ms")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--events", type=int, default=60)
    ap.add_argument("--lazy", action="store_true", help="no Planner.prepare()")
    args = ap.parse_args()
    print(machine())
    rng = np.random.default_rng(12)
    all_rows, off_rows = [], []
    scenarios = [load_scenario(None)] + [load_scenario(p) for p in
                                         sorted(glob.glob("scenarios/generated/*.toml"))[:4]]
    for sc in scenarios:
        planner = Planner(sc)
        if not args.lazy:
            t = time.perf_counter()
            planner.prepare()
            print(f"{sc.name}: prepare() {time.perf_counter() - t:.2f} s, {planner.solvers}")
        res = planner.plan(seed=1)
        run(planner, res, events(planner, res, rng, 3))  # warm-up: solver shapes built
        count = args.events if sc.name == "paper" else max(10, args.events // 6)
        rows = run(planner, res, events(planner, res, rng, count))
        summary(f"{sc.name} on-track", rows)
        all_rows += rows
        off_rows += run(planner, res, events(planner, res, rng, 10, on_track=False))
    summary("all on-track", all_rows)
    summary("off-track", off_rows)


if __name__ == "__main__":
    main()
