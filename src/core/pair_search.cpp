#include "pair_search.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace densus {
namespace {

bool withinRange(const std::vector<Vec3>& position, const std::vector<double>& radius,
                 const LeesEdwardsBox& box, double hRange, double skin, std::uint32_t i,
                 std::uint32_t j) {
  const Vec3 d = box.minimumImage(position[j] - position[i]);
  const double cutoff = (radius[i] + radius[j]) * (1 + 0.5 * hRange) + skin;
  return dot(d, d) < cutoff * cutoff;
}

}  // namespace

PairList bruteForcePairList(const std::vector<Vec3>& position, const std::vector<double>& radius,
                            const std::vector<int>& partner, const LeesEdwardsBox& box,
                            double hRange, double skin) {
  PairList list;
  const auto n = static_cast<std::uint32_t>(position.size());
  for (std::uint32_t i = 0; i < n; ++i)
    for (std::uint32_t j = i + 1; j < n; ++j) {
      if (partner[i] == static_cast<int>(j)) continue;
      if (withinRange(position, radius, box, hRange, skin, i, j)) {
        list.i.push_back(i);
        list.j.push_back(j);
      }
    }
  return list;
}

int cellsPerSide(double L, double reach, std::size_t n) {
  const int fit = static_cast<int>(std::floor(L / reach));
  const double most = std::max(27.0, 8.0 * static_cast<double>(n));
  auto cube = [](long long m) { return static_cast<double>(m) * m * m; };
  long long cap = static_cast<long long>(std::cbrt(most));
  while (cube(cap + 1) <= most) ++cap;  // cbrt rounds either way
  while (cube(cap) > most) --cap;
  return static_cast<int>(std::min<long long>(fit, cap));
}

PairList buildPairList(const std::vector<Vec3>& position, const std::vector<double>& radius,
                       const std::vector<int>& partner, const LeesEdwardsBox& box, double hRange,
                       double skin, const ParallelRows& forEachRow) {
  const std::size_t n = position.size();
  const double amax = n ? *std::max_element(radius.begin(), radius.end()) : 1.0;
  const double reach = 2 * amax * (1 + 0.5 * hRange) + skin;
  if (2 * reach >= box.L)
    throw std::runtime_error("box too small for the interaction range: L = " +
                             std::to_string(box.L) + " must exceed " + std::to_string(2 * reach));
  const int m = cellsPerSide(box.L, reach, n);
  if (m < 3) return bruteForcePairList(position, radius, partner, box, hRange, skin);
  const double w = box.L / m;

  auto cellOf = [&](double c) { return std::min(m - 1, std::max(0, static_cast<int>(c / w))); };
  std::vector<int> cell(n);
  std::vector<int> cellStart(static_cast<std::size_t>(m) * m * m + 1, 0);
  for (std::size_t p = 0; p < n; ++p) {
    const Vec3 r = position[p];
    cell[p] = (cellOf(r.x) * m + cellOf(r.y)) * m + cellOf(r.z);
    ++cellStart[cell[p] + 1];
  }
  for (std::size_t c = 1; c < cellStart.size(); ++c) cellStart[c] += cellStart[c - 1];
  std::vector<std::uint32_t> cellMembers(n);
  {
    std::vector<int> fill(cellStart.begin(), cellStart.end() - 1);
    for (std::size_t p = 0; p < n; ++p) cellMembers[fill[cell[p]]++] = static_cast<std::uint32_t>(p);
  }

  // Visits the candidates j > i of particle i; a row that crosses the y boundary is searched
  // around x - shift (image above) or x + shift (image below).
  auto visit = [&](std::uint32_t i, auto&& emit) {
    const Vec3 r = position[i];
    const int cy = cellOf(r.y), cz = cellOf(r.z);
    for (int dy = -1; dy <= 1; ++dy) {
      int y = cy + dy;
      double xOffset = 0;
      if (y >= m) { y -= m; xOffset = -box.shift; }
      if (y < 0) { y += m; xOffset = box.shift; }
      const int cx = cellOf(box.wrapCoordinate(r.x + xOffset));
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = (cx + dx + m) % m;
        for (int dz = -1; dz <= 1; ++dz) {
          const int z = (cz + dz + m) % m;
          const int c = (x * m + y) * m + z;
          for (int k = cellStart[c]; k < cellStart[c + 1]; ++k) {
            const std::uint32_t j = cellMembers[k];
            if (j <= i || partner[i] == static_cast<int>(j)) continue;
            if (withinRange(position, radius, box, hRange, skin, i, j)) emit(j);
          }
        }
      }
    }
  };

  // Two passes (count, then fill) keep the list order independent of the thread count.
  const ParallelRows rows = forEachRow ? forEachRow : [](std::size_t count, const std::function<void(std::size_t)>& row) {
#pragma omp parallel for schedule(dynamic, 64)
    for (std::size_t i = 0; i < count; ++i) row(i);
  };
  std::vector<std::size_t> start(n + 1, 0);
  rows(n, [&](std::size_t i) {
    std::size_t count = 0;
    visit(static_cast<std::uint32_t>(i), [&](std::uint32_t) { ++count; });
    start[i + 1] = count;
  });
  for (std::size_t i = 0; i < n; ++i) start[i + 1] += start[i];
  PairList list;
  list.i.resize(start[n]);
  list.j.resize(start[n]);
  rows(n, [&](std::size_t i) {
    std::size_t k = start[i];
    visit(static_cast<std::uint32_t>(i), [&](std::uint32_t j) { list.j[k++] = j; });
    std::sort(list.j.begin() + start[i], list.j.begin() + k);
    std::fill(list.i.begin() + start[i], list.i.begin() + k, static_cast<std::uint32_t>(i));
  });
  return list;
}

}  // namespace densus
