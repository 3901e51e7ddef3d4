#include "summary.hpp"

#include <nlohmann/json.hpp>

#include "configuration_io.hpp"  // writeFileAtomically

namespace densus {
namespace {

nlohmann::json countersToJson(const std::map<std::string, PhaseCounter>& counters) {
  nlohmann::json object = nlohmann::json::object();  // {} rather than null when empty
  for (const auto& [name, counter] : counters) {
    object[name] = {{"calls", counter.calls}, {"seconds", counter.seconds}};
  }
  return object;
}

template <typename Value>
nlohmann::json mapToJson(const std::map<std::string, Value>& values) {
  nlohmann::json object = nlohmann::json::object();
  for (const auto& [name, value] : values) object[name] = value;
  return object;
}

}  // namespace

std::string summaryToJson(const RunSummary& summary) {
  const nlohmann::json json = {
      {"phases", countersToJson(summary.phases)},
      {"effects", countersToJson(summary.effects)},
      {"storage_bytes", mapToJson(summary.storage_bytes)},
      {"values", mapToJson(summary.values)},
      {"info", mapToJson(summary.info)},
  };
  // Invalid UTF-8 (e.g. a path in another encoding) is replaced rather than failing the run.
  // Non-finite values come out as null (JSON has no NaN).
  return json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);
}

void writeSummary(const std::string& path, const RunSummary& summary) {
  writeFileAtomically(path, summaryToJson(summary) + "\n", /*overwrite=*/true);
}

}  // namespace densus
