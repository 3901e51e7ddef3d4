#pragma once
// The command line's progress line: strain, shear rate, eta_r, steps per second, time left.
#include <cstdio>
#include <functional>

#include "core/simulation.hpp"

namespace densus {

// A RunOptions::onProgress that writes to `out` (nullptr: stderr). On a terminal one line is
// rewritten at most twice a second; elsewhere (a log file) a line every output.log_interval of
// strain, and one after `quietSeconds` without a line (a run crawling towards jamming advances
// its strain too slowly to be heard from otherwise; its line shows the current shear rate).
std::function<void(const RunProgress&)> progressLine(std::FILE* out, bool terminal, double quietSeconds = 60);

}  // namespace densus
