// The memory check a run makes before it builds its state: a count that cannot fit in what the
// process may use is refused with the numbers, one that fits is not; the CPU backend is judged by
// all it needs, the CUDA backend by the host's share (its pair data are on the card).
#include <gtest/gtest.h>

#include <unistd.h>

#include <string>

#include "core/memory_budget.hpp"
#include "core/scene.hpp"

namespace {

using densus::checkParticlesFitInMemory;
using densus::MemoryLimit;

// The check's message, or "no error".
std::string refusal(double particles, const std::string& backend, const MemoryLimit& limit, const std::string& what) {
  try {
    checkParticlesFitInMemory(particles, backend, limit, what);
  } catch (const densus::InputError& e) {
    return e.what();
  }
  return "no error";
}

TEST(MemoryBudget, ACountBeyondTheLimitIsRefusedWithTheNumbersAndOneWithinIsNot) {
  const MemoryLimit limit{1e9, "the test's limit"};
  // 2 kB per particle: 5e5 particles are exactly 1 GB, one more is too many.
  EXPECT_NO_THROW(checkParticlesFitInMemory(5e5, "cpu", limit, "particles.count = 500000"));
  EXPECT_EQ(refusal(2e6, "cpu", limit, "particles.count = 2000000"),
            "particles.count = 2000000: 2e+06 particles need at least 4 GB on the CPU backend (2 kB each), "
            "and this process may use 1 GB (the test's limit); use fewer particles, or a machine or job "
            "with more memory");
  // Another backend: the host's share only, 0.2 kB per particle.
  EXPECT_NO_THROW(checkParticlesFitInMemory(2e6, "cuda", limit, "particles.count = 2000000"));
  EXPECT_NO_THROW(checkParticlesFitInMemory(5e6, "cuda", limit, "particles.count = 5000000"));
  EXPECT_EQ(refusal(2e7, "cuda", limit, "particles.count = 20000000"),
            "particles.count = 20000000: 2e+07 particles need at least 4 GB of host memory with the cuda "
            "backend (placed and relaxed on the host before the card holds them, 0.2 kB each), and this "
            "process may use 1 GB (the test's limit); use fewer particles, or a machine or job with more "
            "memory");
  EXPECT_NO_THROW(checkParticlesFitInMemory(2e6, "cpu", MemoryLimit{}, "no limit known"));
}

TEST(MemoryBudget, TheProcessLimitIsAtMostThePhysicalMemory) {
  const MemoryLimit limit = densus::processMemoryLimit();
  const double physical = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * ::sysconf(_SC_PAGESIZE);
  EXPECT_GT(limit.bytes, 0.0);
  EXPECT_LE(limit.bytes, physical);
  EXPECT_FALSE(limit.source.empty());
}

}  // namespace
