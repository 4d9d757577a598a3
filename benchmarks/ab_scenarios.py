"""The committed scenario suites planned by this tree and by another git revision, side by
side: final J, whether it passes, and the wall time of `hp.plan` (each plan in a fresh
process, the two trees alternating). For a change meant to keep results ("changed" counts
the plans whose final J moved by more than 1e-9 relative) and for one meant to improve them.

    python benchmarks/ab_scenarios.py --baseline REV [SCENARIO.toml ...]

Without scenarios: scenarios/generated/*.toml and scenarios/generated-zones/*.toml (seed 1).
"""

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import machine

ROOT = Path(__file__).resolve().parents[1]
CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import hybrid_planner as hp
assert hp.__file__.startswith(sys.argv[1]), hp.__file__
sc = hp.load_scenario(sys.argv[2])
t = time.perf_counter()
res = hp.plan(sc, seed=int(sys.argv[3]))
print(json.dumps({"s": time.perf_counter() - t, "J": res.final.cost,
                  "ok": bool(res.final.audit.passed), "stage": res.final.name}))
"""


def run(tree: Path, scenario: str, seed: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(tree), scenario, str(seed)],
                         capture_output=True, text=True)
    if out.returncode:
        return {"s": float("nan"), "J": float("nan"), "ok": False, "stage": "error"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="git revision to plan beside this tree")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("scenarios", nargs="*")
    args = parser.parse_args()
    files = args.scenarios or sorted(str(p) for d in ("generated", "generated-zones")
                                     for p in (ROOT / "scenarios" / d).glob("*.toml"))
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as wt:
        subprocess.run(["git", "worktree", "add", "--detach", "-q", wt, args.baseline],
                       check=True, cwd=ROOT)
        try:
            for built in (ROOT / "hybrid_planner").glob("_fastcost*.so"):
                shutil.copy(built, Path(wt) / "hybrid_planner")  # the C kernel, as built here
            rows = [(Path(f).name, run(Path(wt), f, args.seed), run(ROOT, f, args.seed))
                    for f in files]
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", wt], cwd=ROOT)
    print(f"{'scenario':22s} {'J ' + args.baseline:>14s} {'J this tree':>14s} {'change':>9s} "
          f"pass  s base  s this")
    changed = 0
    for name, a, b in rows:
        rel = b["J"] / a["J"] - 1
        changed += abs(rel) > 1e-9 or a["ok"] != b["ok"]
        print(f"{name:22s} {a['J']:14.4f} {b['J']:14.4f} {rel:+9.4%} {a['ok']!s:>5s}/{b['ok']!s:5s}"
              f" {a['s']:6.2f} {b['s']:6.2f}")
    ratio = statistics.median(b["s"] for _, _, b in rows) / statistics.median(a["s"] for _, a, _ in rows)
    print(f"{changed} of {len(rows)} changed; median time ratio this tree / {args.baseline}: {ratio:.2f}")


if __name__ == "__main__":
    main()
