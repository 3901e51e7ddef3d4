// The CPU backend's threads: every index of a loop runs exactly once for any thread count and
// any number of chunks (more than one claim word holds included), results written to fixed
// slots do not depend on the threads, and a straggling helper halves the team for a while.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "backends/cpu/work_team.hpp"

namespace densus::cpu {
namespace {

TEST(WorkTeam, EveryIndexRunsOnceForAnyThreadCount) {
  for (int threads : {1, 2, 3, 4}) {
    WorkTeam team;
    team.setThreads(threads);
    EXPECT_EQ(team.threads(), threads);
    for (std::size_t n : {0, 1, 7, 64, 1000, 12345}) {
      std::vector<std::atomic<int>> hits(n);
      team.parallelFor(n, [&](std::size_t i) { hits[i].fetch_add(1); });
      for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "threads " << threads << " n " << n << " i " << i;
    }
  }
}

TEST(WorkTeam, ChunksCoverTheRangeInOrderOfTheirIndex) {
  WorkTeam team;
  team.setThreads(3);
  // 70001 chunks of one item: more than the 65535 chunks one job holds, so several jobs.
  for (std::size_t chunk : {1, 3, 256}) {
    const std::size_t n = 70001;
    std::vector<std::atomic<int>> hits(n);
    std::atomic<bool> badChunk{false};
    team.forChunks(n, chunk, [&](std::size_t begin, std::size_t end) {
      if (begin % chunk != 0 || end > n || (end - begin != chunk && end != n)) badChunk = true;
      for (std::size_t i = begin; i < end; ++i) hits[i].fetch_add(1);
    });
    EXPECT_FALSE(badChunk) << "chunk " << chunk;
    for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "chunk " << chunk << " i " << i;
  }
}

TEST(WorkTeam, ManyShortLoopsInARowLoseAndRepeatNothing) {
  // Helpers that wake late must never run a chunk of a loop that has finished: each loop adds
  // its own number, so a chunk run twice or in the wrong loop changes the totals.
  WorkTeam team;
  team.setThreads(2);
  const std::size_t n = 40;
  std::vector<long> total(n, 0);
  const int loops = 20000;
  for (int loop = 1; loop <= loops; ++loop) team.parallelFor(n, [&](std::size_t i) { total[i] += loop; });
  for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(total[i], static_cast<long>(loops) * (loops + 1) / 2);
}

TEST(WorkTeam, ResultsInFixedSlotsDoNotDependOnTheThreads) {
  auto blockSums = [](int threads) {
    WorkTeam team;
    team.setThreads(threads);
    std::vector<double> partial(100);
    team.forChunks(100 * 37, 37, [&](std::size_t begin, std::size_t end) {
      double s = 0;
      for (std::size_t i = begin; i < end; ++i) s += std::sin(0.001 * static_cast<double>(i));
      partial[begin / 37] = s;
    });
    double total = 0;
    for (double p : partial) total += p;
    return total;
  };
  const double one = blockSums(1);
  for (int threads : {2, 3, 4}) EXPECT_EQ(blockSums(threads), one) << threads << " threads";
}

TEST(WorkTeam, ThreadCountCanChangeBetweenLoops) {
  WorkTeam team;
  for (int threads : {4, 1, 2, 2, 3}) {
    team.setThreads(threads);
    EXPECT_EQ(team.threads(), threads);
    std::atomic<int> count{0};
    team.parallelFor(500, [&](int) { count.fetch_add(1); });
    EXPECT_EQ(count.load(), 500);
  }
}

TEST(WorkTeam, AStragglingHelperHalvesTheTeamForTheNextLoops) {
  // A helper stalled inside a chunk (as when the kernel deschedules it) holds the caller far
  // longer than the caller's own share took: the team then runs loops on half its threads (two
  // threads: the caller alone).
  for (int threads : {2, 4}) {
    WorkTeam team;
    team.setThreads(threads);
    const auto caller = std::this_thread::get_id();
    std::atomic<bool> stalled{false};
    // Items of a few microseconds each, so that a loop lasts long enough for a sleeping helper
    // to wake and join it.
    auto busy = [] {
      const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(3);
      while (std::chrono::steady_clock::now() < until) {
      }
    };
    for (int attempt = 0; attempt < 2000 && !stalled; ++attempt)
      team.parallelFor(64, [&](std::size_t) {
        busy();
        if (std::this_thread::get_id() != caller && !stalled.exchange(true))
          std::this_thread::sleep_for(std::chrono::milliseconds(5));
      });
    ASSERT_TRUE(stalled.load()) << "no helper ever took a chunk, " << threads << " threads";
    EXPECT_GE(team.stragglers(), 1);
    std::mutex mutex;
    std::set<std::thread::id> used;
    team.parallelFor(64, [&](std::size_t) {
      busy();
      std::lock_guard<std::mutex> lock(mutex);
      used.insert(std::this_thread::get_id());
    });
    EXPECT_LE(static_cast<int>(used.size()), threads / 2) << "the loop after a straggler used too many threads";
  }
}

}  // namespace
}  // namespace densus::cpu
