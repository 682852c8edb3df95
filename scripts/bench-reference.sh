#!/usr/bin/env bash
# Times the reference programs that have a PyPI release on the workloads of the project's own
# benchmarks, in the same run:
#   dbscan        scikit-learn's DBSCAN (the fixture's version, 1.9.1) beside `cargo bench --bench dbscan`;
#   center-field  the centre-field verification written the reference's way (the PyTorch statement
#                 of the network with the shipped weights + scikit-learn DBSCAN) beside
#                 `cargo bench --bench center_field`, both on FOUNDOBJ_BENCH_THREADS threads
#                 (default: all cores).
# Usage: scripts/bench-reference.sh [dbscan] [center-field]   (no argument: both).
# Installs scikit-learn into a venv in the foundobj cache (once); the centre field also needs
# scripts/setup.sh's torch.
set -euo pipefail
sections=${*:-dbscan center-field}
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
for section in $sections; do
  case $section in
    dbscan)
      FOUNDOBJ_DBSCAN_DUMP=$dump/dbscan cargo bench -p foundobj-core --bench dbscan -- --noplot
      echo "== scikit-learn $("$venv/bin/python" -c 'import sklearn; print(sklearn.__version__)') on the same points"
      "$venv/bin/python" scripts/reference/dbscan_sklearn.py "$dump/dbscan"
      ;;
    center-field)
      threads=${FOUNDOBJ_BENCH_THREADS:-$(nproc)}
      FOUNDOBJ_BENCH_THREADS=$threads FOUNDOBJ_CF_DUMP=$dump/cf \
        cargo bench -p foundobj-models --bench center_field -- --noplot small
      # The setup venv's torch ($LIBTORCH = <venv>/lib/pythonX.Y/site-packages/torch) with the
      # reference venv's scikit-learn and numpy (both venvs come from the same python3).
      torch_python=$(cd "$LIBTORCH/../../../.." && pwd)/bin/python
      sklearn_site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
      PYTHONPATH=$sklearn_site "$torch_python" scripts/reference/center_field_torch.py \
        assets/center_field/small.safetensors "$dump/cf" "$threads"
      ;;
    *) echo "bench-reference: unknown section '$section' (dbscan, center-field)" >&2; exit 2 ;;
  esac
done
