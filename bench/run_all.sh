#!/usr/bin/env bash
# Run every bench/*.py in turn with the project venv; outputs go under bench/out/.
# Exits non-zero if any benchmark failed (after running all of them).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
mkdir -p bench/out
shopt -s nullglob
scripts=(bench/*.py)
if [ ${#scripts[@]} -eq 0 ]; then
    echo "no benchmarks under bench/"
    exit 0
fi
failed=()
for script in "${scripts[@]}"; do
    echo "=== $script"
    if ! "$PY" "$script"; then
        failed+=("$script")
    fi
done
if [ ${#failed[@]} -gt 0 ]; then
    echo "FAILED: ${failed[*]}" >&2
    exit 1
fi
echo "all ${#scripts[@]} benchmarks ran"
