#pragma once
// The CPU backend's threads. A solve runs a few short loops per CG iteration; with OpenMP each
// loop ends at a barrier, and on a core shared with another busy process a barrier waits a whole
// time slice for a thread the kernel has descheduled (two threads beside one busy job ran 2.7x
// slower than one). Here the calling thread and its helpers claim the chunks of a loop, each from
// its own segment first and then from the others': a helper that is descheduled before it claims
// leaves its share to the others, and the caller waits only for chunks already being worked on.
// Waiting threads spin briefly and then sleep, which frees their core for the thread being
// waited on.
//
// A chunk that a descheduled helper holds still stalls the caller for the rest of a time slice.
// The caller notices such a straggler (its wait for the last chunks much longer than its own
// share of the work took) and then runs the loops on half the threads for a while, halving again
// and backing off longer each time it recurs: beside other busy processes two threads fall back
// to one instead of losing a time slice at every loop, a large team loses at most half its
// threads to one stall, and alone the team keeps every thread.
//
// Results never depend on which thread ran a chunk: callers write per-chunk results to fixed
// slots (fixed-order reductions stay bitwise reproducible for any thread count).
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace densus::cpu {

class WorkTeam {
 public:
  WorkTeam() = default;
  ~WorkTeam();
  WorkTeam(const WorkTeam&) = delete;
  WorkTeam& operator=(const WorkTeam&) = delete;

  // Threads taking part in a loop, the caller included (helpers are started or stopped to match).
  void setThreads(int threads);
  int threads() const { return static_cast<int>(helpers_.size()) + 1; }

  // body(begin, end) over [0, n) in chunks of `chunk` items (the last may be shorter); returns
  // when every chunk is done. body must not throw.
  template <class Body>
  void forChunks(std::size_t n, std::size_t chunk, Body&& body) {
    if (n == 0) return;
    const std::size_t chunks = (n + chunk - 1) / chunk;
    if (helpers_.empty() || chunks == 1 || activeThreads() == 1) {  // the same chunks, on this thread
      for (std::size_t begin = 0; begin < n; begin += chunk) body(begin, begin + chunk < n ? begin + chunk : n);
      return;
    }
    struct Context { Body* body; std::size_t n, chunk; };
    Context context{&body, n, chunk};
    run(static_cast<std::uint32_t>(chunks), [](const void* c, std::uint32_t index) {
      const Context& ctx = *static_cast<const Context*>(c);
      const std::size_t begin = index * ctx.chunk;
      (*ctx.body)(begin, begin + ctx.chunk < ctx.n ? begin + ctx.chunk : ctx.n);
    }, &context);
  }

  // body(i) for every i in [0, n), in chunks sized for a few per thread.
  template <class Index, class Body>
  void parallelFor(Index n, Body&& body) {
    const auto count = static_cast<std::size_t>(n > 0 ? n : 0);
    forChunks(count, chunkFor(count), [&](std::size_t begin, std::size_t end) {
      for (std::size_t i = begin; i < end; ++i) body(static_cast<Index>(i));
    });
  }

  // A chunk giving about eight chunks per thread (load balance against claim cost), within the
  // claim word's limit of chunks.
  std::size_t chunkFor(std::size_t n) const;

 private:
  using Task = void (*)(const void* context, std::uint32_t chunk);
  // A job's chunks are split into one contiguous segment per thread, and each thread starts on
  // its own (the same particles, so the same data in its cache, as a static schedule) before it
  // takes what is left of the others'. A segment's claim word: job number (32 bits) | end (16) |
  // next unclaimed chunk (16); one compare-and-swap checks all three, so a helper that wakes
  // late can never take a chunk of a job that has already finished.
  static constexpr std::uint32_t kMaxChunks = 0xffff;
  struct alignas(64) Segment { std::atomic<std::uint64_t> word{0}; };
  struct alignas(64) Counter { std::atomic<std::uint32_t> value{0}; };

  void run(std::uint32_t chunks, Task task, const void* context);
  int activeThreads();  // all, or fewer during a back-off after a straggler
  void noteWait(std::chrono::steady_clock::duration own, std::chrono::steady_clock::duration tail);
  // Claims and runs chunks of `job`, from thread `self`'s segment first, until none is left.
  void work(std::uint32_t job, int self);
  void helperLoop(int self);
  void stopHelpers();

  std::vector<std::thread> helpers_;
  std::vector<Segment> segments_;
  Counter posted_;  // the job number helpers wait on
  Counter done_;    // chunks of the current job finished
  std::atomic<bool> stop_{false};
  Task task_ = nullptr;
  const void* context_ = nullptr;
  std::uint32_t offset_ = 0;  // index of the job's first chunk in the caller's loop
  std::uint32_t count_ = 0;   // chunks in the current job
  std::atomic<int> active_{1};  // threads taking part in the current job (helpers 1..active-1)
  std::uint32_t job_ = 0;

  // Straggler back-off (used by the caller only).
  std::chrono::steady_clock::time_point reducedUntil_{}, lastStraggler_{};
  std::chrono::steady_clock::duration backoff_{};
  int halvings_ = 0;  // of the team during the back-off
  std::int64_t stragglers_ = 0;

 public:
  // Stragglers seen (each started a back-off), for the bench and the tests.
  std::int64_t stragglers() const { return stragglers_; }

 private:
  // Sleeping: helpers waiting for a job, the caller waiting for the last chunks.
  std::mutex mutex_;
  std::condition_variable jobPosted_, jobFinished_;
  std::atomic<int> sleepingHelpers_{0};
  std::atomic<bool> callerSleeping_{false};
};

}  // namespace densus::cpu
