#include "progress.hpp"

#include <cmath>
#include <limits>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>

namespace densus {
namespace {

double wallClock() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

class ProgressLine {
 public:
  ProgressLine(std::FILE* out, bool terminal, double quietSeconds)
      : terminal_(terminal), quietSeconds_(quietSeconds), out_(out ? out : stderr) {}

  void operator()(const RunProgress& p) {
    switch (p.event) {
      case RunProgress::Event::Relaxing: return relaxing(p);
      case RunProgress::Event::Started: return start(p);
      case RunProgress::Event::Record: return update(p, false);
      case RunProgress::Event::Step: return heartbeat(p);
      case RunProgress::Event::Ended:
        if (p.completed) update(p, true);
        if (terminal_) std::fprintf(out_, "\n");
        return;
    }
  }

 private:
  // The initial relaxation: a line only once it has gone on for a while (twice a second on a
  // terminal; most take well under a second), so that minutes of it do not pass in silence.
  void relaxing(const RunProgress& p) {
    const double now = wallClock();
    if (relaxStart_ == 0) relaxStart_ = now;
    if (now - std::max(lastPrint_, relaxStart_) < (terminal_ ? 0.5 : quietSeconds_)) return;
    lastPrint_ = now;
    std::fprintf(out_, "%srelaxing the initial state: iteration %d of at most %d, min gap %.3g%s",
                 terminal_ ? "\r" : "", p.relaxationIteration, p.relaxationMaxIterations, p.relaxationMinGap,
                 terminal_ ? "   " : "\n");
    std::fflush(out_);
  }

  // Rates and the time left count from here (a resumed run: from its checkpoint).
  void start(const RunProgress& p) {
    start_ = wallClock();
    end_ = p.endStrain;
    logInterval_ = p.logInterval;
    startStep_ = p.step;
    startStrain_ = p.strain;
    nextLog_ = nextMultipleAfter(p.strain);
  }

  // The first multiple of the log interval after `strain`, without a loop (a tiny interval far
  // from zero would take forever).
  double nextMultipleAfter(double strain) const {
    if (!(logInterval_ > 0)) return std::numeric_limits<double>::infinity();
    const double next = (std::floor(strain / logInterval_) + 1) * logInterval_;
    return next > strain ? next : std::nextafter(strain, std::numeric_limits<double>::infinity());
  }

  void update(const RunProgress& p, bool force) {
    const double now = wallClock();
    const bool due = terminal_ ? now - lastPrint_ > 0.5 : p.strain >= nextLog_;
    if ((!due && !force) || p.record == nullptr) return;
    print(p, now, p.record->shear_rate);
  }

  // A step without a record: a line only if none came for a while (twice a second on a terminal).
  void heartbeat(const RunProgress& p) {
    const double now = wallClock();
    if (now - std::max(lastPrint_, start_) < (terminal_ ? 0.5 : quietSeconds_)) return;
    print(p, now, p.shearRate);
  }

  void print(const RunProgress& p, double now, double shearRate) {
    lastPrint_ = now;
    if (nextLog_ <= p.strain) nextLog_ = nextMultipleAfter(p.strain);
    end_ = p.endStrain;  // an oscillation in stress control only knows it as the run goes
    const double elapsed = now - start_;
    const double rate = elapsed > 0 ? (p.step - startStep_) / elapsed : 0;
    const double done = p.strain - startStrain_;
    // No strain gained since the start (at a stress far below the repulsion's the strain can run
    // backwards for long): the time left is unknown, not 0.
    char left[32] = "-";
    if (done > 0) std::snprintf(left, sizeof left, "%.0f s", std::max(0.0, elapsed * (end_ - p.strain) / done));
    char eta[32] = "-";  // eta_r of the last record (none yet: -)
    if (p.record) std::snprintf(eta, sizeof eta, "%.4g", p.record->rheology.eta_r);
    std::fprintf(out_, "%sstrain %.4f/%.4g  rate %.4g  eta_r %s  %.1f steps/s  left %s%s",
                 terminal_ ? "\r" : "", p.strain, end_, shearRate, eta, rate, left, terminal_ ? "   " : "\n");
    std::fflush(out_);
  }

  bool terminal_;
  double quietSeconds_;
  std::FILE* out_;
  double end_ = 0, logInterval_ = 0;
  double start_ = 0, lastPrint_ = 0, nextLog_ = 0, relaxStart_ = 0;
  std::int64_t startStep_ = 0;
  double startStrain_ = 0;
};

}  // namespace

std::function<void(const RunProgress&)> progressLine(std::FILE* out, bool terminal, double quietSeconds) {
  auto line = std::make_shared<ProgressLine>(out, terminal, quietSeconds);
  return [line](const RunProgress& p) { (*line)(p); };
}

}  // namespace densus
