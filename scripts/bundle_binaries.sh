#!/usr/bin/env bash
# Copies built programs and the shared libraries they need (except the C and C++ runtimes)
# into one folder, so they run on a machine without the Debian -dev packages (e.g. a GPU host).
# Usage: scripts/bundle_binaries.sh BUILD_DIR OUT_DIR program...
#   then on the other machine: LD_LIBRARY_PATH=OUT_DIR/lib OUT_DIR/bin/program ...
# Also writes OUT_DIR.tar.xz (about a quarter of the folder; gzip made 40 %), what a device call
# carries when the folder and the tree together exceed its limit; bench/device/common.sh unpacks it.
set -euo pipefail
build=$1; out=$2; shift 2
mkdir -p "$out/bin" "$out/lib"
for program in "$@"; do
  cp "$build/$program" "$out/bin/"
  ldd "$build/$program" | awk '/=> \// {print $3}' | while read -r lib; do
    case "$(basename "$lib")" in
      libc.so*|libm.so*|libpthread.so*|libdl.so*|librt.so*|libresolv.so*|ld-linux*|libstdc++.so*|libgcc_s.so*|libcuda.so*) ;;
      *) cp -L "$lib" "$out/lib/" ;;
    esac
  done
done
tar -cJf "$out.tar.xz" -C "$(dirname "$out")" "$(basename "$out")"
du -sh "$out" "$out.tar.xz"
