#include "work_team.hpp"

#include <algorithm>
#include <chrono>

namespace densus::cpu {
namespace {

// How long a waiting thread spins before it sleeps. Alone, the caller's serial work between a
// solve's loops takes a microsecond or two and spinning keeps the hand-over short; a longer wait
// means the thread waited for is descheduled or busy elsewhere, and sleeping gives it this core
// (a helper spinning 100 us instead made 2 threads beside two busy processes 10% slower than 1).
constexpr auto kHelperSpin = std::chrono::microseconds(10);  // a helper waiting for a loop
constexpr auto kCallerSpin = std::chrono::microseconds(20);   // the caller waiting for chunks

// A wait for the last chunks longer than this and than twice the caller's own share marks a
// straggler: far beyond any imbalance of equal chunks, well below a scheduler time slice (ms).
constexpr auto kStragglerWait = std::chrono::microseconds(200);
// Run on half the threads (halving again while stragglers recur) for this long after a
// straggler, doubling while they recur, back to the shortest once the team has run this long
// without one.
constexpr auto kShortestBackoff = std::chrono::milliseconds(20);
constexpr auto kLongestBackoff = std::chrono::milliseconds(640);
constexpr auto kCalm = std::chrono::milliseconds(1000);

constexpr std::uint64_t kFieldMask = 0xffff;

inline void relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Spins until ready() or the budget is spent; true if ready.
template <class Ready>
bool spinFor(std::chrono::microseconds budget, Ready&& ready) {
  const auto end = std::chrono::steady_clock::now() + budget;
  for (unsigned i = 0;; ++i) {
    if (ready()) return true;
    relax();
    if ((i & 63) == 63 && std::chrono::steady_clock::now() >= end) return false;
  }
}

}  // namespace

WorkTeam::~WorkTeam() { stopHelpers(); }

void WorkTeam::setThreads(int threads) {
  const std::size_t wanted = threads > 1 ? static_cast<std::size_t>(threads - 1) : 0;
  if (wanted == helpers_.size()) return;
  stopHelpers();
  stop_.store(false);
  segments_ = std::vector<Segment>(wanted + 1);
  for (std::size_t h = 0; h < wanted; ++h) helpers_.emplace_back([this, h] { helperLoop(static_cast<int>(h) + 1); });
}

void WorkTeam::stopHelpers() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_.store(true);
  }
  jobPosted_.notify_all();
  for (std::thread& t : helpers_) t.join();
  helpers_.clear();
}

std::size_t WorkTeam::chunkFor(std::size_t n) const {
  const std::size_t target = 8 * static_cast<std::size_t>(threads());
  const std::size_t chunk = (n + target - 1) / target;
  return std::max({chunk, std::size_t{1}, (n + kMaxChunks - 1) / kMaxChunks});
}

void WorkTeam::run(std::uint32_t chunks, Task task, const void* context) {
  const auto threads = static_cast<std::uint32_t>(activeThreads());
  active_.store(static_cast<int>(threads));
  // Jobs of more chunks than a claim word holds run as several jobs (chunk indices continue).
  for (std::uint32_t first = 0; first < chunks; first += kMaxChunks) {
    const std::uint32_t count = std::min(chunks - first, kMaxChunks);
    task_ = task;
    context_ = context;
    offset_ = first;
    count_ = count;
    done_.value.store(0, std::memory_order_relaxed);
    const std::uint64_t job = ++job_;
    for (std::uint32_t s = 0; s < threads; ++s) {
      const std::uint64_t begin = s * count / threads, end = (s + 1) * count / threads;
      segments_[s].word.store(job << 32 | end << 16 | begin);
    }
    posted_.value.store(job_);  // seq_cst: ordered before reading the sleepers
    if (sleepingHelpers_.load() > 0) {
      std::lock_guard<std::mutex> lock(mutex_);
      jobPosted_.notify_all();
    }
    const auto start = std::chrono::steady_clock::now();
    work(job_, 0);
    const auto ranOut = std::chrono::steady_clock::now();
    auto finished = [&] { return done_.value.load() == count; };
    if (!spinFor(kCallerSpin, finished)) {
      std::unique_lock<std::mutex> lock(mutex_);
      callerSleeping_.store(true);
      jobFinished_.wait(lock, finished);
      callerSleeping_.store(false);
      lock.unlock();
      noteWait(ranOut - start, std::chrono::steady_clock::now() - ranOut);
    }
  }
}

int WorkTeam::activeThreads() {
  const int all = threads();
  if (all == 1 || reducedUntil_ <= std::chrono::steady_clock::now()) return all;
  return std::max(1, all >> halvings_);
}

void WorkTeam::noteWait(std::chrono::steady_clock::duration own, std::chrono::steady_clock::duration tail) {
  if (tail < kStragglerWait || tail < 2 * own) return;
  const auto now = std::chrono::steady_clock::now();
  const bool recurring = now - lastStraggler_ < kCalm;
  backoff_ = recurring ? std::min<std::chrono::steady_clock::duration>(2 * backoff_, kLongestBackoff)
                       : std::chrono::steady_clock::duration(kShortestBackoff);
  halvings_ = recurring ? std::min(halvings_ + 1, 30) : 1;
  lastStraggler_ = now;
  reducedUntil_ = now + backoff_;
  ++stragglers_;
}

void WorkTeam::work(std::uint32_t job, int self) {
  // A late helper may read the active count of a later job: segments beyond this job's hold
  // another job number and are skipped, segments missed are taken by the others.
  const int threads = active_.load();
  for (int k = 0; k < threads; ++k) {
    std::atomic<std::uint64_t>& word = segments_[(self + k) % threads].word;
    std::uint64_t c = word.load(std::memory_order_acquire);
    for (;;) {
      if ((c >> 32) != job || (c & kFieldMask) >= (c >> 16 & kFieldMask)) break;
      if (!word.compare_exchange_weak(c, c + 1, std::memory_order_acq_rel, std::memory_order_acquire)) continue;
      // The claim succeeded, so the job is still this one: its task, context and count stay
      // valid until its last chunk is counted done (read them before counting this one).
      const std::uint32_t count = count_;
      task_(context_, offset_ + static_cast<std::uint32_t>(c & kFieldMask));
      if (done_.value.fetch_add(1) + 1 == count && callerSleeping_.load()) {
        std::lock_guard<std::mutex> lock(mutex_);
        jobFinished_.notify_one();
      }
      c = word.load(std::memory_order_acquire);
    }
  }
}

void WorkTeam::helperLoop(int self) {
  std::uint32_t seen = posted_.value.load();
  for (;;) {
    std::uint32_t job = 0;
    auto posted = [&] {
      job = posted_.value.load();
      return stop_.load() || job != seen;
    };
    if (!spinFor(kHelperSpin, posted)) {
      std::unique_lock<std::mutex> lock(mutex_);
      sleepingHelpers_.fetch_add(1);
      jobPosted_.wait(lock, posted);
      sleepingHelpers_.fetch_sub(1);
    }
    if (stop_.load()) return;
    seen = job;
    if (self < active_.load()) work(job, self);
  }
}

}  // namespace densus::cpu
