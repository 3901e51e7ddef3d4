#!/usr/bin/env bash
# scripts/set_aside_for_call.sh removes only committed, unchanged files (git holds them), and
# --restore puts every one back byte for byte; a path with uncommitted changes or no committed
# file is refused (exit 2) and nothing is removed.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: got '$2', expected '$3'"; fail=1; fi; }
aside() { SET_ASIDE_REPO="$t/repo" bash "$here/scripts/set_aside_for_call.sh" "$@" > /dev/null 2>&1; }
git init -q "$t/repo"
cd "$t/repo"
mkdir -p data/big data/kept
head -c 100000 /dev/urandom > data/big/a.tar.xz
echo b > data/big/b.txt
echo k > data/kept/k.txt
git add data
git -c user.name=t -c user.email=t@t commit -qm data
sum=$(cat data/big/a.tar.xz data/big/b.txt | md5sum)
echo notes > data/big/untracked.txt  # not git's: stays

aside data/big; check "set aside: exit 0" "$?" 0
check "its tracked files gone" "$(ls data/big)" "untracked.txt"
check "the others kept" "$(cat data/kept/k.txt)" "k"
aside --restore; check "restore: exit 0" "$?" 0
check "put back byte for byte" "$(cat data/big/a.tar.xz data/big/b.txt | md5sum)" "$sum"

echo changed >> data/big/b.txt
aside data/big; check "uncommitted changes: exit 2" "$?" 2
check "nothing removed" "$(ls data/big | wc -l)" 3
aside data/nothing; check "no committed file there: exit 2" "$?" 2
exit $fail
