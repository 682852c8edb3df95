# Source this to build and run the tch crates by hand: `. scripts/env.sh`.
# It reads what scripts/setup.sh installed (run that first; `make setup` does).
_foundobj_cache=${FOUNDOBJ_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/foundobj}
if [ -f "$_foundobj_cache/torch-2.13.0/env" ]; then
  . "$_foundobj_cache/torch-2.13.0/env"
else
  echo "scripts/env.sh: libtorch is not installed; run scripts/setup.sh (or make setup)" >&2
  return 1 2>/dev/null || exit 1
fi
unset _foundobj_cache
