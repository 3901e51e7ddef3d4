#pragma once
// Dimer observables (PHYSICS.md §12): nematic order tensor and director angles, histograms,
// interlocking angles; dimer species numbers and box size for initial states (§2.2).
// Frame: x flow, y gradient, z vorticity.
#include <cstdint>
#include <vector>

#include "physics/box.hpp"
#include "physics/vec3.hpp"

namespace densus {

struct NematicOrder {
  double lambda1 = 0;       // largest eigenvalue of Q: 0 isotropic, 1 aligned
  Vec3 director;            // its unit eigenvector, flipped so that director.y >= 0
  double theta = 0;         // atan2(u_y, u_x) in [0, pi]: from the flow axis in the x-y plane
  double phi = 0;           // arccos|u_z| in [0, pi/2]: angle to the vorticity axis
  bool thetaDefined = false;  // phi > 0.1 (§12: report theta only there)
  Sym3 Q;                   // (3/(2N)) sum n n - I/2, traceless (§12 Decision)
};

// Q of the bond vectors r_ij (normalised here; any length > 0). An empty list gives the default
// (all zero). Throws std::invalid_argument on a zero-length vector.
NematicOrder nematicOrder(const std::vector<Vec3>& bondVectors);

// Counts per bin of width (hi - lo)/bins on [lo, hi]; the last bin includes hi, values outside
// (and NaN) are ignored. Throws std::invalid_argument unless bins > 0 and hi > lo.
std::vector<double> histogram(const std::vector<double>& values, double lo, double hi, int bins);

// cos(beta) of §12 "Interlocking": for every dimer end i and every sphere k of another dimer with
// reduced gap h(i,k) = 2(r - a_i - a_k)/(a_i + a_k) < maxGap,
// cos(beta) = r_ij.r_ik / (|r_ij||r_ik|), j = partner of i, minimum images under the shift.
// Candidates are the unordered pairs (pairI[n], pairJ[n]), each listed once (e.g. the i and j
// arrays of PairList, built with a range of at least maxGap); both ends of a qualifying
// pair contribute, in list order (i's value first). Free spheres (partner -1) and pairs of the
// same dimer are skipped.
std::vector<double> interlockingCosines(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                                        const std::vector<double>& radius,
                                        const std::vector<int>& partner,
                                        const std::vector<std::uint32_t>& pairI,
                                        const std::vector<std::uint32_t>& pairJ,
                                        double maxGap = 0.1);

// The same over all pairs i < k (O(N^2); small systems, tests, post-processing).
std::vector<double> interlockingCosines(const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                                        const std::vector<double>& radius,
                                        const std::vector<int>& partner, double maxGap = 0.1);

// §2.2: species numbers of N_D dimers, the rule of §2.1 with N_D for N:
// small = round(N_D / (1 + 1/largeRadius^3)), round half down; large = N_D - small.
struct DimerNumbers {
  int small = 0, large = 0;
};
DimerNumbers bidisperseDimerNumbers(int dimers, double largeRadius);

// Box side L = (sum v_D / phi)^(1/3) with the union volume of §2.2, small radius 1.
double dimerBoxSide(int smallDimers, int largeDimers, double alpha, double largeRadius, double phi);

}  // namespace densus
