#pragma once
// Run summary (summary.json): wall time and call counts per phase and per effect, storage per
// effect, CG statistics. The test of "effects that are off cost nothing" reads it.
#include <cstdint>
#include <map>
#include <string>

namespace densus {

struct PhaseCounter {
  std::int64_t calls = 0;
  double seconds = 0;
};

struct RunSummary {
  std::map<std::string, PhaseCounter> phases;   // "neighbour_search", "resistance_apply", ...
  std::map<std::string, PhaseCounter> effects;  // "lubrication", "contact", "repulsion", ...
  std::map<std::string, std::int64_t> storage_bytes;  // per effect
  std::map<std::string, double> values;         // wall_seconds, steps, strain, cg_* ...
  std::map<std::string, std::string> info;      // backend, scene path, version, status ...
};

std::string summaryToJson(const RunSummary& summary);
// Atomic write (temporary file + rename).
void writeSummary(const std::string& path, const RunSummary& summary);

}  // namespace densus
