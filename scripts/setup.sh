#!/usr/bin/env bash
# Idempotent setup: installs the pinned libtorch (from the PyPI torch wheel) into a versioned
# cache folder outside the work tree and prints nothing else when it is already there.
#
#   FOUNDOBJ_CACHE   cache root (default: ${XDG_CACHE_HOME:-$HOME/.cache}/foundobj)
#
# Result: $FOUNDOBJ_CACHE/torch-$TORCH_VERSION/venv with torch installed, and the file
# $FOUNDOBJ_CACHE/torch-$TORCH_VERSION/env that scripts/env.sh reads (LIBTORCH=...).
set -euo pipefail

TORCH_VERSION=2.13.0
cache=${FOUNDOBJ_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/foundobj}
dir="$cache/torch-$TORCH_VERSION"
stamp="$dir/env"

if [ -f "$stamp" ]; then
  # shellcheck disable=SC1090
  . "$stamp"
  if [ -f "$LIBTORCH/lib/libtorch_cpu.so" ]; then
    exit 0
  fi
  echo "setup: $stamp points at a missing libtorch, reinstalling" >&2
  rm -f "$stamp"
fi

python=${PYTHON:-python3}
command -v "$python" >/dev/null || { echo "setup: python3 is required to install libtorch from PyPI" >&2; exit 1; }

echo "setup: installing torch==$TORCH_VERSION into $dir (about 4.6 GB, once)" >&2
mkdir -p "$dir"
tmp="$dir/venv.partial"
rm -rf "$tmp"
"$python" -m venv "$tmp"
# libtorch_cpu.so needs libcudart/libcupti from the nvidia wheels: install with dependencies.
"$tmp/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir "torch==$TORCH_VERSION"
rm -rf "$dir/venv"
mv "$tmp" "$dir/venv"
# The venv's scripts hard-code the partial path; the library folder is all that is used.
libtorch=$(find "$dir/venv/lib" -maxdepth 4 -type d -path '*site-packages/torch' | head -n 1)
[ -f "$libtorch/lib/libtorch_cpu.so" ] || { echo "setup: torch wheel has no lib/libtorch_cpu.so under $libtorch" >&2; exit 1; }
printf 'LIBTORCH=%s\nLIBTORCH_CXX11_ABI=1\nexport LIBTORCH LIBTORCH_CXX11_ABI\n' "$libtorch" >"$stamp.tmp"
mv "$stamp.tmp" "$stamp"
echo "setup: libtorch ready at $libtorch" >&2
