#pragma once
// Whether a run's particles can fit in the memory this process may use, asked before the state is
// built: a count with a few zeros too many (10^8 spheres on a workstation) would otherwise spend
// minutes placing particles and then be killed by the kernel's out-of-memory killer, or push a
// shared node into swap, instead of ending with a message.
#include <string>

#include "scene.hpp"

namespace densus {

// The least the CPU backend needs per particle: the default scene's peak resident memory (φ = 0.5
// spheres, 2 threads) is 3.7 kB per particle at 2·10^4 and 2.7 kB at 10^5 (fixed costs weigh
// less as N grows); rounded down, so that the check refuses only runs that cannot fit.
constexpr double kLeastBytesPerParticleCpu = 2e3;
// The least any backend needs on the host: the initial state is placed and relaxed there for
// every backend (bench/bench_host_memory: 209 bytes per particle for 10^5 spheres at φ = 0.5,
// 226 at φ = 0.6, 251 for 5·10^4 α = 2 dimers); a GPU backend's pair data are on the card, not counted here.
constexpr double kLeastHostBytesPerParticle = 200;

// The spheres a scene's particles.count stands for: two per dimer.
double spheresOfScene(const Scene& scene);

struct MemoryLimit {
  double bytes = 0;    // the smallest of the limits below that is set
  std::string source;  // which one, for the message: "physical memory", "cgroup memory.max", ...
};

// The memory this process may use: the machine's physical memory, the control group's limit
// (cgroup v2 memory.max, v1 memory.limit_in_bytes; what Slurm and containers set) and the
// address-space limit (RLIMIT_AS, `ulimit -v`), whichever is smallest.
MemoryLimit processMemoryLimit();

// Throws InputError, its message starting with `what` (the field or file the count comes from),
// when `particles` particles need more than `limit`: on the CPU backend everything, on another
// backend the host's share (the card's memory is the backend's to report when it runs out).
void checkParticlesFitInMemory(double particles, const std::string& backend, const MemoryLimit& limit,
                               const std::string& what);

}  // namespace densus
