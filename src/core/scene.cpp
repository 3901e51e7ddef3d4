// Scene loading (PHYSICS.md §11.1): TOML text -> overrides -> typed, range-checked Scene, and
// back.
//
// Every field is described once, in `fieldsOf` (table, key, where it lives in the Scene, allowed
// values). Parsing, the unknown-key check and `sceneToToml` are all driven by that one list, so a
// new field needs one line there (plus docs/scenes.md).
#include "scene.hpp"

#include "accuracy_presets.hpp"
#include "host_threads.hpp"
#include "initial_state.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <system_error>
#include <type_traits>
#include <utility>
#include <variant>

namespace densus {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------------------------
// Text formatting shared by error messages and sceneToToml.

// Shortest text that reads back as exactly `v`; integral values without an exponent, so that
// messages say "100000000" rather than "1e+08". Locale-independent (std::to_chars).
std::string formatNumber(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];
  const bool integral = v == std::floor(v) && std::fabs(v) < 1e15;
  const auto res = integral ? std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed, 0)
                            : std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, res.ptr);
  // to_chars writes "5e-04" and "1e+20"; "5e-4" and "1e20" read better and mean the same.
  if (const auto e = s.find('e'); e != std::string::npos) {
    std::size_t digits = e + 1;
    if (s[digits] == '+') s.erase(digits, 1);
    else if (s[digits] == '-') ++digits;
    while (digits + 1 < s.size() && s[digits] == '0') s.erase(digits, 1);
  }
  return s;
}

// A TOML float literal: "5000" would re-parse as an integer, so make sure it has '.' or 'e'.
std::string formatTomlFloat(double v) {
  std::string s = formatNumber(v);
  if (std::isfinite(v) && s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

// A TOML basic string (double quotes, escapes).
std::string quote(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\b': out += "\\b"; break;
      case '\t': out += "\\t"; break;
      case '\n': out += "\\n"; break;
      case '\f': out += "\\f"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          char esc[8];
          std::snprintf(esc, sizeof esc, "\\u%04x", static_cast<unsigned>(c));
          out += esc;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

// A node as the user would have written it, for error messages.
std::string describeNode(const toml::node& node) {
  if (const auto* s = node.as_string()) return quote(s->get());
  if (const auto* i = node.as_integer()) return std::to_string(i->get());
  if (const auto* f = node.as_floating_point()) return formatNumber(f->get());
  if (const auto* b = node.as_boolean()) return b->get() ? "true" : "false";
  if (node.is_table()) return "(a table)";
  if (const auto* a = node.as_array()) {
    std::string out;
    for (const auto& item : *a) out += (out.empty() ? "" : ", ") + describeNode(item);
    return "[" + out + "]";
  }
  std::ostringstream os;  // dates and times: toml++ prints them as TOML
  node.visit([&os](const auto& concrete) { os << concrete; });
  return os.str();
}

// ---------------------------------------------------------------------------------------------
// Field descriptions.

// An interval with optional open ends; infinite ends mean "unbounded".
struct Range {
  double lo = -kInf, hi = kInf;
  bool loOpen = false, hiOpen = false;

  bool contains(double v) const {
    const bool aboveLo = loOpen ? v > lo : v >= lo;
    const bool belowHi = hiOpen ? v < hi : v <= hi;
    return aboveLo && belowHi;
  }
  std::string describe() const {
    if (hi == kInf) return std::string(loOpen ? "> " : ">= ") + formatNumber(lo);
    if (lo == -kInf) return std::string(hiOpen ? "< " : "<= ") + formatNumber(hi);
    return std::string(loOpen ? "in (" : "in [") + formatNumber(lo) + ", " + formatNumber(hi) +
           (hiOpen ? ")" : "]");
  }
};

Range openRange(double lo, double hi) { return {lo, hi, true, true}; }
Range closedRange(double lo, double hi) { return {lo, hi, false, false}; }
Range openClosed(double lo, double hi) { return {lo, hi, true, false}; }
Range greaterThan(double lo) { return {lo, kInf, true, false}; }
Range atLeast(double lo) { return {lo, kInf, false, false}; }
// Integer fields with no stated upper limit still have to fit in an int.
Range intAtLeast(double lo) { return closedRange(lo, INT_MAX); }

using Target = std::variant<bool*, int*, std::uint64_t*, double*, std::string*>;

struct Field {
  const char* table;
  const char* key;
  Target target;
  Range range;                       // numbers only
  std::vector<std::string> choices;  // strings only; empty: any string
  const char* negativeMeans;         // numbers: if set, any value < 0 is a sentinel meaning this

  std::string name() const { return std::string(table) + "." + key; }
  bool isString() const { return std::holds_alternative<std::string*>(target); }
};

Field flag(const char* t, const char* k, bool& v) { return {t, k, &v, {}, {}, nullptr}; }
Field integer(const char* t, const char* k, int& v, Range r) { return {t, k, &v, r, {}, nullptr}; }
Field unsignedInt(const char* t, const char* k, std::uint64_t& v) {
  return {t, k, &v, atLeast(0), {}, nullptr};
}
Field real(const char* t, const char* k, double& v, Range r, const char* negativeMeans = nullptr) {
  return {t, k, &v, r, {}, negativeMeans};
}
Field text(const char* t, const char* k, std::string& v, std::vector<std::string> choices = {}) {
  return {t, k, &v, {}, std::move(choices), nullptr};
}

// Every scene field, in the order of the struct (and of sceneToToml's output).
std::vector<Field> fieldsOf(Scene& s) {
  auto& p = s.particles;
  auto& l = s.lubrication;
  auto& c = s.contact;
  auto& r = s.repulsion;
  auto& i = s.integrator;
  auto& v = s.solver;
  auto& o = s.output;
  return {
      integer("particles", "count", p.count, closedRange(2, 100000000)),
      real("particles", "phi", p.phi, openRange(0, 0.74)),
      unsignedInt("particles", "seed", p.seed),
      text("particles", "shape", p.shape, {"sphere", "dimer"}),
      text("particles", "configuration", p.configuration),
      real("particles", "large_radius", p.large_radius, closedRange(1, 10)),
      real("particles", "aspect_ratio", p.aspect_ratio, openClosed(1, 2)),

      flag("lubrication", "enabled", l.enabled),
      real("lubrication", "roughness", l.roughness, openRange(0, 1)),
      real("lubrication", "range", l.range, openClosed(0, 2)),

      flag("contact", "enabled", c.enabled),
      real("contact", "friction", c.friction, closedRange(0, 10)),
      real("contact", "kn", c.kn, greaterThan(0)),
      real("contact", "kt", c.kt, atLeast(0)),
      real("contact", "normal_relaxation_time", c.normal_relaxation_time, greaterThan(0),
           "off (normal dashpot from lubrication at h = 0)"),

      flag("repulsion", "enabled", r.enabled),
      real("repulsion", "length", r.length, openClosed(0, 1)),
      real("repulsion", "cutoff", r.cutoff, closedRange(0, 2), "7 * repulsion.length"),

      flag("critical_load", "enabled", s.critical_load.enabled),
      real("critical_load", "load", s.critical_load.load, greaterThan(0)),

      flag("rolling", "enabled", s.rolling.enabled),
      real("rolling", "friction", s.rolling.friction, closedRange(0, 10)),
      real("rolling", "kr", s.rolling.kr, atLeast(0)),

      flag("cohesion", "enabled", s.cohesion.enabled),
      real("cohesion", "amplitude", s.cohesion.amplitude, atLeast(0)),
      real("cohesion", "range", s.cohesion.range, closedRange(0, 2)),

      text("dimer", "bond", s.dimer.bond, {"spring", "rigid"}),
      real("dimer", "stiffness", s.dimer.stiffness, greaterThan(0)),
      real("dimer", "relaxation_time", s.dimer.relaxation_time, atLeast(0)),

      text("control", "mode", s.control.mode, {"stress", "rate"}),
      real("control", "value", s.control.value, Range{}),  // sign depends on mode: checkControl

      text("accuracy", "preset", s.accuracy.preset, accuracyPresetChoices()),

      real("integrator", "epsilon", i.epsilon, openClosed(0, 0.1)),
      real("integrator", "end_strain", i.end_strain, greaterThan(0)),
      real("integrator", "max_dt", i.max_dt, atLeast(0)),

      real("solver", "tolerance", v.tolerance, openRange(0, 1)),
      integer("solver", "max_iterations", v.max_iterations, intAtLeast(1)),
      text("solver", "preconditioner", v.preconditioner, {"block_jacobi", "jacobi"}),
      text("solver", "resistance", v.resistance, {"stored", "recompute"}),
      text("solver", "precision", v.precision, {"double", "mixed"}),
      flag("solver", "warm_start", v.warm_start),

      real("output", "interval", o.interval, atLeast(kSmallestInterval)),
      real("output", "particles_interval", o.particles_interval, atLeast(0)),   // and checkOutput
      real("output", "log_interval", o.log_interval, atLeast(kSmallestInterval)),
      real("output", "checkpoint_interval", o.checkpoint_interval, atLeast(0)),  // and checkOutput

      text("backend", "name", s.backend.name, {"cpu", "cuda"}),
      integer("backend", "threads", s.backend.threads, closedRange(0, kMaxThreads)),
      flag("backend", "time_phases", s.backend.time_phases),

      real("neighbours", "skin", s.neighbours.skin, openClosed(0, 2)),

      real("relaxation", "max_overlap", s.relaxation.max_overlap, openClosed(0, 0.5)),
      integer("relaxation", "max_iterations", s.relaxation.max_iterations, intAtLeast(1)),

      flag("oscillation", "enabled", s.oscillation.enabled),
      real("oscillation", "amplitude", s.oscillation.amplitude, greaterThan(0)),
      real("oscillation", "angular_frequency", s.oscillation.angular_frequency, greaterThan(0)),
      integer("oscillation", "cycles", s.oscillation.cycles, closedRange(1, 1000000)),
      integer("oscillation", "samples_per_cycle", s.oscillation.samples_per_cycle, closedRange(4, 100000)),

      flag("compat", "stresslet_rotation_uses_YM", s.compat.stresslet_rotation_uses_YM),
      flag("compat", "dashpot_torque_from_force", s.compat.dashpot_torque_from_force),
      flag("compat", "lees_edwards_predictor_rate", s.compat.lees_edwards_predictor_rate),
      flag("compat", "dimer_stress_double_count", s.compat.dimer_stress_double_count),

      flag("jamming", "enabled", s.jamming.enabled),
      real("jamming", "rate_floor", s.jamming.rate_floor, openRange(0, 1)),
      real("jamming", "window", s.jamming.window, greaterThan(0)),
  };
}

// Table names in order of first appearance.
std::vector<std::string> tableNames(const std::vector<Field>& fields) {
  std::vector<std::string> names;
  for (const auto& f : fields)
    if (names.empty() || names.back() != f.table) names.push_back(f.table);
  return names;
}

std::string join(const std::vector<std::string>& items, const char* sep = ", ") {
  std::string out;
  for (const auto& item : items) out += (out.empty() ? "" : sep) + item;
  return out;
}

const Field* findField(const std::vector<Field>& fields, const std::string& table,
                       const std::string& key) {
  for (const auto& f : fields)
    if (table == f.table && key == f.key) return &f;
  return nullptr;
}

bool isTable(const std::vector<Field>& fields, const std::string& name) {
  const auto names = tableNames(fields);
  return std::find(names.begin(), names.end(), name) != names.end();
}

// ---------------------------------------------------------------------------------------------
// Errors. `origin` is the scene's source name, or "<overrideOrigin> key=value" for an override.

[[noreturn]] void fail(const std::string& origin, const std::string& what) {
  throw InputError(origin + ": " + what);
}

[[noreturn]] void failValue(const std::string& origin, const Field& f, const std::string& value,
                            const std::string& problem) {
  fail(origin, f.name() + " = " + value + ": " + problem);
}

[[noreturn]] void failUnknownTable(const std::string& origin, const std::string& name,
                                   const std::vector<Field>& fields) {
  fail(origin, "unknown table [" + name + "] (allowed tables: " + join(tableNames(fields)) + ")");
}

[[noreturn]] void failUnknownKey(const std::string& origin, const std::string& table,
                                 const std::string& key, const std::vector<Field>& fields) {
  std::vector<std::string> allowed;
  for (const auto& f : fields)
    if (table == f.table) allowed.push_back(f.key);
  fail(origin, "unknown key '" + table + "." + key + "' (allowed in [" + table +
                   "]: " + join(allowed) + ")");
}

// ---------------------------------------------------------------------------------------------
// Parsing.

toml::table parseToml(const std::string& text, const std::string& sourceName) {
  try {
    return toml::parse(text, sourceName);
  } catch (const toml::parse_error& e) {
    const auto& at = e.source().begin;
    fail(sourceName, "TOML syntax error at line " + std::to_string(at.line) + ", column " +
                         std::to_string(at.column) + ": " + std::string(e.description()));
  }
}

// Rejects anything in the document that is not a known table holding known keys.
void checkStructure(const toml::table& doc, const std::vector<Field>& fields,
                    const std::string& origin) {
  for (const auto& [name, node] : doc) {
    const std::string table(name.str());
    if (!isTable(fields, table)) {
      if (node.is_table()) failUnknownTable(origin, table, fields);
      fail(origin, "unknown key '" + table + "' (keys belong in tables: " +
                       join(tableNames(fields)) + ")");
    }
    const auto* entries = node.as_table();
    if (!entries)
      fail(origin, table + " = " + describeNode(node) + ": expected a table [" + table + "]");
    for (const auto& [key, value] : *entries)
      if (!findField(fields, table, std::string(key.str())))
        failUnknownKey(origin, table, std::string(key.str()), fields);
  }
}

std::string trim(const std::string& s) {
  const auto first = s.find_first_not_of(" \t");
  if (first == std::string::npos) return "";
  return s.substr(first, s.find_last_not_of(" \t") - first + 1);
}

// The override value as a TOML value, or nullopt if it is not one (then it is a bare string).
std::optional<toml::table> parseOverrideValue(const std::string& value) {
  try {
    auto doc = toml::parse("v = " + value);
    if (doc.size() == 1 && doc.contains("v")) return doc;
  } catch (const toml::parse_error&) {
  }
  return std::nullopt;
}

// Applies one `table.key=value` override to the document; records where the value came from.
void applyOverride(toml::table& doc, const std::string& override, const std::string& overrideOrigin,
                   const std::vector<Field>& fields, std::map<std::string, std::string>& origins) {
  const std::string origin = overrideOrigin + " " + override;
  const auto eq = override.find('=');
  const std::string name = trim(override.substr(0, eq));
  if (eq == std::string::npos || name.empty())
    fail(origin, "expected table.key=value (e.g. particles.count=500)");

  const auto dot = name.find('.');
  const std::string table = name.substr(0, dot);
  if (dot == std::string::npos)
    fail(origin, "unknown key '" + name + "' (expected table.key; tables: " +
                     join(tableNames(fields)) + ")");
  if (!isTable(fields, table)) failUnknownTable(origin, table, fields);
  const std::string key = name.substr(dot + 1);
  const Field* field = findField(fields, table, key);
  if (!field) failUnknownKey(origin, table, key, fields);

  // A value that is not TOML is a bare string; so is any non-string for a string field (a path
  // such as 2024-01-01 would otherwise parse as a date).
  const std::string value = trim(override.substr(eq + 1));
  auto parsed = parseOverrideValue(value);
  auto* entries = doc[table].as_table();
  if (!entries) entries = doc.insert_or_assign(table, toml::table{}).first->second.as_table();
  if (parsed && !(field->isString() && !parsed->get("v")->is_string()))
    entries->insert_or_assign(key, std::move(*parsed->get("v")));
  else
    entries->insert_or_assign(key, value);
  origins[field->name()] = origin;
}

// Reads one value into its Scene member, checking type and range.
class FieldReader {
 public:
  FieldReader(const Field& f, const toml::node& node, std::string origin)
      : f_(f), node_(node), origin_(std::move(origin)) {}

  void operator()(bool* out) const {
    const auto* b = node_.as_boolean();
    if (!b) problem("expected a boolean (true or false)");
    *out = b->get();
  }
  void operator()(int* out) const { *out = static_cast<int>(readInteger()); }
  void operator()(std::uint64_t* out) const { *out = static_cast<std::uint64_t>(readInteger()); }
  void operator()(double* out) const {
    double v = 0;
    if (const auto* d = node_.as_floating_point()) v = d->get();
    else if (const auto* i = node_.as_integer()) v = static_cast<double>(i->get());
    else problem("expected a number");
    if (!std::isfinite(v)) problem("must be a finite number");
    checkRange(v);
    *out = v;
  }
  void operator()(std::string* out) const {
    const auto* s = node_.as_string();
    if (!s) problem("expected a string");
    const auto& choices = f_.choices;
    if (!choices.empty() && std::find(choices.begin(), choices.end(), s->get()) == choices.end()) {
      std::vector<std::string> quoted;
      for (const auto& c : choices) quoted.push_back(quote(c));
      problem("must be one of " + join(quoted));
    }
    *out = s->get();
  }

 private:
  [[noreturn]] void problem(const std::string& what) const {
    failValue(origin_, f_, describeNode(node_), what);
  }
  std::int64_t readInteger() const {
    const auto* i = node_.as_integer();
    if (!i) problem("expected an integer");
    checkRange(static_cast<double>(i->get()));
    return i->get();
  }
  void checkRange(double v) const {
    if (f_.negativeMeans && v < 0) return;
    if (f_.range.contains(v)) return;
    std::string allowed = "must be " + f_.range.describe();
    if (f_.negativeMeans) allowed += ", or < 0 for " + std::string(f_.negativeMeans);
    problem(allowed);
  }

  const Field& f_;
  const toml::node& node_;
  std::string origin_;
};

// Checks that involve more than one field.
void checkControl(const Scene& s, const std::vector<Field>& fields, const std::string& origin) {
  if (s.oscillation.enabled) return;  // the oscillation sets the control at every step
  // The sign is the direction of shear in both modes (docs/physics/shear_reversal.md).
  if (s.control.mode == "stress" && s.control.value == 0)
    failValue(origin, *findField(fields, "control", "value"), "0",
              "must be nonzero in stress mode (it is tau/sigma_r, and the springs scale with it); "
              "a negative stress shears backwards");
  // A run's clock is the strain traversed: at rate 0 it never advances.
  if (s.control.mode == "rate" && s.control.value == 0 && s.stages.empty())
    failValue(origin, *findField(fields, "control", "value"), "0",
              "must be nonzero in rate mode (the run ends after integrator.end_strain strain units; "
              "at rate 0 it would never end); negative rates shear backwards");
}

// Jamming is a stress-control outcome: at an imposed rate the strain advances by construction.
void checkJamming(const Scene& s, const toml::table& doc, const std::vector<Field>& fields,
                  const std::function<std::string(const std::string&)>& originOf) {
  if (s.control.mode == "stress") return;
  const auto* table = doc.get_as<toml::table>("jamming");
  if (!table || table->empty()) return;
  const std::string key(table->begin()->first.str());
  failValue(originOf("jamming." + key), *findField(fields, "jamming", key), describeNode(table->begin()->second),
            "[jamming] applies to stress control only (control.mode = \"" + s.control.mode +
                "\" imposes the shear rate, so the flow cannot stop); remove the [jamming] table");
}

// The contact laws that need contacts (and critical-load friction, friction) to act on.
void checkContactLaws(const Scene& s, const std::vector<Field>& fields,
                      const std::function<std::string(const std::string&)>& originOf) {
  const auto needs = [&](const char* table, const std::string& what) {
    failValue(originOf(std::string(table) + ".enabled"), *findField(fields, table, "enabled"), "true",
              what);
  };
  if (s.critical_load.enabled && !s.contact.enabled)
    needs("critical_load", "needs contact.enabled = true (the critical load switches contact friction on)");
  if (s.critical_load.enabled && !(s.contact.friction > 0))
    needs("critical_load", "needs contact.friction > 0 (the friction the critical load switches on; "
                           "contact.friction = " + formatNumber(s.contact.friction) + ")");
  if (s.rolling.enabled && !s.contact.enabled)
    needs("rolling", "needs contact.enabled = true (rolling springs act at contacts)");
}

// An oscillation sets the control's time dependence and the run's length itself.
void checkOscillation(const Scene& s, const std::vector<Field>& fields, const std::string& origin) {
  if (s.oscillation.enabled && !s.stages.empty())
    failValue(origin, *findField(fields, "oscillation", "enabled"), "true",
              "cannot be combined with [[stages]] (allowed: oscillation.enabled = false with stages, "
              "or no [[stages]] with the oscillation)");
}

// Intervals of 0 mean "never" where allowed; a positive one below kSmallestInterval would make
// the output schedule a loop of ~1/interval steps per record.
void checkOutput(const Scene& s, const std::vector<Field>& fields,
                 const std::function<std::string(const std::string&)>& originOf) {
  const Scene::Output& o = s.output;
  for (const auto& [key, value] : {std::pair<const char*, double>{"particles_interval", o.particles_interval},
                                   {"checkpoint_interval", o.checkpoint_interval}})
    if (value > 0 && value < kSmallestInterval)
      failValue(originOf(std::string("output.") + key), *findField(fields, "output", key), formatNumber(value),
                "must be 0 (" + std::string(key[0] == 'p' ? "first and last frame only" : "no checkpoints") +
                    ") or >= " + formatNumber(kSmallestInterval));
  // Frames are written with records, so a shorter frame interval could not be honoured.
  if (o.particles_interval > 0 && o.particles_interval < o.interval)
    failValue(originOf("output.particles_interval"), *findField(fields, "output", "particles_interval"),
              formatNumber(o.particles_interval),
              "must be 0 or >= output.interval = " + formatNumber(o.interval) +
                  " (frames are written at records; lower output.interval for more frames)");
}

// [[stages]]: an array of tables {value, end_strain}, end strains increasing.
std::vector<Scene::Stage> takeStages(toml::table& doc, const std::string& origin) {
  std::vector<Scene::Stage> stages;
  const toml::node* node = doc.get("stages");
  if (!node) return stages;
  const auto* array = node->as_array();
  if (!array || !array->is_array_of_tables())
    fail(origin, "stages = " + describeNode(*node) +
                     ": expected an array of tables [[stages]] with value and end_strain");
  double previous = 0;
  for (std::size_t k = 0; k < array->size(); ++k) {
    const auto& table = *array->get(k)->as_table();
    const std::string where = "stages[" + std::to_string(k) + "]";
    Scene::Stage stage;
    for (const auto& [key, value] : table) {
      const std::string name(key.str());
      double* target = name == "value" ? &stage.value : name == "end_strain" ? &stage.end_strain : nullptr;
      if (!target) fail(origin, "unknown key '" + where + "." + name + "' (allowed: value, end_strain)");
      const auto number = value.value<double>();
      if (!number || !std::isfinite(*number))
        fail(origin, where + "." + name + " = " + describeNode(value) + ": expected a finite number");
      *target = *number;
    }
    if (!table.contains("value") || !table.contains("end_strain"))
      fail(origin, where + ": needs both value and end_strain");
    if (!(stage.end_strain > previous))
      fail(origin, where + ".end_strain = " + formatNumber(stage.end_strain) +
                       ": must be > " + formatNumber(previous) + " (stages end at increasing strains)");
    previous = stage.end_strain;
    stages.push_back(stage);
  }
  doc.erase("stages");
  return stages;
}

struct Parsed {
  Scene scene;
  bool configurationFromOverride = false;
};

Parsed parse(const std::string& text, const std::vector<std::string>& overrides,
             const std::string& sourceName, const std::string& overrideOrigin) {
  Parsed out;
  const auto fields = fieldsOf(out.scene);
  toml::table doc = parseToml(text, sourceName);
  out.scene.stages = takeStages(doc, sourceName);
  checkStructure(doc, fields, sourceName);

  std::map<std::string, std::string> origins;  // "table.key" -> override that set it
  for (const auto& o : overrides) applyOverride(doc, o, overrideOrigin, fields, origins);
  auto originOf = [&](const std::string& name) {
    const auto it = origins.find(name);
    return it == origins.end() ? sourceName : it->second;
  };

  auto read = [&](const Field& f) {
    if (const toml::node* node = doc[f.table][f.key].node())
      std::visit(FieldReader(f, *node, originOf(f.name())), f.target);
  };
  // An accuracy preset fills knobs at the level it is given at, and a field given explicitly at
  // the same level or above wins: a preset in the file yields to the file's fields and to every
  // override; a preset given as an override replaces the file's values of its knobs and yields
  // to the other overrides only.
  const Field& preset = *findField(fields, "accuracy", "preset");
  read(preset);
  read(*findField(fields, "particles", "shape"));  // a preset's values are per shape
  const bool presetFromOverride = origins.count(preset.name()) > 0;
  if (!presetFromOverride) applyAccuracyPreset(out.scene.accuracy.preset, out.scene);
  for (const auto& f : fields) read(f);
  if (presetFromOverride) {
    applyAccuracyPreset(out.scene.accuracy.preset, out.scene);
    for (const auto& f : fields)
      if (origins.count(f.name())) read(f);
  }
  checkControl(out.scene, fields, originOf("control.value"));
  checkJamming(out.scene, doc, fields, originOf);
  checkOscillation(out.scene, fields, originOf("oscillation.enabled"));
  checkOutput(out.scene, fields, originOf);
  checkContactLaws(out.scene, fields, originOf);
  // Mixed precision is the precision of the stored pair blocks. Which backend can run it is the
  // backend registry's check (checkSceneRunnable), as for rigid dimers.
  if (out.scene.solver.precision == "mixed" && out.scene.solver.resistance != "stored")
    fail(originOf("solver.precision"), "solver.precision = \"mixed\": only with solver.resistance = "
                                       "\"stored\" (allowed otherwise: \"double\")");
  for (std::size_t k = 0; k < out.scene.stages.size(); ++k)
  {
    if (out.scene.control.mode == "stress" && out.scene.stages[k].value == 0)
      fail(sourceName, "stages[" + std::to_string(k) + "].value = 0: must be nonzero in stress mode "
                       "(tau/sigma_r; the sign is the direction of shear, the springs scale with |value|)");
    if (out.scene.control.mode == "rate" && out.scene.stages[k].value == 0)
      fail(sourceName, "stages[" + std::to_string(k) + "].value = 0: must be nonzero in rate mode "
                       "(a stage ends after a strain traversed; at rate 0 it would never end)");
  }
  out.configurationFromOverride = origins.count("particles.configuration") > 0;
  // A generated configuration's box follows from count and phi: too small a box is bad input
  // here, where `densus check` and sweeps see it (a configuration file's: when it is read).
  if (out.scene.particles.configuration.empty()) checkGeneratedBox(out.scene, originOf("particles.count"));
  return out;
}

std::string readFile(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec && ec != std::errc::no_such_file_or_directory)
    throw InputError(path + ": cannot use the scene file (" + ec.message() + ")");
  if (!std::filesystem::exists(status)) throw InputError(path + ": scene file not found");
  if (std::filesystem::is_directory(status))
    throw InputError(path + ": is a directory, expected a scene file (.toml)");
  if (!std::filesystem::is_regular_file(status))
    throw InputError(path + ": not a regular file (a device, FIFO or socket); expected a scene file (.toml)");
  const auto size = std::filesystem::file_size(path, ec);
  if (!ec && size > kLargestSceneFile)
    throw InputError(path + ": " + std::to_string(size) + " bytes; a scene file has at most " +
                     std::to_string(kLargestSceneFile) + " (is this the scene?)");
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in || in.bad()) throw InputError(path + ": cannot read scene file");
  return text.str();
}

}  // namespace

std::string quotedExcerpt(const std::string& text, std::size_t maxLength) {
  std::string out;
  for (std::size_t k = 0; k < text.size() && k < maxLength; ++k) {
    const unsigned char c = static_cast<unsigned char>(text[k]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    }
  }
  if (text.size() > maxLength) out += "...";
  return out;
}

Scene parseScene(const std::string& tomlText, const std::vector<std::string>& overrides,
                 const std::string& sourceName, const std::string& overrideOrigin) {
  return parse(tomlText, overrides, sourceName, overrideOrigin).scene;
}

Scene loadScene(const std::string& path, const std::vector<std::string>& overrides,
                const std::string& overrideOrigin) {
  Parsed parsed = parse(readFile(path), overrides, path, overrideOrigin);
  // A relative configuration in the file is relative to the file; one given as an override was
  // typed at the shell, so it stays relative to the working directory.
  auto& conf = parsed.scene.particles.configuration;
  const bool relative = !conf.empty() && std::filesystem::path(conf).is_relative();
  if (relative && !parsed.configurationFromOverride)
    conf = (std::filesystem::path(path).parent_path() / conf).string();
  return parsed.scene;
}

std::string sceneToToml(const Scene& scene) {
  Scene copy = scene;  // fieldsOf needs mutable members; a copy keeps `scene` const
  std::string out = "# densus scene, every field resolved (docs/scenes.md)\n";
  std::string table;
  for (const auto& f : fieldsOf(copy)) {
    if (std::string(f.table) == "jamming" && scene.control.mode != "stress") continue;  // refused there
    if (table != f.table) {
      table = f.table;
      out += "\n[" + table + "]\n";
    }
    out += std::string(f.key) + " = ";
    std::visit(
        [&out](auto* v) {
          using T = std::remove_pointer_t<decltype(v)>;
          if constexpr (std::is_same_v<T, bool>) out += *v ? "true" : "false";
          else if constexpr (std::is_same_v<T, double>) out += formatTomlFloat(*v);
          else if constexpr (std::is_same_v<T, std::string>) out += quote(*v);
          else out += std::to_string(*v);
        },
        f.target);
    out += "\n";
  }
  for (const Scene::Stage& stage : scene.stages)
    out += "\n[[stages]]\nvalue = " + formatTomlFloat(stage.value) +
           "\nend_strain = " + formatTomlFloat(stage.end_strain) + "\n";
  return out;
}

}  // namespace densus
