# Sourced by the device scripts: the carried binaries (.device, scripts/bundle_binaries.sh), the
# card and the host, the steady N = 1000 start, and a bench_throughput with a time limit.
export LD_LIBRARY_PATH=$PWD/.device/lib
B=$PWD/.device/bin
{ nvidia-smi -L; nvidia-smi --query-gpu=driver_version --format=csv,noheader; nproc; date -u; } > "$out/gpu.txt" 2>&1
conf=(scenes/default.toml --set control.value=1.0 --configuration bench/data/spheres_N1000_phi050_tau1_strain10.conf)
tp() { timeout "${TP_LIMIT:-120}" "$B/bench_throughput" "$@"; }
# Everything under $out in one archive (a device call brings back only a few files).
pack() { tar czf "$out/all.tgz" -C "$out" --exclude all.tgz . 2>/dev/null; }
# The CUDA tests (GoogleTest filter, default every Cuda* case) into cuda_tests.log, exit code last.
cuda_tests() {
  timeout "${TEST_LIMIT:-200}" "$B/densus_tests" --gtest_filter="${1:-Cuda*}" > "$out/cuda_tests.log" 2>&1
  echo "rc=$?" >> "$out/cuda_tests.log"
}
