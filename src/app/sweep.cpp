// Parameter sweeps: sweep file -> state points -> run directories -> local jobs or Slurm array.
#include "sweep.hpp"

#include <fcntl.h>
#include <signal.h>
#include <omp.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <nlohmann/json.hpp>
#include <ostream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <toml++/toml.h>
#include <utility>

#include "backends/registry.hpp"
#include "core/initial_state.hpp"
#include "core/io/checkpoint.hpp"
#include "core/io/content_hash.hpp"
#include "core/io/run_lock.hpp"
#include "core/simulation.hpp"
#include "core/stepper.hpp"
#include "messages.hpp"
#include "progress.hpp"

extern char** environ;

namespace densus {
namespace fs = std::filesystem;
namespace {

constexpr const char* kSceneFile = "scene.toml";
constexpr const char* kSweepJson = "sweep.json";
constexpr const char* kTasksFile = "tasks.txt";
constexpr const char* kSlurmFile = "sweep.slurm";
constexpr const char* kGpuTasksFile = "gpu_tasks.txt";
constexpr const char* kGpuSlurmFile = "sweep_gpu.slurm";
constexpr const char* kRunLog = "run.log";
// densus run's exit codes for a run that a stop signal ended with a checkpoint, and for one
// that jammed (apps/densus).
constexpr int kStoppedWithCheckpoint = 4;
constexpr int kJammedExitCode = 5;
constexpr std::size_t kMaxDirectoryName = 200;  // well below NAME_MAX = 255

[[noreturn]] void fail(const std::string& origin, const std::string& what) {
  throw InputError(origin + ": " + what);
}

// ---------------------------------------------------------------------------------------------
// Values.

// Shortest text that reads back as exactly `v` (std::to_chars is locale-independent).
std::string shortestNumber(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

std::string tomlString(const std::string& s) {
  std::string out = "\"";
  for (const unsigned char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

// Keeps a name usable as one path component on any POSIX file system and in shell scripts.
std::string filesystemSafe(const std::string& s) {
  std::string out;
  for (const char c : s) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' ||
                    c == '+' || c == '=' || c == '_';
    out += ok ? c : '_';
  }
  return out;
}

// A scalar TOML node as a scene override literal and a directory label; nullopt if not scalar.
std::optional<SweepValue> toSweepValue(const toml::node& node) {
  if (const auto* i = node.as_integer()) {
    const std::string s = std::to_string(i->get());
    return SweepValue{s, s};
  }
  if (const auto* d = node.as_floating_point()) {
    const double v = d->get();
    std::string label = shortestNumber(v);
    std::string literal = label;
    // "10" would re-read as an integer; a float field accepts both but keep the type as written.
    if (std::isfinite(v) && literal.find_first_of(".e") == std::string::npos) literal += ".0";
    return SweepValue{literal, label};
  }
  if (const auto* b = node.as_boolean()) {
    const std::string s = b->get() ? "true" : "false";
    return SweepValue{s, s};
  }
  if (const auto* s = node.as_string()) return SweepValue{tomlString(s->get()), s->get()};
  return std::nullopt;
}

std::string describe(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::date:
    case toml::node_type::time:
    case toml::node_type::date_time: return "a date/time";
    default: return "a value";
  }
}

// Leaves of a table as dotted keys in file order: `"particles.phi" = [...]` (one quoted key)
// and `particles.phi = [...]` (a nested table) mean the same thing.
struct Leaf {
  std::string key;
  const toml::node* node;
};
void collectLeaves(const toml::table& table, const std::string& prefix, std::vector<Leaf>& out) {
  for (const auto& [k, v] : table) {
    const std::string key = prefix + std::string(k.str());
    if (const auto* sub = v.as_table()) collectLeaves(*sub, key + ".", out);
    else out.push_back({key, &v});
  }
}
std::vector<Leaf> leavesInFileOrder(const toml::table& table, const std::string& origin,
                                    const std::string& where) {
  std::vector<Leaf> leaves;
  collectLeaves(table, "", leaves);
  // toml++ tables iterate sorted by key; the sweep order is the order in the file.
  std::stable_sort(leaves.begin(), leaves.end(), [](const Leaf& a, const Leaf& b) {
    const auto& pa = a.node->source().begin;
    const auto& pb = b.node->source().begin;
    return std::make_pair(pa.line, pa.column) < std::make_pair(pb.line, pb.column);
  });
  std::set<std::string> seen;
  for (const auto& leaf : leaves)
    if (!seen.insert(leaf.key).second) fail(origin, where + " " + leaf.key + " is given twice");
  return leaves;
}

// How the sweep gives its entries to the scene loader: the loader's messages about them start
// with it, and the sweep names its own entry instead.
constexpr const char* kSweepEntry = "sweep entry";

std::string withoutEntryPrefix(const std::string& message) {
  if (message.rfind(std::string(kSweepEntry) + " ", 0) != 0) return message;
  const auto colon = message.find(": ");
  return colon == std::string::npos ? message : message.substr(colon + 2);
}

std::string labelsOf(const SweepSpec& spec, const std::vector<SweepValue>& values) {
  std::string out;
  for (std::size_t k = 0; k < values.size(); ++k)
    out += (k ? ", " : "") + spec.keys[k] + "=" + values[k].label;
  return out;
}

bool hasKey(const std::vector<std::string>& overrides, const std::string& key) {
  for (const auto& o : overrides)
    if (o.compare(0, key.size() + 1, key + "=") == 0) return true;
  return false;
}

std::string readText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Temporary file in the same directory + rename: readers see the old file or the new one.
void writeFileAtomically(const fs::path& target, const std::string& text, mode_t mode = 0644) {
  std::string tmp = (target.parent_path() / ("." + target.filename().string() + ".tmp.XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) throw std::runtime_error(target.string() + ": cannot create a temporary file: " + std::strerror(errno));
  bool ok = ::fchmod(fd, mode) == 0;
  for (std::size_t done = 0; ok && done < text.size();) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    ok = n > 0;
    if (ok) done += static_cast<std::size_t>(n);
  }
  ok = ::fsync(fd) == 0 && ok;
  ok = ::close(fd) == 0 && ok;
  if (!ok || std::rename(tmp.c_str(), target.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw std::runtime_error(target.string() + ": cannot write: " + why);
  }
}

nlohmann::ordered_json jsonValue(const SweepValue& value) {
  const toml::table doc = toml::parse("v = " + value.toml);
  const toml::node& v = *doc.get("v");
  if (const auto* i = v.as_integer()) return i->get();
  if (const auto* d = v.as_floating_point()) return d->get();
  if (const auto* b = v.as_boolean()) return b->get();
  return v.as_string()->get();
}

std::string shellQuote(const std::string& s) {
  std::string out = "'";
  for (const char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Sweep file.

namespace {

// The sbatch options densus sweep writes itself, and where each comes from.
constexpr std::pair<const char*, const char*> kOwnSbatchOptions[] = {
    {"--array", "one task per point (per --points-per-task points on the GPU array)"},
    {"--output", "the sweep directory's slurm-%A_%a.out"},
    {"--job-name", "densus-<sweep name>"},
    {"--ntasks", "one task per array element"},
    {"--cpus-per-task", "the largest backend.threads of the points"},
    {"--gres", "densus sweep --gres (the GPU array)"},
};
constexpr std::pair<char, const char*> kOwnSbatchShortOptions[] = {
    {'a', "--array"}, {'o', "--output"}, {'J', "--job-name"}, {'n', "--ntasks"}, {'c', "--cpus-per-task"}};

// One sbatch option of [sweep.slurm] as it goes on an #SBATCH line: "--time=2:00:00", "-p gpu".
void checkSbatchOption(const std::string& option, const std::string& path, const std::string& field) {
  const std::string shown = field + ": " + tomlString(option);
  const bool printable = std::all_of(option.begin(), option.end(), [](unsigned char c) { return c >= 0x20 && c != 0x7f; });
  if (option.size() < 2 || option[0] != '-' || !printable || option.find('#') != std::string::npos)
    fail(path, shown + ": expected an sbatch option on one line, e.g. \"--time=2:00:00\", \"--partition=gpu\" "
               "or \"--account=NAME\"");
  // A short option is its first two characters ("-c4", "-c 4"), a long one runs to '=' or a blank.
  std::string name = option[1] == '-' ? option.substr(0, option.find_first_of("= ")) : option.substr(0, 2);
  if (option[1] != '-')
    for (const auto& [letter, longName] : kOwnSbatchShortOptions)
      if (name[1] == letter) name = longName;
  if (option[1] == '-' && name.size() < 3)
    fail(path, shown + ": expected an sbatch option on one line, e.g. \"--time=2:00:00\", \"--partition=gpu\" "
               "or \"--account=NAME\"");
  // sbatch takes any unambiguous start of a long option for the whole ("--arr=0-3" is --array),
  // so a start of one of densus's own is refused too.
  for (const auto& [own, from] : kOwnSbatchOptions) {
    const std::string ownName(own);
    if (name == ownName)
      fail(path, shown + ": densus sweep writes " + ownName + " itself (" + from + "); give other sbatch options here");
    if (option[1] == '-' && ownName.compare(0, name.size(), name) == 0)
      fail(path, shown + ": sbatch reads " + name + " as the start of " + ownName + ", which densus sweep writes itself (" +
                     from + "); give other sbatch options here, each name written out");
  }
}

void readSbatchOptions(const toml::node& slurm, const std::string& path, SweepSpec& spec) {
  const toml::table* table = slurm.as_table();
  if (!table) fail(path, "sweep.slurm: expected a table [sweep.slurm] with sbatch = [\"--time=2:00:00\", ...]");
  std::vector<std::string> both, cpu, gpu;
  for (const auto& [k, v] : *table) {
    const std::string key(k.str()), field = "sweep.slurm." + key;
    std::vector<std::string>* into = key == "sbatch" ? &both : key == "sbatch_cpu" ? &cpu : key == "sbatch_gpu" ? &gpu : nullptr;
    if (!into) fail(path, "unknown key '" + field + "' (allowed in [sweep.slurm]: sbatch, sbatch_cpu, sbatch_gpu)");
    const toml::array* array = v.as_array();
    if (const auto* one = v.as_string())
      fail(path, field + " = " + tomlString(one->get()) + ": expected an array of sbatch options: " + key + " = [" +
                     tomlString(one->get()) + "]");
    if (!array) fail(path, field + ": expected an array of sbatch options, e.g. [\"--time=2:00:00\"], got " + describe(v));
    for (const toml::node& element : *array) {
      const auto* option = element.as_string();
      if (!option) fail(path, field + ": expected strings (sbatch options), got " + describe(element));
      checkSbatchOption(option->get(), path, field);
      into->push_back(option->get());
    }
  }
  spec.sbatchCpu = both;
  spec.sbatchCpu.insert(spec.sbatchCpu.end(), cpu.begin(), cpu.end());
  spec.sbatchGpu = both;
  spec.sbatchGpu.insert(spec.sbatchGpu.end(), gpu.begin(), gpu.end());
}

// The sweep file's own #SBATCH lines, after those densus writes.
std::string sbatchLines(const std::vector<std::string>& options) {
  if (options.empty()) return "";
  std::string out = "# from the sweep file's [sweep.slurm]\n";
  for (const std::string& o : options) out += "#SBATCH " + o + "\n";
  return out;
}

}  // namespace

SweepSpec parseSweep(const std::string& tomlText, const std::string& path) {
  toml::table doc;
  try {
    doc = toml::parse(tomlText, path);
  } catch (const toml::parse_error& e) {
    fail(path, "TOML syntax error at line " + std::to_string(e.source().begin.line) + ", column " +
                   std::to_string(e.source().begin.column) + ": " + std::string(e.description()));
  }
  for (const auto& [k, v] : doc)
    if (k.str() != "sweep") fail(path, "unknown key '" + std::string(k.str()) + "' (a sweep file has one table, [sweep])");
  const toml::table* sweep = doc["sweep"].as_table();
  if (!sweep) fail(path, "missing table [sweep] (with base = \"scene.toml\" and [sweep.vary])");
  for (const auto& [k, v] : *sweep) {
    const std::string key(k.str());
    if (key != "base" && key != "name" && key != "vary" && key != "set" && key != "slurm")
      fail(path, "unknown key 'sweep." + key + "' (allowed in [sweep]: base, name, vary, set, slurm)");
  }

  SweepSpec spec;
  spec.path = path;
  const auto base = (*sweep)["base"].value<std::string>();
  if (!base || base->empty()) fail(path, "sweep.base: expected the base scene file, e.g. base = \"scene.toml\"");
  const fs::path basePath(*base);
  spec.basePath = (basePath.is_relative() ? fs::path(path).parent_path() / basePath : basePath).string();

  spec.name = fs::path(path).stem().string();
  if (const toml::node* name = sweep->get("name")) {
    const auto* s = name->as_string();
    if (!s) fail(path, "sweep.name: expected a string");
    spec.name = s->get();
  }
  if (spec.name.empty() || spec.name == "." || spec.name == ".." || filesystemSafe(spec.name) != spec.name)
    fail(path, "sweep.name = " + tomlString(spec.name) +
                   ": must be a non-empty directory name of letters, digits and . _ - + =");
  if (spec.name.size() > kMaxDirectoryName)  // the file system's limit is 255 bytes
    fail(path, "sweep.name = " + tomlString(spec.name.substr(0, 20)) + "... (" + std::to_string(spec.name.size()) +
                   " characters): at most " + std::to_string(kMaxDirectoryName) + " (it names the sweep's directory)");

  const toml::node* vary = sweep->get("vary");
  if (!vary || !vary->is_table() || vary->as_table()->empty())
    fail(path, "[sweep.vary] is missing or empty: give at least one key, e.g. \"particles.phi\" = [0.45, 0.5]");
  for (const Leaf& leaf : leavesInFileOrder(*vary->as_table(), path, "[sweep.vary]")) {
    const auto* array = leaf.node->as_array();
    if (!array) fail(path, "[sweep.vary] " + leaf.key + ": expected an array of values, got " + describe(*leaf.node));
    if (array->empty()) fail(path, "[sweep.vary] " + leaf.key + " = []: the array is empty (a sweep needs at least one value)");
    std::vector<SweepValue> values;
    for (const toml::node& element : *array) {
      auto value = toSweepValue(element);
      if (!value) fail(path, "[sweep.vary] " + leaf.key + ": expected numbers, booleans or strings, got " + describe(element));
      values.push_back(*value);
    }
    spec.keys.push_back(leaf.key);
    spec.values.push_back(std::move(values));
  }

  if (const toml::node* set = sweep->get("set")) {
    if (!set->is_table()) fail(path, "sweep.set: expected a table [sweep.set] of fixed scene values");
    for (const Leaf& leaf : leavesInFileOrder(*set->as_table(), path, "[sweep.set]")) {
      const auto value = toSweepValue(*leaf.node);
      if (!value) fail(path, "[sweep.set] " + leaf.key + ": expected a number, boolean or string, got " + describe(*leaf.node));
      if (std::find(spec.keys.begin(), spec.keys.end(), leaf.key) != spec.keys.end())
        fail(path, leaf.key + " is in both [sweep.vary] and [sweep.set]");
      spec.fixed.push_back(leaf.key + "=" + value->toml);
    }
  }
  if (const toml::node* slurm = sweep->get("slurm")) readSbatchOptions(*slurm, path, spec);
  return spec;
}

SweepSpec loadSweep(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(path + ": sweep file not found (or not a file)");
  return parseSweep(readText(path), path);
}

// ---------------------------------------------------------------------------------------------
// Expansion.

std::string pointDirectoryName(std::size_t index, std::size_t count,
                               const std::vector<std::string>& keys,
                               const std::vector<SweepValue>& values) {
  const std::size_t width = std::max<std::size_t>(3, std::to_string(count > 0 ? count - 1 : 0).size());
  std::string name = std::to_string(index);
  name.insert(0, width > name.size() ? width - name.size() : 0, '0');
  auto lastPart = [](const std::string& key) { return key.substr(key.rfind('.') + 1); };
  for (std::size_t k = 0; k < keys.size(); ++k) {
    std::string label = lastPart(keys[k]);
    for (std::size_t j = 0; j < keys.size(); ++j)
      if (j != k && lastPart(keys[j]) == label) label = keys[k];  // ambiguous: the whole key
    name += "_" + label + "=" + values[k].label;
  }
  name = filesystemSafe(name);
  // The index prefix alone keeps names unique, so a long name may be cut.
  return name.size() > kMaxDirectoryName ? name.substr(0, kMaxDirectoryName) : name;
}

std::vector<SweepPoint> expandSweep(const SweepSpec& spec) {
  std::error_code ec;
  if (!fs::is_regular_file(spec.basePath, ec))
    fail(spec.path, "sweep.base: scene file " + spec.basePath + " not found");
  // The base scene alone: its own errors name its own file.
  checkSceneRunnable(loadScene(spec.basePath), spec.basePath);
  const fs::path sweepDir = fs::path(spec.path).parent_path();
  auto load = [&](const std::vector<std::string>& overrides, const std::string& context) {
    try {
      Scene scene = loadScene(spec.basePath, overrides, kSweepEntry);
      checkSceneRunnable(scene);
      // A configuration given in the sweep file is relative to the sweep file; make it absolute
      // so that scene.toml works from its own directory.
      auto& conf = scene.particles.configuration;
      if (!conf.empty()) {
        fs::path p(conf);
        if (p.is_relative() && hasKey(overrides, "particles.configuration")) p = sweepDir / p;
        conf = fs::absolute(p).lexically_normal().string();
        if (!fs::is_regular_file(conf, ec))
          throw InputError("particles.configuration = " + tomlString(conf) + ": file not found");
      }
      return scene;
    } catch (const InputError& e) {
      fail(spec.path, context + ": " + withoutEntryPrefix(e.what()));
    }
  };
  std::size_t count = 1;
  constexpr std::size_t kMaxPoints = 100000;  // a typo such as 1e5 values is not a sweep
  for (const auto& values : spec.values) {
    count *= values.size();
    if (count > kMaxPoints) fail(spec.path, "the sweep has more than " + std::to_string(kMaxPoints) + " state points");
  }
  std::vector<SweepPoint> points;
  std::map<std::string, std::size_t> seen;  // resolved scene text -> first point with it
  std::vector<std::size_t> digit(spec.keys.size(), 0);  // odometer, last key fastest
  for (std::size_t index = 0; index < count; ++index) {
    SweepPoint point;
    point.index = index;
    std::vector<std::string> overrides = spec.fixed;
    for (std::size_t k = 0; k < spec.keys.size(); ++k) {
      point.values.push_back(spec.values[k][digit[k]]);
      overrides.push_back(spec.keys[k] + "=" + point.values.back().toml);
    }
    const std::string labels = labelsOf(spec, point.values);
    point.scene = load(overrides, "state point " + std::to_string(index) + " (" + labels + ")");
    const auto [it, fresh] = seen.emplace(sceneToToml(point.scene), index);
    if (!fresh)
      fail(spec.path, "state points " + std::to_string(it->second) + " and " + std::to_string(index) +
                          " are the same scene (" + labels + "): remove the repeated value");
    point.directory = pointDirectoryName(index, count, spec.keys, point.values);
    points.push_back(std::move(point));
    for (std::size_t k = spec.keys.size(); k-- > 0;) {
      if (++digit[k] < spec.values[k].size()) break;
      digit[k] = 0;
    }
  }
  return points;
}

// ---------------------------------------------------------------------------------------------
// Directories.

PointStatus pointStatus(const fs::path& dir) {
  std::error_code ec;
  // First: a live run looks "killed" (outputs, no completed summary) until it ends.
  if (!runDirectoryHolder(dir.string()).empty()) return PointStatus::Running;
  const fs::path summary = dir / "summary.json";
  if (fs::exists(summary, ec)) {
    try {
      std::ifstream in(summary);
      const auto json = nlohmann::json::parse(in);
      const auto& status = json.at("info").at("status");
      if (status == "completed") return PointStatus::Finished;
      if (status == "jammed") return PointStatus::Jammed;
    } catch (const std::exception&) {
      // Unreadable or incomplete: not a completed run.
    }
    return PointStatus::Killed;
  }
  if (fs::exists(dir / "trajectory.h5", ec) || fs::exists(dir / "final.conf", ec))
    return PointStatus::Killed;
  return PointStatus::Fresh;
}

void checkConcurrentPointsFitInMemory(const std::vector<SweepPoint>& points, int jobs, const MemoryLimit& limit) {
  std::vector<double> particles;
  for (const SweepPoint& p : points)
    if (p.scene.backend.name == "cpu" && p.scene.particles.configuration.empty())
      particles.push_back(spheresOfScene(p.scene));
  const std::size_t together = std::min(particles.size(), static_cast<std::size_t>(std::max(jobs, 1)));
  std::partial_sort(particles.begin(), particles.begin() + together, particles.end(), std::greater<>());
  double sum = 0;
  for (std::size_t k = 0; k < together; ++k) sum += particles[k];
  checkParticlesFitInMemory(sum, "cpu", limit,
                            together > 1 ? "--jobs " + std::to_string(jobs) + " (the " + std::to_string(together) +
                                               " largest CPU points at once; fewer jobs need less)"
                                         : std::string("the sweep's largest CPU point"));
}

// A dry run lists; it does not judge: an unreadable file is a "?", not an error.
std::string pointStrain(const fs::path& dir, PointStatus status) {
  double strain = 0;
  try {
    if (status == PointStatus::Finished || status == PointStatus::Jammed) {
      std::ifstream in(dir / "summary.json");
      strain = nlohmann::json::parse(in).at("values").at("strain").get<double>();
    } else {
      std::error_code ec;
      const fs::path checkpoint = dir / kCheckpointFile;
      if (status == PointStatus::Fresh || !fs::exists(checkpoint, ec)) return "-";
      strain = readCheckpoint(checkpoint.string()).state.strain;
    }
  } catch (const std::exception&) {
    return "?";
  }
  char text[32];
  std::snprintf(text, sizeof text, "%.4g", strain);
  return text;
}

const char* toString(PointStatus status) {
  switch (status) {
    case PointStatus::Fresh: return "fresh";
    case PointStatus::Killed: return "killed";
    case PointStatus::Finished: return "finished";
    case PointStatus::Jammed: return "jammed";
    case PointStatus::Running: return "running";
  }
  return "?";
}

int pointThreads(const Scene& scene) { return scene.backend.threads > 0 ? scene.backend.threads : 1; }

double movableEndStrain(const Scene& scene) {
  return scene.stages.empty() && !scene.oscillation.enabled ? scene.integrator.end_strain : 0;
}

namespace {

// The strain a completed run reached, as its clock counts it (summary.json's strain is signed: a
// negative rate ends at -end_strain); NaN when unreadable.
double completedAtStrain(const fs::path& dir) {
  try {
    std::ifstream in(dir / "summary.json");
    return std::abs(nlohmann::json::parse(in).at("values").at("strain").get<double>());
  } catch (const std::exception&) {
    return std::nan("");
  }
}

// A scene as far as a point's run is concerned: its text with the end strain left out where a
// resume can move it (a run of one stage), the whole text otherwise.
std::string matchKey(Scene scene) {
  if (movableEndStrain(scene) > 0) scene.integrator.end_strain = 1;
  return sceneToToml(scene);
}

// The end strain of a point's written scene when it differs from `wanted` in that alone (a run of
// one stage); none when anything else differs or the file does not parse.
std::optional<double> endStrainIfOnlyItDiffers(const std::string& written, const Scene& wanted,
                                               const fs::path& file) {
  if (movableEndStrain(wanted) <= 0) return std::nullopt;
  try {
    const Scene old = parseScene(written, {}, file.string());
    if (matchKey(old) == matchKey(wanted)) return old.integrator.end_strain;
  } catch (const InputError&) {
    // Not a scene densus wrote: it differs.
  }
  return std::nullopt;
}

// The fields in which two scenes as densus writes them (sceneToToml: `[table]` and `[[array]]`
// headers, then `key = value` lines) differ, as "table.key (X there, Y now)", an array's tables
// numbered as the scene's errors number them ("stages[1].value"), at most three and then a count;
// empty when the texts have no such lines to compare.
std::string differingFields(const std::string& there, const std::string& now) {
  auto fields = [](const std::string& text) {
    std::map<std::string, std::string> out;
    std::map<std::string, int> arrayTables;
    std::istringstream in(text);
    std::string table;
    for (std::string line; std::getline(in, line);) {
      if (!line.empty() && line.front() == '[') {
        const auto first = line.find_first_not_of('[');
        table = line.substr(first, line.find(']') - first);
        if (first == 2) table += "[" + std::to_string(arrayTables[table]++) + "]";
        continue;
      }
      const auto eq = line.find(" = ");
      if (eq != std::string::npos && line.front() != '#')
        out[table + "." + line.substr(0, eq)] = line.substr(eq + 3);
    }
    return out;
  };
  const auto a = fields(there), b = fields(now);
  std::vector<std::string> diffs;
  for (const auto& [key, value] : a) {
    const auto it = b.find(key);
    if (it == b.end()) diffs.push_back(key + " (" + value + " there, absent now)");
    else if (it->second != value) diffs.push_back(key + " (" + value + " there, " + it->second + " now)");
  }
  for (const auto& [key, value] : b)
    if (!a.count(key)) diffs.push_back(key + " (absent there, " + value + " now)");
  std::string out;
  for (std::size_t k = 0; k < diffs.size() && k < 3; ++k) out += (k ? ", " : "") + diffs[k];
  if (diffs.size() > 3) out += " and " + std::to_string(diffs.size() - 3) + " more";
  return out;
}

// Strains in messages: as short as they can be, as a user wrote them.
std::string strainText(double strain) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", strain);
  return text;
}

// True when a finished point's run completed short of its scene's end strain (the sweep's
// end_strain raised since); false when its summary.json cannot tell (no strain there).
bool completedShortOfItsScene(const fs::path& dir, const Scene& scene) {
  const double end = movableEndStrain(scene);
  const double reached = completedAtStrain(dir);
  // The last step of a run lands on its end strain, up to rounding.
  return end > 0 && std::isfinite(reached) && end > reached * (1 + 1e-9);
}

}  // namespace

bool resumes(const PointPlan& plan) { return plan.action == PointAction::Resume || plan.action == PointAction::ShearOn; }

PointPlan planPoint(const fs::path& dir, const Scene& scene, bool force) {
  const PointStatus status = pointStatus(dir);
  // A resume goes on to the scene's end strain: the sweep's, raised since the run began or ended.
  const double end = movableEndStrain(scene);
  // Even with --force: restarting would truncate the live run's log before its lock refused us.
  if (status == PointStatus::Running) return {PointAction::LeaveRunning};
  if (force) return {PointAction::Restart};
  switch (status) {
    case PointStatus::Fresh: return {PointAction::Run};
    case PointStatus::Finished:
      return completedShortOfItsScene(dir, scene) ? PointPlan{PointAction::ShearOn, end} : PointPlan{PointAction::Skip};
    case PointStatus::Jammed: return {PointAction::SkipJammed};
    default: break;
  }
  // Killed: it continues from its checkpoint; without one it restarts.
  std::error_code ec;
  if (fs::exists(dir / kCheckpointFile, ec)) return {PointAction::Resume, end};
  return {PointAction::Restart};
}

std::vector<std::string> pointCommandLine(const std::string& executable, const fs::path& dir, const Scene& scene,
                                          const PointPlan& plan) {
  if (!resumes(plan)) {
    std::vector<std::string> argv = {executable, "run", (dir / kSceneFile).string(), "--out", dir.string()};
    if (plan.action == PointAction::Restart) argv.push_back("--force");
    return argv;
  }
  // On the point's backend options, as in a thread (runPointInThread), not its checkpoint's.
  std::vector<std::string> argv = {executable, "run", "--resume", dir.string(), "--backend", scene.backend.name,
                                   "--threads", std::to_string(scene.backend.threads),
                                   std::string("--time-phases=") + (scene.backend.time_phases ? "true" : "false")};
  if (plan.endStrain > 0) {
    char end[40];
    std::snprintf(end, sizeof end, "%.17g", plan.endStrain);  // the scene's value, bit for bit
    argv.insert(argv.end(), {"--end-strain", end});
  }
  return argv;
}

std::vector<RenumberedPoint> renumberedPoints(const fs::path& sweepDir, const std::vector<SweepPoint>& points) {
  std::vector<RenumberedPoint> moves;
  std::error_code ec;
  if (!fs::is_directory(sweepDir, ec)) return moves;
  std::set<std::string> names;
  for (const SweepPoint& p : points) names.insert(p.directory);
  // Directories of an earlier expansion that no point of this one names, by their scenes (parsed
  // once each: a sweep of thousands of points may be renumbered whole).
  std::vector<fs::path> earlier;
  for (const auto& entry : fs::directory_iterator(sweepDir, ec))
    if (entry.is_directory(ec) && !names.count(entry.path().filename().string()) &&
        fs::is_regular_file(entry.path() / kSceneFile, ec))
      earlier.push_back(entry.path());
  std::sort(earlier.begin(), earlier.end());  // the order of a listing is the file system's
  std::multimap<std::string, fs::path> byScene;  // matchKey -> directory, the first in name order first
  for (const fs::path& dir : earlier) {
    try {
      const Scene scene = parseScene(readText(dir / kSceneFile), {}, (dir / kSceneFile).string());
      byScene.emplace(matchKey(scene), dir);
    } catch (const InputError&) {
      // Not a scene densus wrote: no point's run.
    }
  }
  for (const SweepPoint& p : points) {
    if (byScene.empty()) break;
    const fs::path to = sweepDir / p.directory;
    if (fs::exists(to, ec)) continue;
    // The same scene but perhaps its end strain: a larger one shears on once moved, a smaller
    // one is refused (checkExistingPoints), as for a point that kept its number.
    const std::string key = matchKey(p.scene);
    const auto found = byScene.lower_bound(key);  // the first of its equals (find may give any)
    if (found == byScene.end() || found->first != key) continue;
    moves.push_back({p.index, found->second, to});
    byScene.erase(found);
  }
  return moves;
}

void renamePoints(const std::vector<RenumberedPoint>& moves, std::ostream& log) {
  // All checked before any is moved: a live run's directory must not move under it.
  for (const RenumberedPoint& m : moves) {
    const std::string holder = runDirectoryHolder(m.from.string());
    if (!holder.empty())
      throw InputError(m.from.string() + ": holds state point " + std::to_string(m.index) + " of this sweep, now " +
                       m.to.filename().string() + " (the points renumbered: the sweep has new values), and is "
                       "running in another process (" + holder + "); run the sweep again once it has ended");
  }
  for (const RenumberedPoint& m : moves) {
    fs::rename(m.from, m.to);
    log << "densus sweep: " << m.from.filename().string() << " is now " << m.to.filename().string()
        << " (the same state point, renumbered: the sweep has new values)\n";
  }
}

void checkExistingPoints(const fs::path& sweepDir, const std::vector<SweepPoint>& points, bool force) {
  std::error_code ec;
  if (fs::exists(sweepDir, ec) && !fs::is_directory(sweepDir, ec))
    throw InputError(sweepDir.string() + ": exists and is not a directory");
  for (const SweepPoint& point : points) {
    const fs::path dir = sweepDir / point.directory;
    if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
      throw InputError(dir.string() + ": exists and is not a directory");
    const fs::path scene = dir / kSceneFile;
    if (force || !fs::exists(scene, ec)) continue;
    const std::string written = readText(scene);
    if (written == sceneToToml(point.scene)) continue;
    const std::string remedy = "use another --out or name, or pass --force to rewrite the scenes and rerun every point";
    // A larger end strain alone: the point's run shears on to it (runSweepLocally, the Slurm scripts).
    const std::optional<double> was = endStrainIfOnlyItDiffers(written, point.scene, scene);
    const double wanted = point.scene.integrator.end_strain;
    if (was && *was < wanted) continue;
    if (was)
      throw InputError("integrator.end_strain = " + strainText(wanted) + " of state point " +
                       std::to_string(point.index) + ": below the " + strainText(*was) + " of " + scene.string() +
                       "; a sweep shears its points on to a larger end strain, never back; " + remedy);
    const std::string fields = differingFields(written, sceneToToml(point.scene));
    throw InputError(scene.string() + ": differs from state point " + std::to_string(point.index) +
                     " of this sweep" + (fields.empty() ? "" : " in " + fields) +
                     ": the sweep or its base scene changed, or a newer densus's shipped scene (a "
                     "field's old value in [sweep.set] keeps it); " + remedy);
  }
}

void writeSweepFiles(const fs::path& sweepDir, const SweepSpec& spec, const std::vector<SweepPoint>& points) {
  fs::create_directories(sweepDir);
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (const SweepPoint& point : points) {
    const fs::path dir = sweepDir / point.directory;
    fs::create_directories(dir);
    const std::string text = sceneToToml(point.scene);
    const fs::path scene = dir / kSceneFile;
    if (!fs::exists(scene) || readText(scene) != text) writeFileAtomically(scene, text);
    nlohmann::ordered_json values = nlohmann::ordered_json::object();
    for (std::size_t k = 0; k < spec.keys.size(); ++k) values[spec.keys[k]] = jsonValue(point.values[k]);
    list.push_back({{"index", point.index}, {"directory", point.directory}, {"values", values}});
  }
  nlohmann::ordered_json json;
  json["name"] = spec.name;
  json["sweep_file"] = fs::absolute(spec.path).lexically_normal().string();
  json["base"] = fs::absolute(spec.basePath).lexically_normal().string();
  json["keys"] = spec.keys;
  json["set"] = spec.fixed;
  // The sbatch options of [sweep.slurm], where the sweep file has them (both arrays' lists, resolved).
  if (!spec.sbatchCpu.empty() || !spec.sbatchGpu.empty())
    json["slurm"] = {{"sbatch_cpu", spec.sbatchCpu}, {"sbatch_gpu", spec.sbatchGpu}};
  json["points"] = list;
  writeFileAtomically(sweepDir / kSweepJson, json.dump(2) + "\n");
}

// ---------------------------------------------------------------------------------------------
// Slurm.

std::string slurmScript(const fs::path& sweepDir, const std::string& name,
                        const std::vector<SweepPoint>& points, const std::string& executable,
                        bool rerunAll, const std::vector<std::string>& sbatch) {
  int cpus = 1;
  for (const SweepPoint& p : points) cpus = std::max(cpus, pointThreads(p.scene));
  const bool movable = std::all_of(points.begin(), points.end(),
                                   [](const SweepPoint& p) { return movableEndStrain(p.scene) > 0; });
  const std::string dir = fs::absolute(sweepDir).lexically_normal().string();
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# densus sweep '" << name << "': " << points.size() << " state points as a Slurm job array.\n"
    << "# Submit with: sbatch " << dir << "/" << kSlurmFile << "   (docs/sweeps.md)\n"
    << "#SBATCH --job-name=densus-" << name << "\n"
    << "#SBATCH --array=0-" << (points.empty() ? 0 : points.size() - 1) << "\n"
    << "#SBATCH --ntasks=1\n"
    << "#SBATCH --cpus-per-task=" << cpus << "\n"
    << "#SBATCH --output=" << dir << "/slurm-%A_%a.out\n"
    << sbatchLines(sbatch)
    << "set -euo pipefail\n"
    << "sweep_dir=" << shellQuote(dir) << "\n"
    << "densus=" << shellQuote(executable) << "\n"
    << "# Task k runs the point whose directory is on line k+1 of tasks.txt.\n"
    << "line=$((SLURM_ARRAY_TASK_ID + 1))\n"
    << "dir=$(sed -n \"${line}p\" \"$sweep_dir/" << kTasksFile << "\")\n"
    << "if [ -z \"$dir\" ]; then echo \"densus sweep: no line $line in $sweep_dir/" << kTasksFile
    << "\" >&2; exit 2; fi\n"
    << "# summary.json is written, atomically, only when a run completes.\n"
    << "rerun_all=" << (rerunAll ? 1 : 0) << "   # 1: generated with --force, rerun every point\n"
    << "# A resume goes on to the point's integrator.end_strain (scene.toml): a completed point whose\n"
    << "# scene asks for more strain (the sweep's end_strain raised since) shears on from its last\n"
    << "# checkpoint; one that has reached it is skipped.\n"
    << "movable_end=" << (movable ? 1 : 0) << "   # 0: [[stages]] or [oscillation], whose ends a resume does not move\n"
    << "end=\"\"\n"
    << "if [ \"$movable_end\" = 1 ]; then\n"
    << "  end=$(awk '/^\\[/ { table = $0 } table == \"[integrator]\" && $1 == \"end_strain\" { print $3 }' \"$dir/"
    << kSceneFile << "\")\n"
    << "fi\n"
    << "shear_on=0\n"
    << "if [ \"$rerun_all\" = 0 ] && grep -qs '\"status\": *\"completed\"' \"$dir/summary.json\"; then\n"
    << "  # Its strain as its clock counts it (summary.json's is signed: a negative rate ends at -end_strain).\n"
    << "  reached=$(awk -F': *' '$1 ~ /^ *\"strain\"$/ { v = $2 + 0; printf \"%.17g\", v < 0 ? -v : v; exit }' \"$dir/summary.json\")\n"
    << "  if [ -z \"$end\" ] || [ -z \"$reached\" ] ||\n"
    << "     awk -v e=\"$end\" -v r=\"$reached\" 'BEGIN { exit !(e <= r * (1 + 1e-9)) }'; then\n"
    << "    echo \"densus sweep: $dir is already completed; skipping\"\n"
    << "    exit 0\n"
    << "  fi\n"
    << "  echo \"densus sweep: $dir completed at strain $(printf '%.6g' \"$reached\"), shears on to $end (integrator.end_strain)\"\n"
    << "  shear_on=1\n"
    << "fi\n"
    << "# A jammed run (the flow stopped under the applied stress) is a result too.\n"
    << "if [ \"$rerun_all\" = 0 ] && grep -qs '\"status\": *\"jammed\"' \"$dir/summary.json\"; then\n"
    << "  echo \"densus sweep: $dir is already jammed; skipping\"\n"
    << "  exit 0\n"
    << "fi\n"
    << "# A point that another process is running (its run lock held) is left to it: starting it\n"
    << "# here would truncate that run's log before the lock refused this task.\n"
    << "lock=\"$dir/" << kLockFile << "\"\n"
    << "if [ -e \"$lock\" ] && command -v flock > /dev/null && ! flock -n -s \"$lock\" true 2> /dev/null; then\n"
    << "  echo \"densus sweep: $dir is running in another process ($(cat \"$lock\" 2> /dev/null)); leaving it\"\n"
    << "  exit 0\n"
    << "fi\n"
    << "# Exit code 5: the point jammed, which is a result and not a failed task.\n"
    << "finish() { if [ \"$1\" = " << kJammedExitCode << " ]; then echo \"densus sweep: $dir jammed (see $dir/" << kRunLog
    << ")\"; exit 0; fi; exit \"$1\"; }\n"
    << "# A killed run with a checkpoint continues from it (on this array's backend and threads,\n"
    << "# whatever a hand-continued run left in its checkpoint); other outputs are restarted.\n"
    << "# (A completed point to shear on goes this way too: without a checkpoint, densus says why.)\n"
    << "if [ \"$rerun_all\" = 0 ] && { [ -e \"$dir/checkpoint.bin\" ] || [ \"$shear_on\" = 1 ]; }; then\n"
    << "  rc=0; OMP_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-" << cpus << "}\" \"$densus\" run --resume \"$dir\" ${end:+--end-strain \"$end\"} --backend cpu --threads 0 >> \"$dir/" << kRunLog << "\" 2>&1 || rc=$?\n"
    << "  finish \"$rc\"\n"
    << "fi\n"
    << "force=\"\"\n"
    << "if [ \"$rerun_all\" = 1 ] || [ -e \"$dir/trajectory.h5\" ] || [ -e \"$dir/summary.json\" ]; then\n"
    << "  force=--force\n"
    << "fi\n"
    << "export OMP_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-" << cpus << "}\"\n"
    << "rc=0; \"$densus\" run \"$dir/" << kSceneFile << "\" --out \"$dir\" $force > \"$dir/" << kRunLog
    << "\" 2>&1 || rc=$?\n"
    << "finish \"$rc\"\n";
  return s.str();
}

std::string slurmGpuScript(const fs::path& sweepDir, const std::string& name,
                           const std::vector<SweepPoint>& points, const std::string& executable,
                           bool rerunAll, const SlurmGpuOptions& gpu) {
  checkGresRequest(gpu.gres);
  if (gpu.pointsPerTask < 1)
    throw InputError("--points-per-task " + std::to_string(gpu.pointsPerTask) + ": must be a whole number >= 1");
  const int perTask = gpu.pointsPerTask;
  const int runsPerTaskGpu = runsPerGpu(gpu.runsPerGpu.value_or(perTask), 1, 1);
  int threads = 1;
  for (const SweepPoint& p : points) threads = std::max(threads, pointThreads(p.scene));
  // A core for each point that runs at once (its launches, copies and output).
  const int cpus = threads * std::min(perTask, runsPerTaskGpu);
  const std::size_t tasks = (points.size() + perTask - 1) / perTask;
  const std::string dir = fs::absolute(sweepDir).lexically_normal().string();
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# densus sweep '" << name << "': " << points.size() << " cuda state points as a Slurm job array, "
    << perTask << " per task, each task on the GPUs of --gres.\n"
    << "# Submit with: sbatch " << dir << "/" << kGpuSlurmFile << "   (docs/sweeps.md)\n"
    << "#SBATCH --job-name=densus-" << name << "-gpu\n"
    << "#SBATCH --array=0-" << (tasks == 0 ? 0 : tasks - 1) << "\n"
    << "#SBATCH --ntasks=1\n"
    << "#SBATCH --gres=" << gpu.gres << "\n"
    << "#SBATCH --cpus-per-task=" << cpus << "\n"
    << "#SBATCH --output=" << dir << "/slurm-gpu-%A_%a.out\n"
    << sbatchLines(gpu.sbatch)
    << "set -euo pipefail\n"
    << "sweep_dir=" << shellQuote(dir) << "\n"
    << "densus=" << shellQuote(executable) << "\n"
    << "points_per_task=" << perTask << "\n"
    << "# Task k runs the points on lines k*points_per_task+1 to (k+1)*points_per_task of\n"
    << "# gpu_tasks.txt as threads of one densus sweep on the GPUs Slurm gave it (CUDA_VISIBLE_DEVICES):\n"
    << "# completed points are skipped, checkpointed ones resumed, killed ones restarted, and a stop\n"
    << "# signal (the time limit) leaves checkpoints that the next submission continues.\n"
    << "first=$((SLURM_ARRAY_TASK_ID * points_per_task + 1))\n"
    << "last=$((first + points_per_task - 1))\n"
    << "mapfile -t dirs < <(sed -n \"${first},${last}p\" \"$sweep_dir/" << kGpuTasksFile << "\")\n"
    << "if [ \"${#dirs[@]}\" = 0 ]; then echo \"densus sweep: no lines $first-$last in $sweep_dir/"
    << kGpuTasksFile << "\" >&2; exit 2; fi\n"
    << "exec \"$densus\" sweep --run-dirs \"${dirs[@]}\" --runs-per-gpu " << runsPerTaskGpu
    << (rerunAll ? " --force" : "") << (rerunAll ? "   # generated with --force: reruns every point" : "")
    << "\n";
  return s.str();
}

namespace {

// The last line of a script densus writes carries the hash of the lines above it, so that a
// script edited since (#SBATCH lines added by hand) is told from one to refresh: writing the
// sweep again must not throw the edits away.
constexpr const char* kScriptMark = "# densus sweep wrote this script; its hash (edited scripts are kept): ";

std::string markedScript(const std::string& script) {
  char hash[17];
  std::snprintf(hash, sizeof hash, "%016llx", static_cast<unsigned long long>(fnv1a64(script)));
  return script + kScriptMark + hash + "\n";
}

// True when `text` is a script as markedScript wrote it, unchanged since.
bool unedited(const std::string& text) {
  const std::size_t at = text.rfind(kScriptMark);
  return at != std::string::npos && markedScript(text.substr(0, at)) == text;
}

// An existing script that was edited by hand (or written before scripts were marked) is left as
// it is, and nothing is written: the user moves it away, or gives the options to sbatch.
void checkScriptUnedited(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return;
  const std::string text = readText(path);
  if (unedited(text)) return;
  const bool marked = text.find(kScriptMark) != std::string::npos;
  throw InputError(path.string() + (marked ? ": edited since densus sweep wrote it (the hash on its last line no "
                                             "longer matches)"
                                           : ": not marked as densus sweep's (no hash line: written by hand, or by "
                                             "a densus older than the mark)") +
                   ", so it is kept and nothing is written; move it away to have it written again (options "
                   "such as a time limit can go in the sweep file, [sweep.slurm] sbatch = [\"--time=2:00:00\"], or on "
                   "sbatch's command line: sbatch --time=2:00:00 " + path.string() + ")");
}

}  // namespace

void checkSlurmScriptsUnedited(const fs::path& sweepDir) {
  checkScriptUnedited(sweepDir / kSlurmFile);  // also when it is to be removed: no points of its kind
  checkScriptUnedited(sweepDir / kGpuSlurmFile);
}

std::vector<fs::path> writeSlurmFiles(const fs::path& sweepDir, const std::string& name,
                                      const std::vector<SweepPoint>& points, const std::string& executable,
                                      bool rerunAll, const SlurmGpuOptions& gpu,
                                      const std::vector<std::string>& cpuSbatch) {
  std::vector<SweepPoint> cpuPoints, gpuPoints;
  for (const SweepPoint& p : points) (p.scene.backend.name == "cuda" ? gpuPoints : cpuPoints).push_back(p);
  // Both scripts are made (and their options checked) before either is written.
  const std::string cpuScript =
      cpuPoints.empty() ? "" : markedScript(slurmScript(sweepDir, name, cpuPoints, executable, rerunAll, cpuSbatch));
  const std::string gpuScript =
      gpuPoints.empty() ? "" : markedScript(slurmGpuScript(sweepDir, name, gpuPoints, executable, rerunAll, gpu));
  checkSlurmScriptsUnedited(sweepDir);
  fs::create_directories(sweepDir);
  std::vector<fs::path> scripts;
  auto write = [&](const std::vector<SweepPoint>& kind, const char* tasksFile, const char* scriptFile,
                   const std::string& script) {
    if (kind.empty()) {
      std::error_code ec;
      fs::remove(sweepDir / tasksFile, ec);
      fs::remove(sweepDir / scriptFile, ec);
      return;
    }
    std::string tasks;
    for (const SweepPoint& p : kind) tasks += (fs::absolute(sweepDir).lexically_normal() / p.directory).string() + "\n";
    writeFileAtomically(sweepDir / tasksFile, tasks);
    writeFileAtomically(sweepDir / scriptFile, script, 0755);
    scripts.push_back(sweepDir / scriptFile);
  };
  write(cpuPoints, kTasksFile, kSlurmFile, cpuScript);
  write(gpuPoints, kGpuTasksFile, kGpuSlurmFile, gpuScript);
  return scripts;
}

std::vector<SweepPoint> pointsFromDirectories(const std::vector<std::string>& directories) {
  std::vector<SweepPoint> points;
  std::set<std::string> seen;
  for (const std::string& given : directories) {
    fs::path dir = fs::absolute(given).lexically_normal();
    if (dir.filename().empty()) dir = dir.parent_path();  // a trailing slash
    const fs::path scene = dir / kSceneFile;
    std::error_code ec;
    if (!fs::is_regular_file(scene, ec))
      throw InputError("--run-dirs " + given + ": no " + kSceneFile +
                       " there (it takes point directories written by densus sweep)");
    if (!seen.insert(dir.string()).second) throw InputError("--run-dirs " + given + ": given twice");
    SweepPoint point;
    point.index = points.size();
    point.directory = dir.string();
    point.scene = loadScene(scene.string(), {});
    points.push_back(std::move(point));
  }
  return points;
}

// ---------------------------------------------------------------------------------------------
// Local execution.

namespace {

// Starts `argv` with OMP_NUM_THREADS set and stdout/stderr to `logPath` (appended to when
// `append`: a resumed point keeps the log of its earlier part); returns the pid.
pid_t spawnChild(const std::vector<std::string>& argv, int threads, const std::string& logPath,
                 bool append) {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "OMP_NUM_THREADS=", 16) != 0) env.emplace_back(*e);
  env.push_back("OMP_NUM_THREADS=" + std::to_string(threads));
  auto pointers = [](std::vector<std::string>& strings) {
    std::vector<char*> out;
    for (auto& s : strings) out.push_back(s.data());
    out.push_back(nullptr);
    return out;
  };
  std::vector<std::string> args = argv;
  auto argp = pointers(args);
  auto envp = pointers(env);

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, logPath.c_str(),
                                   O_WRONLY | O_CREAT | (append ? O_APPEND : O_TRUNC), 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argp[0], &actions, nullptr, argp.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error(argv[0] + ": cannot start: " + std::strerror(rc));
  return pid;
}

// The strain a jammed point jammed at (its summary.json), NaN when unreadable.
double jammedAtStrain(const fs::path& dir) {
  try {
    std::ifstream in(dir / "summary.json");
    return nlohmann::json::parse(in).at("values").at("jammed_at_strain").get<double>();
  } catch (const std::exception&) {
    return std::nan("");
  }
}

std::string describeExit(int status) {
  if (WIFEXITED(status)) return "exit code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "killed by signal " + std::to_string(WTERMSIG(status));
  return "status " + std::to_string(status);
}


// A point run in a thread of this process: what `densus run` would do, with its messages in
// the point's run.log and its exit code (0 done, 2 bad input, 3 numerical failure, 4 stopped
// with a checkpoint, 5 jammed, 1 anything else). A cuda point computes on GPU `device`.
int runPointInThread(const fs::path& dir, const Scene& scene, const PointPlan& plan,
                     const volatile std::sig_atomic_t* stop, int device) {
  const bool resume = resumes(plan);
  std::FILE* log = std::fopen((dir / kRunLog).c_str(), resume ? "a" : "w");  // resumed: keep the earlier part
  if (log == nullptr) return 1;
  int code = 1;
  try {
    omp_set_num_threads(pointThreads(scene));
    RunOptions options;
    options.outDir = dir.string();
    options.makeBackend = backendFactoryOnDevice(device);
    options.onProgress = progressLine(log, false);
    options.stopRequested = stop;
    RunOutcome outcome;
    if (resume) {
      // Where and how the sweep runs the point, not what its checkpoint was written with: a point
      // continued by hand elsewhere (`densus run --resume DIR --backend cpu --threads 2`, or
      // with --time-phases) comes back.
      options.backend = scene.backend.name;
      options.threads = scene.backend.threads;
      options.timePhases = scene.backend.time_phases ? 1 : 0;
      options.endStrain = plan.endStrain;
      outcome = resumeSimulation(options);
    } else {
      options.overwrite = plan.action == PointAction::Restart;
      options.scenePath = (dir / kSceneFile).string();
      outcome = runSimulation(loadScene(options.scenePath, {}), options);
    }
    if (outcome.status == RunStatus::Jammed) {
      std::fprintf(log, "%s\n", jammedMessage(outcome, dir.string()).c_str());
      code = kJammedExitCode;
    } else {
      std::fprintf(log, "densus: %lld steps to strain %g in %.1f s; output in %s%s\n",
                   static_cast<long long>(outcome.steps), outcome.strain, outcome.wallSeconds,
                   dir.c_str(), outcome.status == RunStatus::Interrupted ? " (stopped, checkpoint written)" : "");
      code = outcome.status == RunStatus::Completed ? 0 : kStoppedWithCheckpoint;
    }
  } catch (const InputError& e) {
    std::fprintf(log, "densus: error: %s\n", commandLineMessage(e).c_str());
    code = 2;
  } catch (const RelaxationStopped& e) {
    std::fprintf(log, "densus: %s\n", e.what());
    code = kStoppedWithCheckpoint;
  } catch (const NumericalError& e) {
    std::fprintf(log, "densus: numerical failure: %s\n%s\n", e.what(), e.detail().c_str());
    code = 3;
  } catch (const std::exception& e) {
    std::fprintf(log, "densus: error: %s\n", e.what());
    code = 1;
  }
  std::fclose(log);
  return code;
}

}  // namespace

LocalRunCounts runSweepLocally(const fs::path& sweepDir, const std::vector<SweepPoint>& points,
                               const std::string& executable, int jobs, bool force, std::ostream& log,
                               bool inProcess, const volatile std::sig_atomic_t* stopRequested,
                               const GpuPool& gpus) {
  if (jobs < 1) throw InputError("--jobs " + std::to_string(jobs) + ": must be >= 1");
  LocalRunCounts counts;
  struct Pending {
    const SweepPoint* point;
    PointPlan plan;  // Run, Restart, Resume or ShearOn
    bool onGpu;      // backend cuda: takes a GPU slot, not a job
  };
  std::vector<Pending> queue;
  for (const SweepPoint& p : points) {
    const fs::path dir = sweepDir / p.directory;
    const PointPlan plan = planPoint(dir, p.scene, force);
    switch (plan.action) {
      case PointAction::Skip:
        ++counts.skipped;
        log << "densus sweep: " << p.directory << ": already completed, skipped\n";
        continue;
      case PointAction::SkipJammed:
        counts.jammed.emplace_back(dir.string(), jammedAtStrain(dir));
        log << "densus sweep: " << p.directory << ": already jammed, skipped\n";
        continue;
      case PointAction::LeaveRunning: {
        ++counts.runningElsewhere;
        const std::string holder = runDirectoryHolder(dir.string());
        log << "densus sweep: " << p.directory << ": running in another process ("
            << (holder.empty() ? "it has just ended" : holder) << "), left alone\n";
        continue;
      }
      case PointAction::ShearOn:
        log << "densus sweep: " << p.directory << ": completed at strain " << strainText(completedAtStrain(dir))
            << ", shears on to " << strainText(plan.endStrain) << " (integrator.end_strain)\n";
        break;
      default: break;
    }
    queue.push_back({&p, plan, p.scene.backend.name == "cuda"});
  }
  const std::size_t gpuPoints = std::count_if(queue.begin(), queue.end(), [](const Pending& q) { return q.onGpu; });
  if (gpuPoints > 0 && gpus.devices < 1)
    throw InputError("backend.name = \"cuda\": no CUDA device is visible to this process (CUDA_VISIBLE_DEVICES=" +
                     std::string(std::getenv("CUDA_VISIBLE_DEVICES") ? std::getenv("CUDA_VISIBLE_DEVICES") : "unset") + ")");
  GpuSlots slots(gpuPoints > 0 ? gpus.devices : 0, std::max(1, gpus.runsPerGpu));
  const char* visibleDevices = std::getenv("CUDA_VISIBLE_DEVICES");
  if (gpuPoints > 0)
    log << "densus sweep: " << gpuPoints << " cuda point(s) on " << gpus.devices << " GPU(s), at most "
        << slots.runsPerGpu() << " at once on each (--runs-per-gpu)\n";

  using Clock = std::chrono::steady_clock;
  struct Running {
    const SweepPoint* point;
    Clock::time_point start;
    int device;  // the GPU of a cuda point, -1 for a CPU point
  };
  // Child processes by pid; threads by a negative key, their exit codes posted under `mutex`.
  std::map<long, Running> running;
  std::vector<std::thread> threads;
  std::mutex mutex;
  std::condition_variable finishedSignal;
  std::vector<std::pair<long, int>> finishedThreads;
  long nextThreadKey = -1;
  // Queue indices not started yet, in order: a point waits for a free job (CPU) or GPU slot
  // (cuda) while later points of the other kind may start.
  std::vector<std::size_t> waiting(queue.size());
  for (std::size_t k = 0; k < waiting.size(); ++k) waiting[k] = k;
  std::size_t started = 0, cpuRunning = 0;
  // Point threads are joined on every way out (also an exception of this loop), after the
  // state they use and before it goes.
  struct JoinAll {
    std::vector<std::thread>& threads;
    ~JoinAll() {
      for (auto& t : threads)
        if (t.joinable()) t.join();
    }
  } joinAll{threads};

  // A point's end: exit code 0 done, 4 stopped with a checkpoint (a stop signal), 5 jammed (the
  // flow stopped: a result, listed apart), else failed.
  auto report = [&](long key, const std::string& how, int code) {
    const auto it = running.find(key);
    const fs::path dir = sweepDir / it->second.point->directory;
    const double seconds = std::chrono::duration<double>(Clock::now() - it->second.start).count();
    char took[32];
    std::snprintf(took, sizeof took, "%.1f s", seconds);
    if (code == 0) {
      ++counts.done;
      log << "densus sweep: done " << dir.string() << " (" << took << ")\n";
    } else if (code == kJammedExitCode) {
      const double strain = jammedAtStrain(dir);
      counts.jammed.emplace_back(dir.string(), strain);
      log << "densus sweep: JAMMED " << dir.string() << " at strain " << strain << " (" << took
          << "; the flow stopped under the applied stress, see " << (dir / kRunLog).string() << ")\n";
    } else if (code == kStoppedWithCheckpoint) {
      std::error_code ec;
      if (fs::exists(dir / kCheckpointFile, ec)) {
        ++counts.stopped;
        log << "densus sweep: stopped " << dir.string() << " with a checkpoint after " << took
            << " (the same command resumes it)\n";
      } else {  // stopped in its initial relaxation, before anything of the run was written
        ++counts.stoppedBeforeFirstStep;
        log << "densus sweep: stopped " << dir.string() << " before its first step, after " << took
            << " (the same command starts it again)\n";
      }
    } else {
      ++counts.failed;
      log << "densus sweep: FAILED " << dir.string() << " (" << how << " after " << took << "; see "
          << (dir / kRunLog).string() << ")\n";
    }
    log.flush();
    if (it->second.device >= 0) slots.release(it->second.device);
    else --cpuRunning;
    running.erase(it);
  };

  bool stopPassedOn = false;
  while (!waiting.empty() || !running.empty()) {
    if (stopRequested != nullptr && *stopRequested && !waiting.empty()) {
      log << "densus sweep: stop requested: " << waiting.size() << " point(s) not started\n";
      counts.notStarted += waiting.size();
      waiting.clear();
    }
    if (stopRequested != nullptr && *stopRequested && !stopPassedOn) {
      // Child points hear of the stop only from the sweep when the signal came to it alone.
      int children = 0;
      for (const auto& [key, run] : running)
        if (key > 0 && ::kill(static_cast<pid_t>(key), static_cast<int>(*stopRequested)) == 0) ++children;
      if (children > 0) log << "densus sweep: stop passed on to " << children << " running point(s)\n";
      stopPassedOn = true;
    }
    std::vector<std::size_t> stillWaiting;
    for (const std::size_t index : waiting) {
      const Pending& job = queue[index];
      std::optional<int> device;
      if (job.onGpu ? !(device = slots.acquire()) : cpuRunning >= static_cast<std::size_t>(jobs)) {
        stillWaiting.push_back(index);
        continue;
      }
      ++started;
      if (!device) ++cpuRunning;
      const fs::path dir = sweepDir / job.point->directory;
      const bool asThread = inProcess || job.onGpu;
      try {
        long key;
        if (asThread) {
          key = nextThreadKey--;
          const int gpu = device.value_or(0);
          threads.emplace_back([&, key, dir, job, gpu] {
            const int code = runPointInThread(dir, job.point->scene, job.plan, stopRequested, gpu);
            std::lock_guard<std::mutex> lock(mutex);
            finishedThreads.emplace_back(key, code);
            finishedSignal.notify_all();
          });
        } else {
          key = spawnChild(pointCommandLine(executable, dir, job.point->scene, job.plan),
                           pointThreads(job.point->scene), (dir / kRunLog).string(), resumes(job.plan));
        }
        running[key] = {job.point, Clock::now(), device.value_or(-1)};
        log << "densus sweep: [" << started << "/" << queue.size() << "] "
            << (resumes(job.plan) ? "resuming " : job.plan.action == PointAction::Restart ? "restarting " : "running ")
            << dir.string()
            << (device ? " (in this process, " + gpuLabel(*device, visibleDevices) + ")"
                       : asThread ? std::string(" (in this process)") : std::string())
            << "\n";
      } catch (const std::exception& e) {
        ++counts.failed;
        if (device) slots.release(*device);
        else --cpuRunning;
        log << "densus sweep: FAILED " << dir.string() << ": " << e.what() << "\n";
      }
    }
    waiting.swap(stillWaiting);
    if (running.empty()) continue;
    bool any = false;
    {
      std::unique_lock<std::mutex> lock(mutex);
      std::vector<std::pair<long, int>> done;
      done.swap(finishedThreads);
      lock.unlock();
      for (const auto& [key, code] : done) {
        report(key, "exit code " + std::to_string(code), code);
        any = true;
      }
    }
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0 && running.count(pid)) {
      report(pid, describeExit(status), WIFEXITED(status) ? WEXITSTATUS(status) : -1);
      any = true;
    } else if (pid < 0 && errno != ECHILD && errno != EINTR) {
      throw std::runtime_error(std::string("waitpid: ") + std::strerror(errno));
    }
    if (!any) {
      std::unique_lock<std::mutex> lock(mutex);
      finishedSignal.wait_for(lock, std::chrono::milliseconds(50), [&] { return !finishedThreads.empty(); });
    }
  }
  return counts;
}

// ---------------------------------------------------------------------------------------------
// The command.

namespace {

// Options that do not go together, or values out of range: InputError before anything is read.
void checkSweepOptions(const SweepOptions& options) {
  if (options.runsPerGpu) runsPerGpu(options.runsPerGpu, 1, 1);
  if (options.pointsPerTask && *options.pointsPerTask < 1)
    throw InputError("--points-per-task " + std::to_string(*options.pointsPerTask) +
                     ": must be a whole number >= 1 (cuda points per task of the Slurm GPU array; default " +
                     std::to_string(kDefaultPointsPerTask) + ")");
  if (options.gres) checkGresRequest(*options.gres);
  if (!options.slurm && options.pointsPerTask)
    throw InputError("--points-per-task " + std::to_string(*options.pointsPerTask) +
                     ": only with --slurm (locally, --runs-per-gpu sets how many cuda points share a GPU)");
  if (!options.slurm && options.gres) throw InputError("--gres " + *options.gres + ": only with --slurm");
  if (!options.runDirs.empty()) {
    if (!options.sweepPath.empty())
      throw InputError("--run-dirs: takes no sweep file (" + options.sweepPath +
                       "): the point directories hold their scenes");
    if (options.slurm || options.dryRun)
      throw InputError(std::string("--run-dirs: runs the directories; ") + (options.slurm ? "--slurm" : "--dry-run") +
                       " needs a sweep file instead");
  } else if (options.sweepPath.empty()) {
    throw InputError("sweep: a sweep file is required (or --run-dirs DIR...)");
  }
}

// The GPUs the cuda points run on here: CUDA is asked only when there are such points.
GpuPool gpuPoolFor(const std::vector<SweepPoint>& points, const std::optional<int>& requested) {
  GpuPool pool;
  const bool anyCuda = std::any_of(points.begin(), points.end(),
                                   [](const SweepPoint& p) { return p.scene.backend.name == "cuda"; });
  if (!anyCuda) return pool;
  pool.devices = cudaDeviceCount();
  pool.runsPerGpu = runsPerGpu(requested, pool.devices, usableCores());
  return pool;
}

// The name a --run-dirs sweep reports: its points' sweep directory, or all of them where the
// points come from several sweeps (e.g. the paper-size points and the accuracy map in one pool).
std::string nameOfDirectories(const std::vector<SweepPoint>& points) {
  std::vector<std::string> names;
  for (const SweepPoint& p : points) {
    std::string name = fs::path(p.directory).parent_path().filename().string();
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(std::move(name));
  }
  std::string out;
  for (std::size_t k = 0; k < names.size() && k < 3; ++k) out += (k ? " + " : "") + names[k];
  if (names.size() > 3) out += " + " + std::to_string(names.size() - 3) + " more";
  return out;
}

}  // namespace

int runSweepCommand(const SweepOptions& options, std::ostream& out, std::ostream& log) {
  if (options.jobs < 1) throw InputError("--jobs " + std::to_string(options.jobs) + ": must be >= 1");
  if (options.outDir.empty()) throw InputError("--out: the output directory must not be empty");
  checkSweepOptions(options);
  // --run-dirs: the points of directories written before (a task of sweep_gpu.slurm), named
  // after their sweep directory; otherwise the sweep file's.
  const bool fromDirectories = !options.runDirs.empty();
  SweepSpec spec;
  std::vector<SweepPoint> points;
  if (fromDirectories) {
    points = pointsFromDirectories(options.runDirs);
    spec.name = nameOfDirectories(points);
  } else {
    spec = loadSweep(options.sweepPath);
    points = expandSweep(spec);
  }
  const fs::path sweepDir = fromDirectories ? fs::path() : fs::path(options.outDir) / spec.name;

  if (options.dryRun) {
    out << "sweep " << spec.name << ": " << points.size() << " state points in " << sweepDir.string() << "\n";
    std::size_t width = std::string("directory").size();
    for (const SweepPoint& p : points) width = std::max(width, p.directory.size());
    out << "index  status    " << std::string("directory").append(width - 9, ' ') << "  strain  values\n";
    // A renumbered point is shown as its run stands, where it lies until the sweep moves it.
    std::map<std::size_t, fs::path> lies;
    for (const RenumberedPoint& m : renumberedPoints(sweepDir, points)) lies[m.index] = m.from;
    for (const SweepPoint& p : points) {
      const auto moved = lies.find(p.index);
      const fs::path dir = moved != lies.end() ? moved->second : sweepDir / p.directory;
      const PointStatus status = pointStatus(dir);
      // shear-on: completed short of the scene's end strain (raised since); the run goes on.
      const bool short_ = planPoint(dir, p.scene, false).action == PointAction::ShearOn;
      char row[64], strain[32];
      std::snprintf(row, sizeof row, "%5zu  %-8s  ", p.index, short_ ? "shear-on" : toString(status));
      std::snprintf(strain, sizeof strain, "  %-6s  ", pointStrain(dir, status).c_str());
      out << row << std::string(p.directory).append(width - p.directory.size(), ' ') << strain
          << labelsOf(spec, p.values)
          << (moved != lies.end() ? "  (its run is in " + moved->second.filename().string() + ", moved when the sweep runs)"
                                  : std::string())
          << "\n";
    }
    return 0;
  }

  // Points run here need their backend here (a Slurm array runs on other nodes): say so once,
  // before anything is written, rather than failing every point.
  if (!options.slurm) {
    std::set<std::string> backends;
    for (const SweepPoint& p : points) backends.insert(p.scene.backend.name);
    for (const std::string& name : backends) {
      try {
        checkBackendAvailable(name);
      } catch (const InputError& e) {
        throw InputError(std::string(e.what()) + " (points of this sweep run on it; --slurm writes a job "
                         "array for nodes that have it)");
      }
    }
  }
  if (!options.slurm) checkConcurrentPointsFitInMemory(points, options.jobs, processMemoryLimit());
  const GpuPool gpus = options.slurm ? GpuPool{} : gpuPoolFor(points, options.runsPerGpu);
  if (options.slurm) checkSlurmScriptsUnedited(sweepDir);  // before the points' files are written
  if (!fromDirectories) {
    // New values renumber the points after them: their runs move to the new names rather than
    // run again (checked before anything moves; then the scenes as usual).
    const std::vector<RenumberedPoint> moves = renumberedPoints(sweepDir, points);
    std::vector<SweepPoint> asTheyAre = points;  // checked where they are, before they move
    for (const RenumberedPoint& m : moves) asTheyAre[m.index].directory = m.from.filename().string();
    checkExistingPoints(sweepDir, asTheyAre, options.force);
    renamePoints(moves, log);
    writeSweepFiles(sweepDir, spec, points);
  }
  if (options.slurm) {
    SlurmGpuOptions gpu;
    if (options.gres) gpu.gres = *options.gres;
    if (options.pointsPerTask) gpu.pointsPerTask = *options.pointsPerTask;
    gpu.runsPerGpu = options.runsPerGpu;
    gpu.sbatch = spec.sbatchGpu;
    const std::vector<fs::path> scripts = writeSlurmFiles(sweepDir, spec.name, points, options.executable,
                                                          options.force, gpu, spec.sbatchCpu);
    log << "densus sweep: " << points.size() << " state points in " << sweepDir.string() << "; submit with: ";
    for (std::size_t k = 0; k < scripts.size(); ++k) log << (k ? " and " : "") << "sbatch " << scripts[k].string();
    log << "\n";
    return 0;
  }
  const LocalRunCounts c = runSweepLocally(sweepDir, points, options.executable, options.jobs, options.force, log,
                                           options.inProcess, options.stopRequested, gpus);
  log << "densus sweep " << spec.name << ": " << points.size() << " points: " << c.done << " done, "
      << c.skipped << " skipped (already completed), " << c.failed << " failed";
  if (!c.jammed.empty()) log << ", " << c.jammed.size() << " jammed";
  if (c.stopped + c.stoppedBeforeFirstStep + c.notStarted > 0) {
    log << ", " << c.stopped << " stopped with a checkpoint, ";
    if (c.stoppedBeforeFirstStep > 0) log << c.stoppedBeforeFirstStep << " stopped before their first step, ";
    log << c.notStarted << " not started (the same command goes on)";
  }
  if (c.runningElsewhere > 0)
    log << ", " << c.runningElsewhere << " running in another process (left alone; the same command "
           "takes them up once it has ended)";
  log << "\n";
  for (const auto& [dir, strain] : c.jammed)
    log << "densus sweep: jammed: " << dir << " (at strain " << strain << ")\n";
  if (c.failed > 0) return 1;
  return c.stopped + c.stoppedBeforeFirstStep + c.notStarted + c.runningElsewhere > 0 ? kStoppedWithCheckpoint : 0;
}

}  // namespace densus
