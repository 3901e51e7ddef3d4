#pragma once
// O(N) neighbour search on the host, exact under any Lees–Edwards shift (PHYSICS.md §2.5): the
// initial state, the run's diagnostics and dimer observables, and the CPU backend use it.
#include <cstdint>
#include <functional>
#include <vector>

#include "physics/box.hpp"
#include "physics/vec3.hpp"

namespace densus {

struct PairList {
  std::vector<std::uint32_t> i, j;  // i < j, sorted by (i, j)
  std::size_t size() const { return i.size(); }
};

// All pairs (i < j, not dimer partners) with |r_ij| < (a_i + a_j)(1 + hRange/2) + skin under the
// minimum image. Cell list with cells at least as wide as the largest such distance; rows that
// cross the y boundary are searched around the position shifted by the Lees–Edwards offset.
// Falls back to the O(N^2) search when the box holds fewer than 3 cells in a direction.
// forEachRow(n, row) runs row(i) for i in [0, n), in any order and on any threads; the default
// is an OpenMP loop, a backend passes its own threads.
using ParallelRows = std::function<void(std::size_t n, const std::function<void(std::size_t)>& row)>;
PairList buildPairList(const std::vector<Vec3>& position, const std::vector<double>& radius,
                       const std::vector<int>& partner, const LeesEdwardsBox& box, double hRange,
                       double skin, const ParallelRows& forEachRow = {});

// Cells per side of the search grid (this one and the CUDA backend's): as many cells at least
// `reach` wide as fit in L, but at most 8 per particle in all. A dilute box would otherwise take
// memory and time by its volume (1000 spheres at phi = 1e-6: 3·10^8 cells, 1.3 GB; at 1e-8 an
// int overflow and out of memory); wider cells find the same pairs, and the list is sorted by
// (i, j), so it is the same list. Scenes above phi of about 0.02 never meet the cap. Under 3,
// the O(N^2) search.
int cellsPerSide(double L, double reach, std::size_t n);

// The same set by brute force (tests and small boxes).
PairList bruteForcePairList(const std::vector<Vec3>& position, const std::vector<double>& radius,
                            const std::vector<int>& partner, const LeesEdwardsBox& box,
                            double hRange, double skin);

}  // namespace densus
