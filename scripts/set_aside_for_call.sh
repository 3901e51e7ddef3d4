#!/usr/bin/env bash
# Lightens the working tree a device call copies (64 MiB with what it carries) by removing
# committed files that the call does not read (the paper-size archives for a map call, the
# map's archive for the CUDA tests), and puts them back after. Only files committed and
# unchanged are removed, so that git holds every byte set aside: --restore (or
# `git checkout -- PATH`) brings them back, also in a later session.
# Usage: scripts/set_aside_for_call.sh PATH...   remove the tracked files under PATH
#        scripts/set_aside_for_call.sh --restore put back every tracked file missing from the tree
# Exit 2 (nothing removed) when a PATH holds no tracked file or one with changes not committed.
set -euo pipefail
repo=${SET_ASIDE_REPO:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$repo"
[ $# -gt 0 ] || { echo "usage: scripts/set_aside_for_call.sh PATH... | --restore" >&2; exit 2; }
if [ "$1" = --restore ]; then
  missing=$(git ls-files --deleted | wc -l)
  git ls-files -z --deleted | xargs -0 -r git checkout --
  echo "set_aside_for_call: restored $missing file(s)"
  exit 0
fi
for path in "$@"; do
  [ -n "$(git ls-files -- "$path")" ] || { echo "set_aside_for_call: $path: no committed file there" >&2; exit 2; }
  if ! git diff --quiet HEAD -- "$path"; then
    echo "set_aside_for_call: $path has changes not committed: commit them first (git holds what is set aside)" >&2
    exit 2
  fi
done
for path in "$@"; do git ls-files -z -- "$path" | xargs -0 rm -f; done
echo "set_aside_for_call: set aside $*; put back with scripts/set_aside_for_call.sh --restore"
