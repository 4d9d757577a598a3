#!/usr/bin/env bash
# Regenerates the committed reports (run from the repository root, in the project's venv):
#   bash reports/regenerate.sh
set -euo pipefail
cd "$(dirname "$0")/.."
hybrid-planner plan --out reports/paper
hybrid-planner plan scenarios/generated/gen-1-02.toml --out reports/gen-1-02
hybrid-planner plan scenarios/generated/gen-1-05.toml --out reports/gen-1-05
hybrid-planner plan scenarios/generated-zones/zones-7-01.toml --out reports/zones-7-01
hybrid-planner plan scenarios/zurich.toml --out reports/zurich
rm -f reports/zurich/mission.plan  # export refuses to overwrite a file
hybrid-planner export reports/zurich/result.json --format qgc --out reports/zurich/mission.plan
hybrid-planner plan scenarios/external/pyvisgraph-readme.toml --out reports/pyvisgraph-readme
hybrid-planner plan scenarios/jacksboro.toml --out reports/jacksboro
rm -f reports/jacksboro/mission.plan
hybrid-planner export reports/jacksboro/result.json --format qgc --out reports/jacksboro/mission.plan
hybrid-planner plan scenarios/jacksboro.toml --convex-terrain --out reports/jacksboro-convex-terrain
hybrid-planner plan scenarios/jacksboro-masking.toml --out reports/jacksboro-masking
rm -f reports/jacksboro-masking/mission.kml
hybrid-planner export reports/jacksboro-masking/result.json --format kml --out reports/jacksboro-masking/mission.kml
hybrid-planner plan scenarios/spso-christmas.toml --out reports/spso-christmas
hybrid-planner plan scenarios/spso-christmas.toml --objective spso --out reports/spso-christmas-mycost
hybrid-planner replan reports/paper/result.json --at 5 --add scenarios/popup-fragment.toml --out reports/replan
python examples/simulated_flight.py --seed 2 --out reports/flight
hybrid-planner compare --runs 50 --jobs 2 --out reports/compare
hybrid-planner compare --runs 20 --jobs 2 --algorithms gpso,pso,ga,cmaes,de --out reports/compare-peers
hybrid-planner batch scenarios/paper.toml scenarios/generated/*.toml --runs 3 --jobs 2 --out reports/batch
rm -f reports/batch/runs.sqlite reports/batch/runs.sqlite-wal reports/batch/runs.sqlite-shm
# How the geo report looks in a browser at 1,400 px (headless Chromium, where installed).
if command -v chromium >/dev/null 2>&1; then
  profile=$(mktemp -d)
  chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync --hide-scrollbars \
    --user-data-dir="$profile" --window-size=1400,2400 \
    --screenshot="$PWD/reports/zurich/report-1400px.png" "file://$PWD/reports/zurich/report.html" 2>/dev/null
  rm -rf "$profile"
fi
