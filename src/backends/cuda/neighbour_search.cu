// Neighbour search on the device, the same algorithm and the same list as core/pair_search.cpp: cells
// at least `reach` wide (core's cellsPerSide), particles sorted by cell, each particle searches the
// 27 cells around it (the y-boundary rows around x -/+ shift), count pass, exclusive scan, fill
// pass, then each particle's j's sorted. Under 3 cells a side, the O(N^2) search.
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/pair_search.hpp"
#include "launchers.cuh"

namespace densus::cuda {
namespace {

using detail::threadIndex;

struct Search {
  const Vec3* position;
  const double* radius;
  const int* partner;
  LeesEdwardsBox box;
  double hRange, skin;
  int m;         // cells per side
  double w;      // cell width
  const int* cellStart;          // m^3 + 1 entries
  const std::uint32_t* members;  // particles sorted by cell (stable: increasing within a cell)
};

__device__ inline bool withinRange(const Search& s, std::uint32_t i, std::uint32_t j) {
  const Vec3 d = s.box.minimumImage(s.position[j] - s.position[i]);
  const double cutoff = (s.radius[i] + s.radius[j]) * (1 + 0.5 * s.hRange) + s.skin;
  return dot(d, d) < cutoff * cutoff;
}

__device__ inline int cellOf(const Search& s, double c) {
  return min(s.m - 1, max(0, static_cast<int>(c / s.w)));
}

// core/pair_search.cpp `visit`: the candidates j > i of particle i, in cell order.
template <class Emit>
__device__ void visitCandidates(const Search& s, std::uint32_t i, Emit&& emit) {
  const int m = s.m;
  const Vec3 r = s.position[i];
  const int cy = cellOf(s, r.y), cz = cellOf(s, r.z);
  for (int dy = -1; dy <= 1; ++dy) {
    int y = cy + dy;
    double xOffset = 0;
    if (y >= m) { y -= m; xOffset = -s.box.shift; }
    if (y < 0) { y += m; xOffset = s.box.shift; }
    const int cx = cellOf(s, s.box.wrapCoordinate(r.x + xOffset));
    for (int dx = -1; dx <= 1; ++dx) {
      const int x = (cx + dx + m) % m;
      for (int dz = -1; dz <= 1; ++dz) {
        const int z = (cz + dz + m) % m;
        const int c = (x * m + y) * m + z;
        for (int k = s.cellStart[c]; k < s.cellStart[c + 1]; ++k) {
          const std::uint32_t j = s.members[k];
          if (j <= i || s.partner[i] == static_cast<int>(j)) continue;
          if (withinRange(s, i, j)) emit(j);
        }
      }
    }
  }
}

// Cell of each particle (same cellOf as the CPU) and the identity order for the sort.
__global__ void cellIndexKernel(std::size_t n, Search s, int* cell, std::uint32_t* order) {
  const std::size_t p = threadIndex();
  if (p >= n) return;
  const Vec3 r = s.position[p];
  cell[p] = (cellOf(s, r.x) * s.m + cellOf(s, r.y)) * s.m + cellOf(s, r.z);
  order[p] = static_cast<std::uint32_t>(p);
}

// First index of each value v in a sorted array: out[v] = lower_bound(sorted, v), v in [0, count).
template <class T, class Out>
__global__ void lowerBoundKernel(std::size_t count, const T* sorted, std::size_t size, Out* out) {
  const std::size_t v = threadIndex();
  if (v >= count) return;
  std::size_t lo = 0, hi = size;
  while (lo < hi) {
    const std::size_t mid = lo + (hi - lo) / 2;
    if (static_cast<std::size_t>(sorted[mid]) < v) lo = mid + 1;
    else hi = mid;
  }
  out[v] = static_cast<Out>(lo);
}

// Count pass: how many pairs particle i heads.
__global__ void countCellPairsKernel(std::size_t n, Search s, std::uint32_t* count) {
  const std::size_t i = threadIndex();
  if (i >= n) return;
  std::uint32_t c = 0;
  visitCandidates(s, static_cast<std::uint32_t>(i), [&](std::uint32_t) { ++c; });
  count[i] = c;
}

// Insertion sort of one particle's few j's (rows hold tens of entries).
__device__ inline void sortSegment(std::uint32_t* a, std::size_t begin, std::size_t end) {
  for (std::size_t x = begin + 1; x < end; ++x) {
    const std::uint32_t v = a[x];
    std::size_t y = x;
    while (y > begin && a[y - 1] > v) { a[y] = a[y - 1]; --y; }
    a[y] = v;
  }
}

// Fill pass: particle i writes its j's at start[i], sorts them and writes i beside them.
__global__ void fillCellPairsKernel(std::size_t n, Search s, const std::uint32_t* start,
                                    std::uint32_t* pairI, std::uint32_t* pairJ) {
  const std::size_t i = threadIndex();
  if (i >= n) return;
  const std::size_t begin = start[i];
  std::size_t k = begin;
  visitCandidates(s, static_cast<std::uint32_t>(i), [&](std::uint32_t j) { pairJ[k++] = j; });
  sortSegment(pairJ, begin, k);
  for (std::size_t e = begin; e < k; ++e) pairI[e] = static_cast<std::uint32_t>(i);
}

// Brute force (bruteForcePairList), count pass.
__global__ void countAllPairsKernel(std::size_t n, Search s, std::uint32_t* count) {
  const std::size_t i = threadIndex();
  if (i >= n) return;
  std::uint32_t c = 0;
  for (std::uint32_t j = static_cast<std::uint32_t>(i) + 1; j < n; ++j) {
    if (s.partner[i] == static_cast<int>(j)) continue;
    if (withinRange(s, static_cast<std::uint32_t>(i), j)) ++c;
  }
  count[i] = c;
}

// Brute force, fill pass (j increasing: already sorted).
__global__ void fillAllPairsKernel(std::size_t n, Search s, const std::uint32_t* start,
                                   std::uint32_t* pairI, std::uint32_t* pairJ) {
  const std::size_t i = threadIndex();
  if (i >= n) return;
  std::size_t k = start[i];
  for (std::uint32_t j = static_cast<std::uint32_t>(i) + 1; j < n; ++j) {
    if (s.partner[i] == static_cast<int>(j)) continue;
    if (withinRange(s, static_cast<std::uint32_t>(i), j)) {
      pairI[k] = static_cast<std::uint32_t>(i);
      pairJ[k++] = j;
    }
  }
}

// Contact history: binary search of the new key (i, j) in the old list (sorted by (i, j)).
__global__ void mergeHistoryKernel(std::size_t count, const std::uint32_t* freshI,
                                   const std::uint32_t* freshJ, const std::uint32_t* oldI,
                                   const std::uint32_t* oldJ, const std::uint8_t* oldFlags,
                                   const Vec3* oldStretch, std::size_t oldCount,
                                   std::uint8_t* flags, Vec3* stretch) {
  const std::size_t k = threadIndex();
  if (k >= count) return;
  const std::uint64_t want = (static_cast<std::uint64_t>(freshI[k]) << 32) | freshJ[k];
  std::size_t lo = 0, hi = oldCount;
  while (lo < hi) {
    const std::size_t mid = lo + (hi - lo) / 2;
    const std::uint64_t key = (static_cast<std::uint64_t>(oldI[mid]) << 32) | oldJ[mid];
    if (key < want) lo = mid + 1;
    else hi = mid;
  }
  if (lo < oldCount && ((static_cast<std::uint64_t>(oldI[lo]) << 32) | oldJ[lo]) == want) {
    flags[k] = oldFlags[lo] & (InContact | Sticking);
    if (stretch != nullptr) stretch[k] = oldStretch[lo];
  }
}

__global__ void iotaKernel(std::size_t count, std::uint32_t* out) {
  const std::size_t k = threadIndex();
  if (k < count) out[k] = static_cast<std::uint32_t>(k);
}

// rowStart[p] = (pairs headed by particles < p) + (pairs whose j < p): the row of p starts after
// every entry of the particles before it.
__global__ void rowStartKernel(std::size_t count, const std::uint32_t* start,
                               const std::uint32_t* jStart, std::uint32_t* rowStart) {
  const std::size_t p = threadIndex();
  if (p < count) rowStart[p] = start[p] + jStart[p];
}

// Row of p in increasing pair order: first the pairs where p is j (their i < p, so their index is
// below every pair that p heads), in increasing index (stable sort by j), then p's own pairs.
__global__ void verletRowKernel(std::size_t n, const std::uint32_t* start,
                                const std::uint32_t* jStart, const std::uint32_t* kSorted,
                                const std::uint32_t* rowStart, std::uint32_t* rowPairs) {
  const std::size_t p = threadIndex();
  if (p >= n) return;
  std::size_t e = rowStart[p];
  for (std::uint32_t s = jStart[p]; s < jStart[p + 1]; ++s) rowPairs[e++] = kSorted[s] << 1 | 1u;
  for (std::uint32_t k = start[p]; k < start[p + 1]; ++k) rowPairs[e++] = k << 1;
}

}  // namespace

void buildPairList(const Vec3* position, const double* radius, const int* partner, std::size_t n,
                   const LeesEdwardsBox& box, double hRange, double skin, double maxRadius,
                   NeighbourScratch& scratch, DeviceBuffer<std::uint32_t>& pairI,
                   DeviceBuffer<std::uint32_t>& pairJ, DeviceBuffer<std::uint32_t>& start,
                   Workspace& ws) {
  const double amax = n ? maxRadius : 1.0;
  const double reach = 2 * amax * (1 + 0.5 * hRange) + skin;
  if (2 * reach >= box.L)
    throw std::runtime_error("box too small for the interaction range: L = " +
                             std::to_string(box.L) + " must exceed " + std::to_string(2 * reach));
  const int m = cellsPerSide(box.L, reach, n);
  Search s{position, radius, partner, box, hRange, skin, m, box.L / m, nullptr, nullptr};
  cudaStream_t stream = ws.stream;

  // count[n] stays 0 so that the exclusive scan of n + 1 entries ends with the total.
  scratch.count.assignZero(n + 1, stream);
  start.resize(n + 1);
  if (m < 3) {
    DENSUS_LAUNCH(countAllPairsKernel, n, stream, s, scratch.count.data());
  } else {
    const std::size_t cells = static_cast<std::size_t>(m) * m * m;
    scratch.cell.resize(n);
    scratch.cellSorted.resize(n);
    scratch.order.resize(n);
    scratch.members.resize(n);
    scratch.cellStart.resize(cells + 1);
    DENSUS_LAUNCH(cellIndexKernel, n, stream, s, scratch.cell.data(), scratch.order.data());
    detail::sortPairs(scratch.cell.data(), scratch.cellSorted.data(), scratch.order.data(),
                      scratch.members.data(), n, detail::keyBits(cells), ws);
    DENSUS_LAUNCH((lowerBoundKernel<int, int>), cells + 1, stream,
                  static_cast<const int*>(scratch.cellSorted.data()), n, scratch.cellStart.data());
    s.cellStart = scratch.cellStart.data();
    s.members = scratch.members.data();
    DENSUS_LAUNCH(countCellPairsKernel, n, stream, s, scratch.count.data());
  }
  detail::exclusiveScan(scratch.count.data(), start.data(), n + 1, ws);
  const std::size_t total = detail::readBack(start.data() + n, ws.staging, stream);
  pairI.resize(total);
  pairJ.resize(total);
  if (m < 3)
    DENSUS_LAUNCH(fillAllPairsKernel, n, stream, s, static_cast<const std::uint32_t*>(start.data()),
                  pairI.data(), pairJ.data());
  else
    DENSUS_LAUNCH(fillCellPairsKernel, n, stream, s, static_cast<const std::uint32_t*>(start.data()),
                  pairI.data(), pairJ.data());
}

void mergeContactHistory(const std::uint32_t* freshI, const std::uint32_t* freshJ, std::size_t count,
                         const std::uint32_t* oldI, const std::uint32_t* oldJ,
                         const std::uint8_t* oldFlags, const Vec3* oldStretch, std::size_t oldCount,
                         std::uint8_t* flags, Vec3* stretch, cudaStream_t stream) {
  if (oldCount == 0) return;
  DENSUS_LAUNCH(mergeHistoryKernel, count, stream, freshI, freshJ, oldI, oldJ, oldFlags, oldStretch,
                oldCount, flags, stretch);
}

void buildVerletRows(const std::uint32_t* pairI, const std::uint32_t* pairJ,
                     const std::uint32_t* start, std::size_t count, std::size_t n,
                     NeighbourScratch& scratch, DeviceBuffer<std::uint32_t>& rowStart,
                     DeviceBuffer<std::uint32_t>& rowPairs, Workspace& ws) {
  (void)pairI;
  cudaStream_t stream = ws.stream;
  scratch.kIndex.resize(count);
  scratch.kSorted.resize(count);
  scratch.jSorted.resize(count);
  scratch.jStart.resize(n + 1);
  DENSUS_LAUNCH(iotaKernel, count, stream, scratch.kIndex.data());
  // Stable sort by j: for each p, the pairs (i, p) in increasing pair index.
  detail::sortPairs(pairJ, scratch.jSorted.data(), scratch.kIndex.data(), scratch.kSorted.data(),
                    count, detail::keyBits(n), ws);
  DENSUS_LAUNCH((lowerBoundKernel<std::uint32_t, std::uint32_t>), n + 1, stream,
                static_cast<const std::uint32_t*>(scratch.jSorted.data()), count,
                scratch.jStart.data());
  rowStart.resize(n + 1);
  rowPairs.resize(2 * count);
  DENSUS_LAUNCH(rowStartKernel, n + 1, stream, start,
                static_cast<const std::uint32_t*>(scratch.jStart.data()), rowStart.data());
  DENSUS_LAUNCH(verletRowKernel, n, stream, start,
                static_cast<const std::uint32_t*>(scratch.jStart.data()),
                static_cast<const std::uint32_t*>(scratch.kSorted.data()),
                static_cast<const std::uint32_t*>(rowStart.data()), rowPairs.data());
}

}  // namespace densus::cuda
