#!/usr/bin/env bash
# scripts/carry_size.sh counts what a device call copies: tracked files and untracked ones git
# does not ignore, plus the ignored paths named, each file in whole 4 KiB blocks (the 9-byte
# .gitignore counts 4096); an ignored path not named does not count; over
# 64 MiB is exit 1, a named path that is missing exit 2.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: got '$2', expected '$3'"; fail=1; fi; }
git init -q "$t/repo"
cd "$t/repo"
echo "*.bundle" > .gitignore
truncate -s 1M tracked.bin
git add .gitignore tracked.bin
git -c user.name=t -c user.email=t@t commit -qm tree
truncate -s 2M pool.bundle      # ignored: counts only when named
truncate -s 512K untracked.txt  # untracked, not ignored: always copied
truncate -s 70M huge.bundle
size=$(( 1048576 + 524288 + 4096 ))
tree=$(awk -v b="$size" 'BEGIN {printf "%.1f MiB", b / 1048576}')
line=$(CARRY_REPO="$t/repo" bash "$here/scripts/carry_size.sh" pool.bundle); rc=$?
check "tree and the named path, against 64 MiB" "$line" \
  "carry: tree $tree + pool.bundle 2.0 MiB = $(awk -v b="$size" 'BEGIN {printf "%.1f MiB", (b + 2097152) / 1048576}') of 64 MiB ($(awk -v b="$size" 'BEGIN {printf "%.1f MiB", (67108864 - b - 2097152) / 1048576}') left)"
check "it fits: exit 0" "$rc" 0
CARRY_REPO="$t/repo" bash "$here/scripts/carry_size.sh" huge.bundle > /dev/null 2>&1
check "over 64 MiB: exit 1" "$?" 1
CARRY_REPO="$t/repo" bash "$here/scripts/carry_size.sh" missing.bundle > /dev/null 2>&1
check "a named path that is missing: exit 2" "$?" 2
exit $fail
