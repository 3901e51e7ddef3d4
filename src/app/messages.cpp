#include "messages.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "core/io/checkpoint.hpp"
#include "core/memory_budget.hpp"
#include "core/scene.hpp"
#include "core/simulation.hpp"

namespace densus {

std::string commandLineMessage(const std::exception& e) {
  const auto* directory = dynamic_cast<const RunDirectoryError*>(&e);
  if (directory == nullptr) return e.what();
  const std::string& dir = directory->directory();
  const char* option = directory->use() == RunDirectoryError::Use::Resume ? "--resume" : "--out";
  std::string out = option + (dir.empty() ? "" : " " + dir) + ": " + directory->problem();
  if (directory->kind() == RunDirectoryError::Problem::HoldsARun)
    out += "; choose another directory, pass --force to overwrite it, or --resume " + dir + " to continue it";
  if (directory->kind() == RunDirectoryError::Problem::Completed)
    out += " (--resume " + dir + " --end-strain S)";
  return out;
}

}  // namespace densus

namespace densus {

std::string printable(const std::string& message, std::size_t maxLength) {
  std::string out;
  auto escape = [&](unsigned char c) {
    char hex[8];
    std::snprintf(hex, sizeof hex, "\\x%02x", c);
    out += hex;
  };
  const std::size_t n = message.size();
  for (std::size_t k = 0; k < n && out.size() < maxLength;) {
    const auto c = static_cast<unsigned char>(message[k]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
      ++k;
      continue;
    }
    // A well-formed UTF-8 sequence of 2 to 4 bytes (a path with accents) is kept.
    const std::size_t length = c >= 0xc2 && c <= 0xdf ? 2 : c >= 0xe0 && c <= 0xef ? 3 : c >= 0xf0 && c <= 0xf4 ? 4 : 0;
    bool valid = length > 0 && k + length <= n;
    for (std::size_t m = 1; valid && m < length; ++m)
      valid = (static_cast<unsigned char>(message[k + m]) & 0xc0) == 0x80;
    if (valid) {
      out.append(message, k, length);
      k += length;
    } else {
      escape(c);
      ++k;
    }
  }
  if (out.size() >= maxLength) out += "...";
  return out;
}

std::string outOfMemoryMessage(const std::string& scenePath, const std::vector<std::string>& overrides,
                               const std::string& resumeDir) {
  // The largest arrays (pair blocks, CG vectors, neighbour lists) come to a few kB per particle.
  constexpr double kBytesPerParticle = 4e3;
  double particles = 0;
  try {
    if (!resumeDir.empty()) {
      particles = static_cast<double>(readCheckpoint((std::filesystem::path(resumeDir) / kCheckpointFile).string()).state.size());
    } else if (!scenePath.empty()) {
      const Scene scene = loadScene(scenePath, overrides, "--set");
      particles = spheresOfScene(scene);
    }
  } catch (...) {
    particles = 0;  // the message then gives no estimate
  }
  char text[512];
  if (particles > 0)
    std::snprintf(text, sizeof text,
                  "out of memory: %.4g particles need about %.2g GB (roughly %.0f kB per particle) and this "
                  "process could not get it; use fewer particles, a machine with more memory, or raise the "
                  "memory limit of the job",
                  particles, particles * kBytesPerParticle / 1e9, kBytesPerParticle / 1e3);
  else
    std::snprintf(text, sizeof text, "out of memory; use fewer particles or a machine with more memory");
  return text;
}

}  // namespace densus

namespace densus {

std::string jammedMessage(const RunOutcome& outcome, const std::string& outDir) {
  const JammingVerdict& v = outcome.jamming;
  const char* format =
                "densus: jammed at strain %.6g (step %lld, time %.6g t0, tau/sigma_r = %g): in the last "
                "%.4g viscous times eta_f/tau the strain advanced by %.3g, a mean rate gamma_dot eta_f/tau = "
                "%.3g below jamming.rate_floor = %g (a viscosity above %.3g); checkpoint %s; output in %s "
                "(densus run --resume %s watches a new window)";
  auto print = [&](char* out, std::size_t size) {
    return std::snprintf(out, size, format, v.endStrain, static_cast<long long>(outcome.steps), v.endTime,
                         outcome.stress, v.viscousTimes, v.strainAdvanced, v.meanRate,
                         outcome.criterion.rateFloor, 1 / outcome.criterion.rateFloor,
                         outcome.checkpointPath.c_str(), outDir.c_str(), outDir.c_str());
  };
  std::string text(static_cast<std::size_t>(std::max(print(nullptr, 0), 0)) + 1, '\0');
  print(text.data(), text.size());
  text.pop_back();
  return text;
}

}  // namespace densus
