#!/usr/bin/env bash
# Idempotent setup of the gRPC client the README tests use in place of grpcurl (which is not
# packaged here): Python grpcio and grpcio-reflection in a virtual environment in the cache,
# for tools/grpcurl.py. Prints nothing when it is already there.
#
#   FOUNDOBJ_CACHE   cache root (default: ${XDG_CACHE_HOME:-$HOME/.cache}/foundobj)
#
# Result: $FOUNDOBJ_CACHE/grpc-client-$VERSION/venv/bin/python with grpcio.
set -euo pipefail

VERSION=1.86.0
cache=${FOUNDOBJ_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/foundobj}
dir="$cache/grpc-client-$VERSION"

if [ -x "$dir/venv/bin/python" ] && [ -f "$dir/stamp" ]; then
  exit 0
fi

python=${PYTHON:-python3}
command -v "$python" >/dev/null || { echo "setup: python3 is required for the gRPC test client" >&2; exit 1; }
echo "setup: installing grpcio $VERSION into $dir (the README tests' grpcurl, once)" >&2
rm -rf "$dir"
mkdir -p "$dir"
"$python" -m venv "$dir/venv.partial"
"$dir/venv.partial/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir \
  "grpcio==$VERSION" "grpcio-reflection==$VERSION"
mv "$dir/venv.partial" "$dir/venv"
touch "$dir/stamp"
echo "setup: gRPC test client ready in $dir/venv" >&2
