#include "checkpoint.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <type_traits>

#include "../scene.hpp"  // InputError
#include "configuration_io.hpp"  // writeFileAtomically
#include "content_hash.hpp"

namespace densus {
namespace {

// Layout (docs/output.md): magic, version, payload length, payload, a 64-bit hash of the payload:
// FNV-1a 64 from version 2 on; version 1 used the FNV-1a steps with the offset basis missing its
// last digit (1469598103934665603), which version-1 files are still checked with.
// Numbers are raw little-endian IEEE 754 / two's complement, as the host (x86-64, aarch64) has
// them; the reader checks a byte-order marker.
constexpr char kMagic[8] = {'D', 'E', 'N', 'S', 'U', 'S', 'C', 'K'};
constexpr std::uint32_t kVersion = 4;  // 2: FNV-1a proper, strain traversed at the end;
                                       // 3: jamming marks, the directed strain, the reversal
                                       // strain, the oscillation (then optional rolling stretches);
                                       // 4: the wall time per backend, after the output time
constexpr std::uint32_t kOldestVersion = 1;
constexpr std::uint64_t kVersion1OffsetBasis = 1469598103934665603ull;
constexpr std::uint32_t kByteOrder = 0x01020304;

class Writer {
 public:
  template <class T>
  void put(T value) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void putString(const std::string& s) {
    put<std::uint64_t>(s.size());
    out_ += s;
  }
  void putDoubles(const double* v, std::size_t count) {
    out_.append(reinterpret_cast<const char*>(v), count * sizeof(double));
  }
  void putVec3(const Vec3& v) { put(v.x); put(v.y); put(v.z); }
  std::string& text() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(const std::string& path, const char* data, std::size_t size)
      : path_(path), data_(data), size_(size) {}
  void section(const char* name) { section_ = name; }

  template <class T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    need(sizeof(T));
    T value;
    std::memcpy(&value, data_ + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }
  double getFinite() {
    const double v = get<double>();
    if (!std::isfinite(v)) bad("a non-finite number");
    return v;
  }
  Vec3 getVec3() {
    Vec3 v;
    v.x = getFinite();
    v.y = getFinite();
    v.z = getFinite();
    return v;
  }
  std::string getString() {
    const auto n = get<std::uint64_t>();
    need(n);
    std::string s(data_ + at_, n);
    at_ += n;
    return s;
  }
  std::uint64_t getCount(std::uint64_t limit) {
    const auto n = get<std::uint64_t>();
    if (n > limit) bad("a count of " + std::to_string(n) + " (at most " + std::to_string(limit) + ")");
    return n;
  }
  bool done() const { return at_ == size_; }
  [[noreturn]] void bad(const std::string& what) const {
    throw InputError(path_ + ": corrupted checkpoint: " + what + " in section '" + section_ + "'");
  }

 private:
  void need(std::uint64_t bytes) const {
    if (bytes > size_ - at_) bad("the data end early");
  }
  std::string path_;
  const char* data_;
  std::size_t size_, at_ = 0;
  std::string section_ = "header";
};

nlohmann::json countersJson(const std::map<std::string, PhaseCounter>& m) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, c] : m) j[name] = {c.calls, c.seconds};
  return j;
}

std::string countersToText(const RunSummary& s) {
  nlohmann::json j;
  j["phases"] = countersJson(s.phases);
  j["effects"] = countersJson(s.effects);
  j["storage_bytes"] = s.storage_bytes;
  return j.dump();
}

RunSummary countersFromText(const std::string& text, Reader& reader) {
  RunSummary s;
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    for (const auto& [name, c] : j.at("phases").items()) s.phases[name] = {c.at(0).get<std::int64_t>(), c.at(1).get<double>()};
    for (const auto& [name, c] : j.at("effects").items()) s.effects[name] = {c.at(0).get<std::int64_t>(), c.at(1).get<double>()};
    for (const auto& [name, b] : j.at("storage_bytes").items()) s.storage_bytes[name] = b.get<std::int64_t>();
  } catch (const nlohmann::json::exception& e) {
    reader.bad(std::string("unreadable counters (") + e.what() + ")");
  }
  return s;
}

}  // namespace

void writeCheckpoint(const std::string& path, const Checkpoint& c) {
  const SimulationState& s = c.state;
  Writer w;
  w.putString(c.reason);
  w.putString(c.sceneToml);
  w.putString(c.scenePath);
  w.put<std::int64_t>(s.step);
  w.put(s.strain);
  w.put(s.time);
  w.put(s.box.L);
  w.put(s.box.shift);
  w.put<std::uint64_t>(c.stage);
  w.put(c.nextRecord);
  w.put(c.nextFrame);
  w.put(c.nextCheckpoint);
  const RunTotals& t = c.totals;
  w.put(t.cgIterations);
  w.put(t.cgSolves);
  w.put(t.recordIterations);
  w.put(t.recordResidual);
  w.put(t.worstResidual);
  w.put(t.maxStepIterations);
  w.put(t.relaxationIterations);
  w.put(t.wallSeconds);
  w.put(t.outputSeconds);
  w.put<std::uint64_t>(t.wallSecondsByBackend.size());
  for (const auto& [backend, seconds] : t.wallSecondsByBackend) {
    w.putString(backend);
    w.put(seconds);
  }
  w.put(t.lastGammaDot);
  w.put(c.timeStep.typical);
  w.put(c.timeStep.smallSteps);

  const std::size_t n = s.size();
  w.put<std::uint64_t>(n);
  for (const Vec3& r : s.position) w.putVec3(r);
  w.putDoubles(s.radius.data(), n);
  for (std::size_t p = 0; p < n; ++p) w.put<std::int32_t>(s.partner.empty() ? -1 : s.partner[p]);
  w.put<std::uint64_t>(s.velocity.size());
  for (const Vec6& v : s.velocity) {
    w.putVec3(v.lin);
    w.putVec3(v.ang);
  }
  w.put<std::uint64_t>(s.contacts.size());
  for (const ContactRecord& k : s.contacts) {
    w.put(k.i);
    w.put(k.j);
    w.putVec3(k.xi);
    w.put<std::uint8_t>(k.sticking ? 1 : 0);
  }
  w.put<std::uint64_t>(s.bonds.size());
  for (const DimerBond& b : s.bonds) {
    w.put(b.i);
    w.put(b.j);
    w.put(b.rest);
    w.putVec3(b.xiT);
    w.putVec3(b.xiA);
  }
  w.put<std::uint64_t>(c.solution.size());
  w.putDoubles(c.solution.data(), c.solution.size());
  w.putString(countersToText(c.counters));
  w.put(c.strainTraversed);
  w.put<std::uint64_t>(c.jamming.time.size());
  for (std::size_t k = 0; k < c.jamming.time.size(); ++k) {
    w.put(c.jamming.time[k]);
    w.put(c.jamming.strain[k]);
  }
  w.put(c.strainDirected);
  w.put(c.reversalStrain);
  w.put<std::uint64_t>(c.oscillation.size());
  w.putDoubles(c.oscillation.data(), c.oscillation.size());
  // Rolling stretches (rolling resistance), one per contact, only when a contact has one: a run
  // without rolling writes the file it always wrote.
  bool rolling = false;
  for (const ContactRecord& k : s.contacts) rolling = rolling || k.xiRoll.x != 0 || k.xiRoll.y != 0 || k.xiRoll.z != 0;
  if (rolling) {
    w.put<std::uint64_t>(s.contacts.size());
    for (const ContactRecord& k : s.contacts) w.putVec3(k.xiRoll);
  }

  const std::string& payload = w.text();
  Writer file;
  file.text().append(kMagic, sizeof kMagic);
  file.put(kVersion);
  file.put(kByteOrder);
  file.put<std::uint64_t>(payload.size());
  file.text() += payload;
  file.put(fnv1a64(payload.data(), payload.size()));
  writeFileAtomically(path, file.text(), /*overwrite=*/true);
}

Checkpoint readCheckpoint(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw InputError(path + ": no checkpoint here (the run wrote none yet, or this is not a run directory)");
  std::ifstream in(path, std::ios::binary);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (!in) throw InputError(path + ": cannot read the checkpoint");
  const std::string text = buffer.str();
  constexpr std::size_t header = sizeof kMagic + 2 * sizeof(std::uint32_t) + sizeof(std::uint64_t);
  if (text.size() < sizeof kMagic || std::memcmp(text.data(), kMagic, sizeof kMagic) != 0)
    throw InputError(path + ": not a densus checkpoint (no DENSUSCK signature)");
  if (text.size() < header + sizeof(std::uint64_t))
    throw InputError(path + ": truncated checkpoint (" + std::to_string(text.size()) + " bytes)");
  Reader head(path, text.data(), header);
  head.get<std::uint64_t>();  // magic, checked above
  const auto version = head.get<std::uint32_t>();
  const auto order = head.get<std::uint32_t>();
  const auto length = head.get<std::uint64_t>();
  if (order != kByteOrder) throw InputError(path + ": checkpoint written on a machine of other byte order");
  if (version < kOldestVersion || version > kVersion)
    throw InputError(path + ": checkpoint format version " + std::to_string(version) +
                     ", this densus reads versions " + std::to_string(kOldestVersion) + " to " +
                     std::to_string(kVersion));
  if (text.size() != header + length + sizeof(std::uint64_t))
    throw InputError(path + ": truncated checkpoint (" + std::to_string(text.size()) + " bytes, the header announces " +
                     std::to_string(header + length + sizeof(std::uint64_t)) + ")");
  std::uint64_t stored;
  std::memcpy(&stored, text.data() + header + length, sizeof stored);
  if (stored != fnv1a64(text.data() + header, length, version == 1 ? kVersion1OffsetBasis : kFnvOffsetBasis))
    throw InputError(path + ": corrupted checkpoint (checksum mismatch)");

  Reader r(path, text.data() + header, length);
  Checkpoint c;
  SimulationState& s = c.state;
  r.section("run");
  c.reason = r.getString();
  c.sceneToml = r.getString();
  c.scenePath = r.getString();
  s.step = r.get<std::int64_t>();
  s.strain = r.getFinite();
  s.time = r.getFinite();
  s.box.L = r.getFinite();
  s.box.shift = r.getFinite();
  if (!(s.box.L > 0) || s.box.shift < 0 || s.box.shift >= s.box.L) r.bad("a box or shift out of range");
  c.stage = r.get<std::uint64_t>();
  c.nextRecord = r.get<double>();
  c.nextFrame = r.get<double>();
  c.nextCheckpoint = r.get<double>();
  RunTotals& t = c.totals;
  t.cgIterations = r.get<std::int64_t>();
  t.cgSolves = r.get<std::int64_t>();
  t.recordIterations = r.get<std::int64_t>();
  t.recordResidual = r.get<double>();
  t.worstResidual = r.get<double>();
  t.maxStepIterations = r.get<double>();
  t.relaxationIterations = r.get<double>();
  t.wallSeconds = r.get<double>();
  t.outputSeconds = r.get<double>();
  if (version >= 4) {
    const auto backends = r.getCount(16);  // a handful of backend names, never more
    for (std::uint64_t k = 0; k < backends; ++k) {
      const std::string backend = r.getString();
      t.wallSecondsByBackend[backend] = r.getFinite();
    }
  }
  t.lastGammaDot = r.get<double>();
  c.timeStep.typical = r.get<double>();
  c.timeStep.smallSteps = r.get<std::int64_t>();

  r.section("particles");
  const std::uint64_t limit = length / 8;  // no array can hold more values than the file bytes
  const auto n = r.getCount(limit);
  if (n == 0) r.bad("zero particles");
  s.position.resize(n);
  for (Vec3& p : s.position) {
    p = r.getVec3();
    if (p.x < 0 || p.x >= s.box.L || p.y < 0 || p.y >= s.box.L || p.z < 0 || p.z >= s.box.L)
      r.bad("a particle outside the box");
  }
  s.radius.resize(n);
  for (double& a : s.radius) {
    a = r.getFinite();
    if (!(a > 0)) r.bad("a radius <= 0");
  }
  s.partner.resize(n);
  for (int& q : s.partner) {
    q = r.get<std::int32_t>();
    if (q < -1 || q >= static_cast<std::int64_t>(n)) r.bad("a partner index out of range");
  }
  const auto velocities = r.getCount(limit);
  if (velocities != 0 && velocities != n) r.bad("velocities for " + std::to_string(velocities) + " of " + std::to_string(n) + " particles");
  s.velocity.resize(velocities);
  for (Vec6& v : s.velocity) {
    v.lin = r.getVec3();
    v.ang = r.getVec3();
  }
  r.section("contacts");
  s.contacts.resize(r.getCount(limit));
  for (ContactRecord& k : s.contacts) {
    k.i = r.get<std::uint32_t>();
    k.j = r.get<std::uint32_t>();
    k.xi = r.getVec3();
    k.sticking = r.get<std::uint8_t>() != 0;
    if (k.i >= k.j || k.j >= n) r.bad("a contact (" + std::to_string(k.i) + ", " + std::to_string(k.j) + ")");
  }
  r.section("bonds");
  s.bonds.resize(r.getCount(limit));
  for (DimerBond& b : s.bonds) {
    b.i = r.get<std::uint32_t>();
    b.j = r.get<std::uint32_t>();
    b.rest = r.getFinite();
    b.xiT = r.getVec3();
    b.xiA = r.getVec3();
    if (b.i >= n || b.j >= n || s.partner[b.i] != static_cast<int>(b.j) || s.partner[b.j] != static_cast<int>(b.i))
      r.bad("a bond between particles that are not partners");
  }
  r.section("solution");
  c.solution.resize(r.getCount(limit));
  for (double& x : c.solution) x = r.get<double>();
  if (!c.solution.empty() && c.solution.size() != 12 * n) r.bad("a solution of the wrong size");
  r.section("counters");
  c.counters = countersFromText(r.getString(), r);
  // Version 1 had no strain traversed; its runs never reversed (a negative rate never ended).
  c.strainTraversed = version >= 2 ? r.getFinite() : std::fabs(s.strain);
  if (version >= 3) {
    r.section("jamming");
    const auto marks = r.getCount(limit);
    for (std::uint64_t k = 0; k < marks; ++k) {
      c.jamming.time.push_back(r.getFinite());
      c.jamming.strain.push_back(r.getFinite());
    }
  }
  // Before version 3 there were no reversals in stress control: its clock was the strain.
  r.section("protocol");
  c.strainDirected = version >= 3 ? r.getFinite() : s.strain;
  c.reversalStrain = version >= 3 ? r.getFinite() : 0;
  if (version >= 3) {
    c.oscillation.resize(r.getCount(limit));
    for (double& x : c.oscillation) x = r.getFinite();
  }
  if (version >= 3 && !r.done()) {
    r.section("rolling stretches");
    if (r.getCount(limit) != s.contacts.size()) r.bad("rolling stretches for a different number of contacts");
    for (ContactRecord& k : s.contacts) k.xiRoll = r.getVec3();
  }
  if (!r.done()) r.bad("trailing data");
  return c;
}

}  // namespace densus
