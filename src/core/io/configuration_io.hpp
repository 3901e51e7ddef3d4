#pragma once
// Plain-text configurations (the exchange format with other implementations):
//   lines starting with '#' are comments; then one line "N Lx Ly Lz shift";
//   then N lines "x y z radius partner" (partner = index of the dimer partner, or -1).
#include <string>
#include <vector>

#include "physics/vec3.hpp"

namespace densus {

struct TextConfiguration {
  double Lx = 0, Ly = 0, Lz = 0, shift = 0;
  std::vector<Vec3> position;
  std::vector<double> radius;
  std::vector<int> partner;
  std::vector<int> line;  // line of each particle in the file read (empty when built in code)
};

// Throws InputError naming the file, the line and what is wrong (truncated, non-numeric,
// non-cubic box, radius <= 0, particle outside [0, L), partner out of range or not mutual,
// shift outside [0, L)).
TextConfiguration readConfiguration(const std::string& path);

// Writes atomically (temporary file + rename); refuses to replace an existing file unless
// overwrite is set (InputError). Full double precision (%.17g).
void writeConfiguration(const std::string& path, const TextConfiguration& config, bool overwrite,
                        const std::string& comment = "");

// Writes `content` to `path` through a temporary file in the same directory and a rename, so
// readers never see a half-written file. Refuses to replace an existing file unless overwrite is
// set (InputError); system failures (disk full, permissions) throw std::runtime_error.
// Shared by writeConfiguration and writeSummary.
void writeFileAtomically(const std::string& path, const std::string& content, bool overwrite);

}  // namespace densus
