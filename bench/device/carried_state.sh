# Sourced by bench/device/common.sh (and by tests/device_scripts/carried_state_test.sh).
# Unpack the carried archive SAVED (holding the folder NAME) into DIR, unless DIR/NAME is the
# state an earlier call on this same machine (still warm) continued from that very archive:
# then that state is the newer one and is kept, so that calls in a row need no taking in between.
# A machine that is fresh, or an archive that has changed since (taken in and carried anew),
# unpacks the archive.
continue_or_unpack() {
  local saved=$1 dir=$2 name=$3 sum mark
  [ -f "$saved" ] || return 0
  sum=$(sha256sum "$saved" | cut -c1-64); mark=$dir/.$name.unpacked_from
  if [ -d "$dir/$name" ] && [ "$(cat "$mark" 2>/dev/null)" = "$sum" ]; then
    echo "# $name: continuing the state an earlier call on this machine left (carried archive unchanged)"
  else
    rm -rf "${dir:?}/$name" && tar xJf "$saved" -C "$dir" && echo "$sum" > "$mark"
    echo "# $name: unpacked from $saved"
  fi
}
