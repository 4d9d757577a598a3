#!/usr/bin/env bash
# Regenerates the committed reports (run from the repository root, in the project's venv):
#   bash reports/regenerate.sh
set -euo pipefail
cd "$(dirname "$0")/.."
hybrid-planner plan --out reports/paper
hybrid-planner plan scenarios/generated/gen-1-02.toml --out reports/gen-1-02
hybrid-planner plan scenarios/generated/gen-1-05.toml --out reports/gen-1-05
hybrid-planner compare --runs 50 --jobs 2 --out reports/compare
hybrid-planner compare --runs 20 --jobs 2 --algorithms gpso,pso,ga,cmaes,de --out reports/compare-peers
hybrid-planner batch scenarios/paper.toml scenarios/generated/*.toml --runs 3 --jobs 2 --out reports/batch
rm -f reports/batch/runs.sqlite reports/batch/runs.sqlite-wal reports/batch/runs.sqlite-shm
