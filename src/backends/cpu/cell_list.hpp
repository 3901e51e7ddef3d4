#pragma once
// The CPU backend's neighbour search is the host one of the core (core/pair_search.hpp); these
// names keep it under cpu:: for the backend and its tests.
#include "core/pair_search.hpp"

namespace densus::cpu {

using densus::PairList;
using densus::buildPairList;
using densus::bruteForcePairList;

}  // namespace densus::cpu
