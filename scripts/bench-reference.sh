#!/usr/bin/env bash
# Times the reference programs that have a PyPI release on the workloads of the project's own
# benchmarks, in the same run: scikit-learn's DBSCAN (the fixture's version, 1.9.1) beside
# `cargo bench --bench dbscan`. Installs scikit-learn into a venv in the foundobj cache (once).
set -euo pipefail
cd "$(dirname "$0")/.."
cache=${FOUNDOBJ_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/foundobj}
venv=$cache/reference-venv
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import sklearn' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet scikit-learn==1.9.1
fi
. scripts/env.sh
dump=$(mktemp -d)
trap 'rm -rf "$dump"' EXIT
FOUNDOBJ_DBSCAN_DUMP=$dump cargo bench -p foundobj-core --bench dbscan -- --noplot
echo "== scikit-learn $("$venv/bin/python" -c 'import sklearn; print(sklearn.__version__)') on the same points"
"$venv/bin/python" scripts/reference/dbscan_sklearn.py "$dump"
