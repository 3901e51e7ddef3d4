#pragma once
// How many threads a run takes when the scene leaves backend.threads at 0: the cores this process
// may use, less the other processes that are running now. Threads beyond the free cores gain
// nothing; the CPU backend's threads tolerate them (they fall back to one thread while one is
// descheduled, bench/RESULTS.md "A busy machine"), host-side OpenMP work does not.
#include <string>

namespace densus {

// The most threads a run takes (backend.threads, OMP_NUM_THREADS): above the logical CPUs of any
// node; tens of thousands of threads failed to start or crashed the OpenMP runtime.
constexpr int kMaxThreads = 1024;

struct ThreadChoice {
  int threads = 1;
  int cores = 1;          // the cores this process may run on (its affinity mask)
  int otherRunnable = 0;  // other runnable tasks seen (median of a few samples of /proc/loadavg)
  std::string reason;     // one line for the log and summary.json
};

// OMP_NUM_THREADS, when the user set it, wins (reason says so); otherwise max(1, cores - others).
// Throws InputError for an OMP_NUM_THREADS that is no whole number from 1 to kMaxThreads (the
// first of a list "8,2" counts).
ThreadChoice defaultThreadCount();

// Parses the 4th field of /proc/loadavg ("running/total") and returns running - 1 (this reader
// counts itself), or -1 if the text is not in that form.
int otherRunnableFromLoadavg(const std::string& loadavgText);

}  // namespace densus
