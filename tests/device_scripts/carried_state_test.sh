#!/usr/bin/env bash
# The device scripts' handling of carried state: continue_or_unpack (bench/device/carried_state.sh)
# keeps the state a call before left only when the carried archive is the one that state was
# unpacked from, and bench/device/split_for_return.sh's parts join back into the same archive.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
source "$here/bench/device/carried_state.sh"
t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
fail=0
check() { if [ "$2" = "$3" ]; then echo "ok: $1"; else echo "FAILED: $1: got '$2', expected '$3'"; fail=1; fi; }
archive() { mkdir -p "$t/src/run" && echo "$1" > "$t/src/run/state" && tar cJf "$t/run.tar.xz" -C "$t/src" run; }
mkdir -p "$t/work"
archive carried-1
continue_or_unpack "$t/run.tar.xz" "$t/work" run > /dev/null
check "a fresh machine unpacks the carried archive" "$(cat "$t/work/run/state")" carried-1
echo advanced-by-a-call > "$t/work/run/state"
echo left-over > "$t/work/run/stale"
continue_or_unpack "$t/run.tar.xz" "$t/work" run > /dev/null
check "the same archive again keeps the state the call before left" "$(cat "$t/work/run/state")" advanced-by-a-call
archive carried-2
continue_or_unpack "$t/run.tar.xz" "$t/work" run > /dev/null
check "a changed archive replaces that state" "$(cat "$t/work/run/state")" carried-2
check "and nothing of the old state stays" "$([ -e "$t/work/run/stale" ] && echo stays || echo gone)" gone
rm -rf "$t/work/run"
continue_or_unpack "$t/run.tar.xz" "$t/work" run > /dev/null
check "a mark without its folder unpacks again" "$(cat "$t/work/run/state")" carried-2
rm -f "$t/missing.tar.xz"
continue_or_unpack "$t/missing.tar.xz" "$t/work" other > /dev/null
check "no archive carried: nothing unpacked, no error" "$([ -e "$t/work/other" ] && echo made || echo none)" none
# 40 MiB of incompressible bytes: three parts of at most 15 MiB that join into the same file.
head -c $((40 * 1024 * 1024)) /dev/urandom > "$t/big.tar.xz"
sum=$(sha256sum < "$t/big.tar.xz")
bash "$here/bench/device/split_for_return.sh" "$t/big.tar.xz" 2> /dev/null
check "a file over 15 MiB is split into parts" "$(ls "$t"/big.tar.xz.part-* | wc -l) $([ -e "$t/big.tar.xz" ] && echo kept || echo removed)" "3 removed"
largest=$(stat -c %s "$t"/big.tar.xz.part-* | sort -n | tail -1)
check "no part is over 15 MiB" "$([ "$largest" -le $((15 * 1024 * 1024)) ] && echo yes || echo no)" yes
check "the parts join into the same file" "$(cat "$t"/big.tar.xz.part-* | sha256sum)" "$sum"
head -c 1000 /dev/urandom > "$t/small.tar.xz"
bash "$here/bench/device/split_for_return.sh" "$t/small.tar.xz" 2> /dev/null
check "a small file is left whole" "$([ -e "$t/small.tar.xz" ] && ! ls "$t"/small.tar.xz.part-* > /dev/null 2>&1 && echo whole || echo split)" whole
exit $fail
