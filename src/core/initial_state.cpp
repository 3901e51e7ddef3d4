#include "initial_state.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include "io/configuration_io.hpp"
#include "order_parameter.hpp"
#include "pair_search.hpp"
#include "physics/dimer_bond.hpp"
#include "units.hpp"

namespace densus {

SpeciesNumbers bidisperseNumbers(int count, double largeRadius) {
  const double x = count / (1.0 + 1.0 / (largeRadius * largeRadius * largeRadius));
  const double f = std::floor(x);
  const int small = static_cast<int>(x - f <= 0.5 ? f : f + 1);
  return {small, count - small};
}

double boxSide(const std::vector<double>& radius, double phi) {
  double volume = 0;
  for (double a : radius) volume += 4.0 / 3.0 * units::pi * a * a * a;
  return std::cbrt(volume / phi);
}

SimulationState randomSpheres(int count, double phi, double largeRadius, std::uint64_t seed) {
  SimulationState s;
  const SpeciesNumbers numbers = bidisperseNumbers(count, largeRadius);
  s.radius.assign(numbers.small, 1.0);
  s.radius.insert(s.radius.end(), numbers.large, largeRadius);
  s.partner.assign(count, -1);
  s.box.L = boxSide(s.radius, phi);
  s.box.shift = 0;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, s.box.L);
  s.position.resize(count);
  for (Vec3& r : s.position) r = s.box.wrap({uniform(rng), uniform(rng), uniform(rng)});
  s.velocity.assign(count, Vec6{});
  return s;
}

SimulationState randomDimers(int dimers, double phi, double alpha, double largeRadius,
                             std::uint64_t seed) {
  SimulationState s;
  const DimerNumbers numbers = bidisperseDimerNumbers(dimers, largeRadius);
  s.box.L = dimerBoxSide(numbers.small, numbers.large, alpha, largeRadius, phi);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, s.box.L), cosine(-1.0, 1.0),
      azimuth(0.0, 2 * units::pi);
  for (int d = 0; d < dimers; ++d) {
    const double a = d < numbers.small ? 1.0 : largeRadius;
    const double rest = dimer::restSeparation(a, alpha);
    const Vec3 centre{uniform(rng), uniform(rng), uniform(rng)};
    const double c = cosine(rng), t = azimuth(rng), sn = std::sqrt(1 - c * c);
    const Vec3 e{sn * std::cos(t), sn * std::sin(t), c};
    const auto i = static_cast<std::uint32_t>(2 * d);
    s.position.push_back(s.box.wrap(centre));
    s.position.push_back(s.box.wrap(centre + rest * e));
    s.radius.insert(s.radius.end(), 2, a);
    s.partner.push_back(static_cast<int>(i + 1));
    s.partner.push_back(static_cast<int>(i));
    s.bonds.push_back({i, i + 1, rest, {}, {}});
  }
  s.velocity.assign(s.size(), Vec6{});
  return s;
}

namespace {

// xi_t = r_ij - s n, the length mismatch; xi_a = 0 (§7.1).
void resetBondStretches(SimulationState& state) {
  for (DimerBond& bond : state.bonds) {
    const Vec3 r = state.box.minimumImage(state.position[bond.j] - state.position[bond.i]);
    const double length = norm(r);
    bond.xiT = length > 0 ? (1.0 - bond.rest / length) * r : Vec3{};
    bond.xiA = Vec3{};
  }
}

// Rigid dimers move by exact rotations and keep the separation they start with, but a file's
// bonds may be stretched (a spring run's final configuration): each is set to its rest
// separation about its centre, along its axis, so that the bodies have the scene's aspect ratio.
void setRestSeparations(SimulationState& state) {
  for (const DimerBond& b : state.bonds) {
    const Vec3 r = state.box.minimumImage(state.position[b.j] - state.position[b.i]);
    const double length = norm(r);
    if (!(length > 0)) continue;  // coincident partners fail checkDimerPartners first
    const Vec3 half = (0.5 * (b.rest - length) / length) * r;
    state.position[b.i] = state.box.wrap(state.position[b.i] - half);
    state.position[b.j] = state.box.wrap(state.position[b.j] + half);
  }
  resetBondStretches(state);
}

}  // namespace

void bondPartners(SimulationState& state, double alpha) {
  state.bonds.clear();
  for (std::size_t p = 0; p < state.size(); ++p) {
    const int q = state.partner[p];
    if (q <= static_cast<int>(p)) continue;
    DimerBond bond;
    bond.i = static_cast<std::uint32_t>(p);
    bond.j = static_cast<std::uint32_t>(q);
    bond.rest = dimer::restSeparation(state.radius[p], alpha);
    state.bonds.push_back(bond);
  }
  resetBondStretches(state);
}

namespace {

// Steepest descent on the overlap energy can stall with overlaps left: two dimers that cross
// (one's bond through the other's waist) are pushed apart along their own axes, which their
// bonds resist, and nothing pushes them out of the plane they share. After this many iterations
// without the worst gap improving by kStallProgress, with a gap still below -kCrossedOverlap (crossed
// dimers stall at -0.16 to -0.6), each dimer in such a pair is placed again at random, and the
// descent goes on. Relaxations that converge (a few hundred iterations for 10^5 particles) never
// stall this long, and a dense packing that creeps towards its end (gaps of -0.03 and above, near
// the dimers' jamming) is not disturbed: both are unchanged step for step. Spheres alone cannot
// cross: they are never placed again (a stall of theirs, phi beyond jamming, is judged below).
constexpr int kStallIterations = 1000;
constexpr double kStallProgress = 1e-4;
constexpr double kCrossedOverlap = 0.05;
// A descent whose best worst gap is still below -kCrossedOverlap after kTrappedIterations, and
// which at its pace over the last kTrappedIterations would need more iterations to end than it has
// left and more than kTrappedSlowWindows such windows, is trapped: phi beyond what the particles
// pack from a random start. Measured (spheres 300-20 000, dimers alpha 1.5 and 2): every
// relaxation that ends has its best worst gap above -0.05 before 20 000 iterations (300 spheres
// at phi = 0.64 end after 34 987 iterations, 1000 after 95 660, creeping at shallower gaps), so
// none is ever judged; trapped ones stop improving (1000 spheres at phi = 0.70: from iteration 400 on) or improve far too slowly
// (2·10^4 spheres at phi = 0.66: 0.010 in 20 000 iterations with 0.11 to go: ended at 25 000).
constexpr int kTrappedIterations = 20000;
constexpr int kTrappedSample = 1000;
constexpr double kTrappedSlowWindows = 5;  // slow: less than a fifth of the way in a window

// The best worst gap of a descent, sampled every kTrappedSample iterations, and the verdict.
class TrappedDescentCheck {
 public:
  // A message once the descent is trapped, else empty.
  std::string update(int iteration, double minGap, double maxOverlap, int maxIterations) {
    best_ = std::max(best_, minGap);
    if (iteration % kTrappedSample != 0) return {};
    bestAt_.push_back(best_);
    if (iteration < kTrappedIterations || best_ >= -kCrossedOverlap) return {};
    const double before = bestAt_[static_cast<std::size_t>((iteration - kTrappedIterations) / kTrappedSample)];
    const double gain = best_ - before, left = static_cast<double>(maxIterations) - iteration;
    const double need = gain > 0 ? (-maxOverlap - best_) / gain * kTrappedIterations : HUGE_VAL;
    // Too slow for what is left, and slow in itself (a descent still gaining fast when the
    // iterations run out ends with max_iterations' own message: raising it may help).
    if (!(need > left && need > kTrappedSlowWindows * kTrappedIterations)) return {};
    std::ostringstream msg;
    msg.precision(3);
    msg << "the relaxation of the random start is trapped with overlaps (iteration " << iteration << " of at most "
        << maxIterations << "): ";
    if (gain > 0)
      msg << "its min gap went from " << before << " to " << best_ << " in the last " << kTrappedIterations
          << " iterations, a pace at which it would need about " << need << " more to end";
    else
      msg << "its min gap has got no better than " << best_ << " in the last " << kTrappedIterations << " iterations";
    msg << ": these particles do not pack this densely from a random start";
    return msg.str();
  }

 private:
  double best_ = -HUGE_VAL;
  std::vector<double> bestAt_;
};

// Places every dimer with a sphere in a pair of reduced gap below -overlap at a new uniform centre
// with a new uniform axis, at its rest separation; returns the number of dimers placed.
int placeOverlappingDimersAgain(SimulationState& state, const PairList& pairs, double overlap,
                                std::mt19937_64& rng) {
  const std::size_t n = state.size();
  std::vector<char> overlapping(n, 0);
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto i = pairs.i[k], j = pairs.j[k];
    const double r = norm(state.box.minimumImage(state.position[j] - state.position[i]));
    const double contact = state.radius[i] + state.radius[j];
    if (2 * (r - contact) / contact <= -overlap) overlapping[i] = overlapping[j] = 1;
  }
  std::uniform_real_distribution<double> uniform(0.0, state.box.L), cosine(-1.0, 1.0),
      azimuth(0.0, 2 * units::pi);
  int placed = 0;
  for (const DimerBond& b : state.bonds) {
    if (!overlapping[b.i] && !overlapping[b.j]) continue;
    const Vec3 c{uniform(rng), uniform(rng), uniform(rng)};
    const double z = cosine(rng), t = azimuth(rng), sz = std::sqrt(1 - z * z);
    state.position[b.i] = state.box.wrap(c);
    state.position[b.j] = state.box.wrap(c + b.rest * Vec3{sz * std::cos(t), sz * std::sin(t), z});
    ++placed;
  }
  return placed;
}

}  // namespace

RelaxationReport relaxOverlaps(SimulationState& state, double maxOverlap, int maxIterations,
                               std::uint64_t seed, const volatile std::sig_atomic_t* stop,
                               const RelaxationProgress& progress) {
  const std::size_t n = state.size();
  const double skin = 0.5, maxMove = 0.05;
  RelaxationReport report;
  std::vector<Vec3> force(n), sinceBuild(n);
  PairList pairs;
  bool rebuild = true;
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);  // not the placement's own stream
  double bestGap = -1e300;  // since the last placement again
  int lastProgress = 0;
  TrappedDescentCheck trapped;
  for (report.iterations = 0; report.iterations <= maxIterations; ++report.iterations) {
    if (stop && *stop) {
      std::ostringstream msg;
      msg << "stopped by a signal during the initial relaxation (iteration " << report.iterations << " of at most "
          << maxIterations;
      if (report.iterations > 0) msg << ", min gap " << report.minGap;  // none measured before the first
      msg << "); nothing was written: run it again to start over";
      throw RelaxationStopped(msg.str());
    }
    if (rebuild) {
      pairs = buildPairList(state.position, state.radius, state.partner, state.box, 0.0, skin);
      std::fill(sinceBuild.begin(), sinceBuild.end(), Vec3{});
      rebuild = false;
    }
    std::fill(force.begin(), force.end(), Vec3{});
    double minGap = 1e300;
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      const auto i = pairs.i[k], j = pairs.j[k];
      const Vec3 d = state.box.minimumImage(state.position[j] - state.position[i]);
      const double r = norm(d), contact = state.radius[i] + state.radius[j];
      minGap = std::min(minGap, 2 * (r - contact) / contact);
      // Push slightly beyond contact so that the iteration ends rather than creeping.
      const double overlap = contact * (1 + 0.5 * maxOverlap) - r;
      if (overlap <= 0) continue;
      const Vec3 n = r > 0 ? (1.0 / r) * d : Vec3{1, 0, 0};
      force[i] -= (0.5 * overlap) * n;
      force[j] += (0.5 * overlap) * n;
    }
    // Dimer partners: a harmonic bond towards the rest separation.
    double worstBond = 0;
    for (const DimerBond& b : state.bonds) {
      const Vec3 d = state.box.minimumImage(state.position[b.j] - state.position[b.i]);
      const double r = norm(d);
      const double stretch = r - b.rest;
      worstBond = std::max(worstBond, std::fabs(stretch));
      const Vec3 n = r > 0 ? (1.0 / r) * d : Vec3{1, 0, 0};
      force[b.i] += (0.5 * stretch) * n;
      force[b.j] -= (0.5 * stretch) * n;
    }
    report.minGap = minGap;
    if (progress && report.iterations % 100 == 0) progress(report.iterations, minGap);
    if (minGap > -maxOverlap && worstBond < maxOverlap) {
      resetBondStretches(state);
      return report;
    }
    if (const std::string why = trapped.update(report.iterations, minGap, maxOverlap, maxIterations); !why.empty()) {
      std::ostringstream msg;
      msg << why;
      if (report.placedAgain > 0) msg << " (dimers placed again after stalls: " << report.placedAgain << ")";
      throw RelaxationTrapped(msg.str());
    }
    if (minGap > bestGap + kStallProgress) {
      bestGap = minGap;
      lastProgress = report.iterations;
    } else if (report.iterations - lastProgress >= kStallIterations && !state.bonds.empty() &&
               minGap < -kCrossedOverlap) {
      report.placedAgain += placeOverlappingDimersAgain(state, pairs, kCrossedOverlap, rng);
      bestGap = -1e300;
      lastProgress = report.iterations;
      rebuild = true;
      continue;
    }
    double worst = 0;
    for (std::size_t p = 0; p < n; ++p) {
      Vec3 f = force[p];
      const double m = norm(f);
      if (m > maxMove) f = (maxMove / m) * f;
      state.position[p] = state.box.wrap(state.position[p] + f);
      sinceBuild[p] += f;
      worst = std::max(worst, norm(sinceBuild[p]));
    }
    rebuild = 2 * worst > skin;
  }
  std::ostringstream msg;
  msg << "relaxation.max_iterations = " << maxIterations
      << ": overlaps remain after relaxation (min gap " << report.minGap;
  if (report.placedAgain > 0) msg << "; dimers placed again after stalls: " << report.placedAgain;
  msg << "); lower particles.phi or raise relaxation.max_iterations";
  throw InputError(msg.str());
}

namespace {

// Dimers read from a file must be what the scene says: two equal spheres at the separation of
// particles.aspect_ratio (within 0.01 in alpha: a stretched bond of a saved run passes, a file
// made for another alpha or with overlapping partners does not).
void checkDimerPartners(const SimulationState& s, const TextConfiguration& c, const std::string& path,
                        double alpha) {
  for (std::size_t i = 0; i < s.size(); ++i) {
    const int j = s.partner[i];
    if (j <= static_cast<int>(i)) continue;
    const std::string where = path + ":" + std::to_string(c.line.empty() ? 0 : c.line[i]) + ": particles " +
                              std::to_string(i) + " and " + std::to_string(j) + " (dimer partners)";
    const double ai = s.radius[i], aj = s.radius[j];
    if (std::fabs(ai - aj) > 1e-12 * ai) {
      std::ostringstream msg;
      msg << where << " have radii " << ai << " and " << aj << "; a dimer is two equal spheres";
      throw InputError(msg.str());
    }
    const double r = norm(s.box.minimumImage(s.position[j] - s.position[i]));
    const double measured = 1 + r / (ai + aj);
    if (!(std::fabs(measured - alpha) <= 0.01)) {
      std::ostringstream msg;
      msg << where << " are " << r << " apart, aspect ratio 1 + r/(a_i + a_j) = " << measured
          << ", but particles.aspect_ratio = " << alpha
          << " (allowed: within 0.01 of it; set particles.aspect_ratio to the configuration's)";
      throw InputError(msg.str());
    }
  }
}

}  // namespace

double smallestBoxSide(const Scene& scene, double largestRadius) {
  double h = 0;
  if (scene.lubrication.enabled) h = std::max(h, scene.lubrication.range);
  if (scene.repulsion.enabled)
    h = std::max(h, scene.repulsion.cutoff < 0 ? 7 * scene.repulsion.length : scene.repulsion.cutoff);
  if (scene.cohesion.enabled) h = std::max(h, scene.cohesion.range);
  const double a = largestRadius;
  double reach = 2 * a * (1 + 0.5 * h) + scene.neighbours.skin;  // the backends' Verlet list
  reach = std::max(reach, 2 * a + 0.5);                           // relaxOverlaps' list
  if (scene.particles.shape == "dimer") reach = std::max(reach, 2 * a * 1.05);  // writeDimerObservables
  return 2 * reach;
}

double generatedBoxSide(const Scene& scene) {
  const auto& p = scene.particles;
  if (p.shape == "dimer") {
    const DimerNumbers n = bidisperseDimerNumbers(p.count, p.large_radius);
    return dimerBoxSide(n.small, n.large, p.aspect_ratio, p.large_radius, p.phi);
  }
  // boxSide's volume without its array of radii (validation must not allocate 10^8 of them).
  const SpeciesNumbers n = bidisperseNumbers(p.count, p.large_radius);
  const double r3 = p.large_radius * p.large_radius * p.large_radius;
  return std::cbrt(4.0 / 3.0 * units::pi * (n.small + n.large * r3) / p.phi);
}

double generatedLargestRadius(const Scene& scene) {
  const auto& p = scene.particles;
  const int large = p.shape == "dimer" ? bidisperseDimerNumbers(p.count, p.large_radius).large
                                       : bidisperseNumbers(p.count, p.large_radius).large;
  return large > 0 ? p.large_radius : 1.0;
}

void checkGeneratedBox(const Scene& scene, const std::string& origin) {
  auto fits = [&](int count) {
    Scene s = scene;
    s.particles.count = count;
    return generatedBoxSide(s) > smallestBoxSide(s, generatedLargestRadius(s));
  };
  const int count = scene.particles.count;
  if (fits(count)) return;
  // The box grows with the count: the smallest count that fits, by doubling and bisection.
  int lo = count, hi = count;
  while (!fits(hi) && hi < 100000000) lo = hi, hi = std::min(100000000, 2 * hi);
  while (hi - lo > 1) {
    const int mid = lo + (hi - lo) / 2;
    (fits(mid) ? hi : lo) = mid;
  }
  std::ostringstream msg;
  msg.precision(4);
  msg << origin << ": particles.count = " << count << ": too few particles for the interaction range: at particles.phi = "
      << scene.particles.phi << " the box side is " << generatedBoxSide(scene) << " a, and the pair search needs more than "
      << smallestBoxSide(scene, generatedLargestRadius(scene))
      << " a (twice 2 a_max (1 + h/2) + skin); allowed at this phi and these ranges: particles.count >= " << hi;
  throw InputError(msg.str());
}

double volumeFraction(const SimulationState& state, double alpha) {
  double volume = 0;
  std::vector<bool> counted(state.size(), false);
  for (const DimerBond& b : state.bonds) {
    volume += dimer::unionVolume(state.radius[b.i], dimer::restSeparation(state.radius[b.i], alpha));
    counted[b.i] = counted[b.j] = true;
  }
  for (std::size_t p = 0; p < state.size(); ++p)
    if (!counted[p]) volume += 4.0 / 3.0 * units::pi * std::pow(state.radius[p], 3);
  return volume / (state.box.L * state.box.L * state.box.L);
}

SimulationState initialState(const Scene& scene, RelaxationReport* report, const volatile std::sig_atomic_t* stop,
                             const RelaxationProgress& progress) {
  SimulationState s;
  if (!scene.particles.configuration.empty()) {
    const TextConfiguration c = readConfiguration(scene.particles.configuration);
    s.position = c.position;
    s.radius = c.radius;
    s.partner = c.partner;
    s.box.L = c.Lx;
    s.box.shift = c.shift;
    const double amax = s.radius.empty() ? 1.0 : *std::max_element(s.radius.begin(), s.radius.end());
    if (!(s.box.L > smallestBoxSide(scene, amax))) {
      std::ostringstream msg;
      msg.precision(4);
      msg << scene.particles.configuration << ": box side " << s.box.L << " a is too small for particles of radius up to "
          << amax << " a: the pair search needs more than " << smallestBoxSide(scene, amax)
          << " a (twice 2 a_max (1 + h/2) + skin) (particles.configuration)";
      throw InputError(msg.str());
    }
    s.velocity.assign(s.size(), Vec6{});
    checkDimerPartners(s, c, scene.particles.configuration, scene.particles.aspect_ratio);
    bondPartners(s, scene.particles.aspect_ratio);
    if (scene.particles.shape == "dimer" && scene.dimer.bond == "rigid") setRestSeparations(s);
    if (report) *report = RelaxationReport{};
    return s;
  }
  if (scene.particles.shape == "dimer")
    s = randomDimers(scene.particles.count, scene.particles.phi, scene.particles.aspect_ratio,
                     scene.particles.large_radius, scene.particles.seed);
  else
    s = randomSpheres(scene.particles.count, scene.particles.phi, scene.particles.large_radius,
                      scene.particles.seed);
  RelaxationReport r;
  try {
    r = relaxOverlaps(s, scene.relaxation.max_overlap, scene.relaxation.max_iterations, scene.particles.seed, stop,
                      progress);
  } catch (const RelaxationTrapped& e) {
    std::ostringstream msg;
    msg << "particles.phi = " << scene.particles.phi << ": " << e.what() << "; lower particles.phi";
    throw InputError(msg.str());
  }
  if (report) *report = r;
  return s;
}

}  // namespace densus
