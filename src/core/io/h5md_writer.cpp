#include "h5md_writer.hpp"

#include <hdf5.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <system_error>
#include <type_traits>

#include "../scene.hpp"

namespace densus {
namespace {

static_assert(sizeof(Vec3) == 3 * sizeof(double) && std::is_standard_layout_v<Vec3>,
              "per-particle vectors are written straight from std::vector<Vec3>");

constexpr hsize_t kRecordsPerChunk = 64;  // time series of scalars and small tensors
constexpr hsize_t kFramesPerChunk = 1;    // per-particle data: one frame is already large

// HDF5 closes every file still open when the process exits. A file whose flush failed (disk
// full) cannot be closed: H5Fclose fails and leaves it half-closed, and HDF5 1.10's exit
// handler then crashes on it (segmentation fault after the right message). Every writer closes
// its file itself (RAII), so the exit handler has nothing to do for good files; it is switched
// off before the library starts (static initialisation runs before any HDF5 call).
const bool kNoHdf5ExitHandler = [] {
  H5dont_atexit();
  return true;
}();

// ---------------------------------------------------------------------------------------------
// Errors: every HDF5 call is checked. The messages come from HDF5's error stack, whose automatic
// printing is switched off; the innermost entry carries e.g. "errno = 28, error message = 'No
// space left on device'".

class Hdf5Error : public std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string hdf5ErrorDetail() {
  std::vector<std::string> messages;  // innermost (where the error was detected) first
  const H5E_walk2_t collect = [](unsigned, const H5E_error2_t* error, void* out) -> herr_t {
    if (error->desc == nullptr) return 0;
    std::string message = error->desc;
    for (char& c : message) {
      if (c == '\n') c = ' ';  // the sec2 driver embeds ctime(), which ends in a newline
    }
    static_cast<std::vector<std::string>*>(out)->push_back(message);
    return 0;
  };
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, collect, &messages);
  H5Eclear2(H5E_DEFAULT);
  if (messages.empty()) return "no detail from the HDF5 library";
  if (messages.size() == 1) return messages.front();
  return messages.back() + " (" + messages.front() + ")";
}

// HDF5 reports failure as a negative id or status (hid_t, herr_t, htri_t).
template <typename Result>
Result check(Result result, const std::string& what) {
  if (result < 0) throw Hdf5Error(what + ": " + hdf5ErrorDetail());
  return result;
}

// Called from a catch block: adds the file name to HDF5 failures, lets anything else through.
[[noreturn]] void rethrowWithPath(const std::string& path, const std::string& action) {
  try {
    throw;
  } catch (const Hdf5Error& error) {
    throw std::runtime_error(path + ": " + action + ": " + error.what());
  }
}

// Owns one HDF5 id; the close function depends on the kind of object.
class Id {
 public:
  using Closer = herr_t (*)(hid_t);
  Id() = default;
  Id(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Id(Id&& other) noexcept : id_(other.id_), closer_(other.closer_) { other.id_ = -1; }
  Id& operator=(Id&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = -1;
    }
    return *this;
  }
  Id(const Id&) = delete;
  Id& operator=(const Id&) = delete;
  ~Id() { reset(); }

  hid_t get() const { return id_; }
  void reset() noexcept {
    if (id_ >= 0) closer_(id_);  // errors while closing are ignored: nothing left to do
    id_ = -1;
  }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// File type (explicit little-endian, portable) and memory type of a dataset.
struct Type {
  hid_t file;
  hid_t memory;
};
Type realType() { return {H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE}; }
Type intType() { return {H5T_STD_I32LE, H5T_NATIVE_INT}; }
Type stepType() { return {H5T_STD_I64LE, H5T_NATIVE_INT64}; }

std::string nameOf(hid_t object) {
  const ssize_t length = H5Iget_name(object, nullptr, 0);
  if (length <= 0) return "?";
  std::string name(static_cast<std::size_t>(length) + 1, '\0');
  H5Iget_name(object, name.data(), name.size());
  name.resize(static_cast<std::size_t>(length));
  return name;
}

// Empty dims: a scalar dataspace.
Id createSpace(const std::vector<hsize_t>& dims, const std::vector<hsize_t>& maxDims = {}) {
  const hid_t space = dims.empty() ? H5Screate(H5S_SCALAR)
                                   : H5Screate_simple(static_cast<int>(dims.size()), dims.data(),
                                                      maxDims.empty() ? nullptr : maxDims.data());
  return Id(check(space, "creating a dataspace"), H5Sclose);
}

Id createGroup(hid_t parent, const std::string& name) {
  const hid_t group = H5Gcreate2(parent, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  return Id(check(group, "creating group '" + name + "' in " + nameOf(parent)), H5Gclose);
}

// ---------------------------------------------------------------------------------------------
// Attributes

// Variable-length UTF-8 strings: any length (the scene TOML), read back by h5py as str.
Id stringType() {
  Id type(check(H5Tcopy(H5T_C_S1), "creating a string type"), H5Tclose);
  check(H5Tset_size(type.get(), H5T_VARIABLE), "creating a string type");
  check(H5Tset_cset(type.get(), H5T_CSET_UTF8), "creating a string type");
  return type;
}

void writeAttribute(hid_t object, const std::string& name, hid_t fileType, hid_t memoryType,
                    const std::vector<hsize_t>& dims, const void* data) {
  const std::string what = "writing attribute '" + name + "' of " + nameOf(object);
  const Id space = createSpace(dims);
  const Id attribute(
      check(H5Acreate2(object, name.c_str(), fileType, space.get(), H5P_DEFAULT, H5P_DEFAULT),
            what),
      H5Aclose);
  check(H5Awrite(attribute.get(), memoryType, data), what);
}

void setStringAttribute(hid_t object, const std::string& name, const std::string& value) {
  const Id type = stringType();
  const char* text = value.c_str();
  writeAttribute(object, name, type.get(), type.get(), {}, &text);
}

void setStringsAttribute(hid_t object, const std::string& name,
                         const std::vector<std::string>& values) {
  const Id type = stringType();
  std::vector<const char*> texts;
  for (const std::string& value : values) texts.push_back(value.c_str());
  writeAttribute(object, name, type.get(), type.get(), {values.size()}, texts.data());
}

void setIntAttribute(hid_t object, const std::string& name, int value) {
  writeAttribute(object, name, intType().file, intType().memory, {}, &value);
}

void setIntsAttribute(hid_t object, const std::string& name, const std::vector<int>& values) {
  writeAttribute(object, name, intType().file, intType().memory, {values.size()}, values.data());
}

// ---------------------------------------------------------------------------------------------
// Datasets

Id writeStaticDataset(hid_t parent, const std::string& name, Type type,
                      const std::vector<hsize_t>& dims, const void* data) {
  const std::string what = "writing dataset '" + name + "' in " + nameOf(parent);
  const Id space = createSpace(dims);
  Id dataset(check(H5Dcreate2(parent, name.c_str(), type.file, space.get(), H5P_DEFAULT,
                              H5P_DEFAULT, H5P_DEFAULT),
                   what),
             H5Dclose);
  check(H5Dwrite(dataset.get(), type.memory, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
  return dataset;
}

// Shape [0, recordShape...], growing along the first axis (chunking makes that possible).
Id createExtendible(hid_t group, const std::string& name, Type type,
                    const std::vector<hsize_t>& recordShape, hsize_t recordsPerChunk) {
  const std::string what = "creating dataset '" + name + "' in " + nameOf(group);
  std::vector<hsize_t> dims{0}, maxDims{H5S_UNLIMITED}, chunk{recordsPerChunk};
  for (hsize_t n : recordShape) {
    dims.push_back(n);
    maxDims.push_back(n);
    chunk.push_back(n);
  }
  const Id space = createSpace(dims, maxDims);
  const Id properties(check(H5Pcreate(H5P_DATASET_CREATE), what), H5Pclose);
  check(H5Pset_chunk(properties.get(), static_cast<int>(chunk.size()), chunk.data()), what);
  return Id(check(H5Dcreate2(group, name.c_str(), type.file, space.get(), H5P_DEFAULT,
                             properties.get(), H5P_DEFAULT),
                  what),
            H5Dclose);
}

// Extends the dataset to index + 1 records and writes record `index` from `data`.
void writeRecord(hid_t dataset, const std::string& name, hsize_t index,
                 const std::vector<hsize_t>& recordShape, hid_t memoryType, const void* data) {
  const std::string what = "appending to " + name;
  std::vector<hsize_t> size{index + 1}, start{index}, count{1};
  for (hsize_t n : recordShape) {
    size.push_back(n);
    start.push_back(0);
    count.push_back(n);
  }
  check(H5Dset_extent(dataset, size.data()), what);
  const Id fileSpace(check(H5Dget_space(dataset), what), H5Sclose);
  check(H5Sselect_hyperslab(fileSpace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                            nullptr),
        what);
  const Id memorySpace = createSpace(count);
  check(H5Dwrite(dataset, memoryType, memorySpace.get(), fileSpace.get(), H5P_DEFAULT, data), what);
}

// An H5MD time-dependent element: a group with `step`, `time` and `value` datasets that grow
// together by one record per append.
struct Element {
  std::string name;  // path in the file, for error messages
  Id step, time, value;
  std::vector<hsize_t> recordShape;  // of one value record; empty for scalars
  hid_t memoryType = -1;
  hsize_t count = 0;
};

Element createElement(hid_t parent, const std::string& name, Type type,
                      const std::vector<hsize_t>& recordShape, hsize_t recordsPerChunk,
                      const std::string& unit) {
  const Id group = createGroup(parent, name);
  Element element;
  element.name = nameOf(group.get());
  element.recordShape = recordShape;
  element.memoryType = type.memory;
  element.step = createExtendible(group.get(), "step", stepType(), {}, kRecordsPerChunk);
  element.time = createExtendible(group.get(), "time", realType(), {}, kRecordsPerChunk);
  setStringAttribute(element.time.get(), "unit", "t0");
  element.value = createExtendible(group.get(), "value", type, recordShape, recordsPerChunk);
  setStringAttribute(element.value.get(), "unit", unit);
  return element;
}

void appendElement(Element& element, std::int64_t step, double time, const void* value) {
  writeRecord(element.step.get(), element.name + "/step", element.count, {}, H5T_NATIVE_INT64,
              &step);
  writeRecord(element.time.get(), element.name + "/time", element.count, {}, H5T_NATIVE_DOUBLE,
              &time);
  writeRecord(element.value.get(), element.name + "/value", element.count, element.recordShape,
              element.memoryType, value);
  ++element.count;
}

// ---------------------------------------------------------------------------------------------
// What /observables holds: one element per scalar of ObservableRecord and per stress tensor.

struct RealObservable {
  const char* name;
  const char* unit;
  double (*get)(const ObservableRecord&);
};
const RealObservable kRealObservables[] = {
    {"strain", "1", [](const ObservableRecord& r) { return r.strain; }},
    {"time", "t0", [](const ObservableRecord& r) { return r.time; }},
    {"shear_rate", "1/t0", [](const ObservableRecord& r) { return r.shear_rate; }},
    {"dt", "t0", [](const ObservableRecord& r) { return r.dt; }},
    {"eta_r", "1", [](const ObservableRecord& r) { return r.rheology.eta_r; }},
    {"N1", "F0/a^2", [](const ObservableRecord& r) { return r.rheology.N1; }},
    {"N2", "F0/a^2", [](const ObservableRecord& r) { return r.rheology.N2; }},
    {"N1_eta", "1", [](const ObservableRecord& r) { return r.rheology.N1_eta; }},
    {"N2_eta", "1", [](const ObservableRecord& r) { return r.rheology.N2_eta; }},
    {"N1_tau", "1", [](const ObservableRecord& r) { return r.rheology.N1_tau; }},
    {"N2_tau", "1", [](const ObservableRecord& r) { return r.rheology.N2_tau; }},
    {"pressure", "F0/a^2", [](const ObservableRecord& r) { return r.rheology.pressure; }},
    {"mu_M", "1", [](const ObservableRecord& r) { return r.rheology.mu_M; }},
    {"J", "1", [](const ObservableRecord& r) { return r.rheology.J; }},
    {"min_gap", "1", [](const ObservableRecord& r) { return r.min_gap; }},
    {"cg_residual", "1", [](const ObservableRecord& r) { return r.cg_residual; }},
};

struct CountObservable {
  const char* name;
  int (*get)(const ObservableRecord&);
};
const CountObservable kCountObservables[] = {
    {"contacts", [](const ObservableRecord& r) { return r.contacts; }},
    {"frictional_contacts", [](const ObservableRecord& r) { return r.frictional_contacts; }},
    {"sliding_contacts", [](const ObservableRecord& r) { return r.sliding_contacts; }},
    {"lubricated_pairs", [](const ObservableRecord& r) { return r.lubricated_pairs; }},
    {"cg_iterations", [](const ObservableRecord& r) { return r.cg_iterations; }},
};

struct StressObservable {
  const char* name;
  Sym3 (*get)(const ObservableRecord&);
};
const StressObservable kStressObservables[] = {
    {"total", [](const ObservableRecord& r) { return r.stress.total(); }},
    {"solvent", [](const ObservableRecord& r) { return r.stress.solvent; }},
    {"hydrodynamic", [](const ObservableRecord& r) { return r.stress.hydrodynamic; }},
    {"contact", [](const ObservableRecord& r) { return r.stress.contact; }},
    {"repulsion", [](const ObservableRecord& r) { return r.stress.repulsion; }},
    {"bond", [](const ObservableRecord& r) { return r.stress.bond; }},
    {"cohesion", [](const ObservableRecord& r) { return r.stress.cohesion; }},
};

const char* const kStressComponents = "xx yy zz xy xz yz";
const char* const kShiftConvention =
    "Lees-Edwards boundaries in y: the periodic image displaced by +L in y (edge vector 1, "
    "edges[1] = (shift, L, 0)) is displaced by +shift in x; 0 <= shift < L";

}  // namespace

// ---------------------------------------------------------------------------------------------

struct H5mdWriter::Impl {
  std::string path;
  bool existedBefore = false;
  bool created = false;  // this writer made the file (so a failed constructor may remove it)
  bool failed = false;   // an append or flush failed: the file must not be closed (see ~H5mdWriter)
  std::size_t particleCount = 0;

  Id file;  // declared first: closed last
  Element edges, position, velocity, angularVelocity;
  std::vector<Element> reals, counts, stresses;  // same order as the tables above
  std::map<std::string, Element> series;          // appendSeries, by name

  void create(const H5mdStatic& info, bool overwrite);
  void writeMetadata(const H5mdStatic& info);
  void createParticles(const H5mdStatic& info);
  void createObservables();
  void writeConnectivity(const H5mdStatic& info);
  void appendObservables(const ObservableRecord& record);
  void appendFrame(std::int64_t step, double time, const LeesEdwardsBox& box,
                   const std::vector<Vec3>& position, const std::vector<Vec3>& velocity,
                   const std::vector<Vec3>& angularVelocity);
  void flush() { check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flushing the file"); }
  void reopen(std::int64_t lastStep);
  Element openElement(const std::string& name, std::int64_t lastStep);
  Element openOrBackfill(const std::string& group, const std::string& name, Type type,
                         const std::vector<hsize_t>& recordShape, const std::string& unit,
                         const char* components, const Element& reference, std::int64_t lastStep);
  void openSeries(const std::string& group, const std::string& prefix, std::int64_t lastStep);
};

// An existing element, cut back to its records with step <= lastStep.
Element H5mdWriter::Impl::openElement(const std::string& name, std::int64_t lastStep) {
  const std::string what = "reopening " + name;
  Element e;
  e.name = name;
  auto open = [&](const char* leaf) {
    return Id(check(H5Dopen2(file.get(), (name + "/" + leaf).c_str(), H5P_DEFAULT), what), H5Dclose);
  };
  e.step = open("step");
  e.time = open("time");
  e.value = open("value");
  auto dims = [&](const Id& dataset) {
    const Id space(check(H5Dget_space(dataset.get()), what), H5Sclose);
    std::vector<hsize_t> d(static_cast<std::size_t>(check(H5Sget_simple_extent_ndims(space.get()), what)));
    check(H5Sget_simple_extent_dims(space.get(), d.data(), nullptr), what);
    if (d.empty()) throw Hdf5Error(what + ": a scalar where records were expected");
    return d;
  };
  const std::vector<hsize_t> valueDims = dims(e.value);
  e.recordShape.assign(valueDims.begin() + 1, valueDims.end());
  const Id type(check(H5Dget_type(e.value.get()), what), H5Tclose);
  e.memoryType = H5Tget_class(type.get()) == H5T_INTEGER ? H5T_NATIVE_INT : H5T_NATIVE_DOUBLE;
  const hsize_t steps = dims(e.step)[0];
  std::vector<std::int64_t> step(steps);
  if (steps > 0)
    check(H5Dread(e.step.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, step.data()), what);
  hsize_t keep = 0;
  while (keep < steps && step[keep] <= lastStep) ++keep;
  if (dims(e.time)[0] < keep || valueDims[0] < keep)
    throw Hdf5Error(what + ": records before the checkpoint (step " + std::to_string(lastStep) +
                    ") are missing");
  for (const Id* d : {&e.step, &e.time, &e.value}) {
    std::vector<hsize_t> size = dims(*d);
    size[0] = keep;
    check(H5Dset_extent(d->get(), size.data()), what);
  }
  e.count = keep;
  return e;
}

// An observable that a file written by an earlier version lacks (that version had no such
// quantity, e.g. the cohesion stress): created with the reference element's steps and times and
// zero values for the records before the resume, so that every observable keeps one record per
// step written; an attribute says so.
Element H5mdWriter::Impl::openOrBackfill(const std::string& group, const std::string& name, Type type,
                                         const std::vector<hsize_t>& recordShape, const std::string& unit,
                                         const char* components, const Element& reference,
                                         std::int64_t lastStep) {
  const std::string path = group + "/" + name;
  if (H5Lexists(file.get(), path.c_str(), H5P_DEFAULT) > 0) return openElement(path, lastStep);
  const std::string what = "adding " + path;
  const Id parent(check(H5Gopen2(file.get(), group.c_str(), H5P_DEFAULT), what), H5Gclose);
  Element e = createElement(parent.get(), name, type, recordShape, kRecordsPerChunk, unit);
  if (components) setStringAttribute(e.value.get(), "components", components);
  setStringAttribute(e.value.get(), "backfilled",
                     "the first " + std::to_string(reference.count) +
                         " records are 0: the file was begun by a version without this quantity");
  std::vector<std::int64_t> steps(reference.count);
  std::vector<double> times(reference.count);
  if (reference.count > 0) {
    check(H5Dread(reference.step.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, steps.data()), what);
    check(H5Dread(reference.time.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, times.data()), what);
  }
  hsize_t values = 1;
  for (hsize_t d : recordShape) values *= d;
  const std::vector<double> zero(values, 0.0);  // all-zero bytes: 0 as an int or a double
  for (hsize_t k = 0; k < reference.count; ++k) appendElement(e, steps[k], times[k], zero.data());
  return e;
}

// Every element under `group` that is not one of the fixed observables is a series.
void H5mdWriter::Impl::openSeries(const std::string& group, const std::string& prefix,
                                  std::int64_t lastStep) {
  const std::string what = "reopening " + group;
  const Id g(check(H5Gopen2(file.get(), group.c_str(), H5P_DEFAULT), what), H5Gclose);
  H5G_info_t info;
  check(H5Gget_info(g.get(), &info), what);
  for (hsize_t k = 0; k < info.nlinks; ++k) {
    const ssize_t length = check(H5Lget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, k,
                                                    nullptr, 0, H5P_DEFAULT), what);
    std::string name(static_cast<std::size_t>(length) + 1, '\0');
    check(H5Lget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, k, name.data(), name.size(),
                             H5P_DEFAULT), what);
    name.resize(static_cast<std::size_t>(length));
    const std::string full = prefix.empty() ? name : prefix + "/" + name;
    bool fixed = full == "stress";
    for (const RealObservable& o : kRealObservables) fixed = fixed || full == o.name;
    for (const CountObservable& o : kCountObservables) fixed = fixed || full == o.name;
    if (fixed) continue;
    const std::string path = group + "/" + name;
    if (H5Lexists(g.get(), (name + "/value").c_str(), H5P_DEFAULT) > 0)
      series.emplace(full, openElement(path, lastStep));
    else
      openSeries(path, full, lastStep);
  }
}

// No raw-data chunk cache: every H5Dwrite goes to the file at once, so a write that fails (disk
// full) fails in the append, before the flush that would write the new extents. The writer then
// never flushes or closes the file again, and the file keeps its last flushed, consistent state.
static void uncachedChunks(hid_t access) {
  check(H5Pset_cache(access, 0, 521, 0, 1.0), "switching the chunk cache off");
}

void H5mdWriter::Impl::reopen(std::int64_t lastStep) {
  const Id access(check(H5Pcreate(H5P_FILE_ACCESS), "creating file access properties"), H5Pclose);
#if H5_VERSION_GE(1, 10, 7)
  check(H5Pset_file_locking(access.get(), false, true), "disabling file locking");
#endif
  uncachedChunks(access.get());
  file = Id(check(H5Fopen(path.c_str(), H5F_ACC_RDWR, access.get()), "opening the file"), H5Fclose);
  edges = openElement("/particles/all/box/edges", lastStep);
  position = openElement("/particles/all/position", lastStep);
  velocity = openElement("/particles/all/velocity", lastStep);
  angularVelocity = openElement("/particles/all/angular_velocity", lastStep);
  if (position.recordShape != std::vector<hsize_t>{particleCount, 3})
    throw Hdf5Error("the file holds frames of another number of particles");
  // Every version wrote the strain; observables added since are backfilled after it.
  const Element strain = openElement("/observables/strain", lastStep);
  for (const RealObservable& o : kRealObservables)
    reals.push_back(openOrBackfill("/observables", o.name, realType(), {}, o.unit, nullptr, strain, lastStep));
  for (const CountObservable& o : kCountObservables)
    counts.push_back(openOrBackfill("/observables", o.name, intType(), {}, "1", nullptr, strain, lastStep));
  for (const StressObservable& o : kStressObservables)
    stresses.push_back(openOrBackfill("/observables/stress", o.name, realType(), {6}, "F0/a^2",
                                      kStressComponents, strain, lastStep));
  openSeries("/observables", "", lastStep);
  if (H5Lexists(file.get(), "oscillation", H5P_DEFAULT) > 0) openSeries("/oscillation", "/oscillation", lastStep);
  flush();
}

void H5mdWriter::Impl::create(const H5mdStatic& info, bool overwrite) {
  const Id access(check(H5Pcreate(H5P_FILE_ACCESS), "creating file access properties"), H5Pclose);
#if H5_VERSION_GE(1, 10, 7)
  // HDF5 would otherwise hold an exclusive lock for the whole run, and h5py or h5ls could not
  // open the file to monitor it; the file is consistent after every (flushed) record.
  check(H5Pset_file_locking(access.get(), false, true), "disabling file locking");
#endif
  uncachedChunks(access.get());
  const unsigned mode = overwrite ? H5F_ACC_TRUNC : H5F_ACC_EXCL;
  file = Id(check(H5Fcreate(path.c_str(), mode, H5P_DEFAULT, access.get()), "creating the file"),
            H5Fclose);
  created = !existedBefore;
  writeMetadata(info);
  createParticles(info);
  createObservables();
  writeConnectivity(info);
  const Id parameters = createGroup(file.get(), "parameters");
  setStringAttribute(parameters.get(), "scene_toml", info.resolved_scene_toml);
  flush();
}

void H5mdWriter::Impl::writeMetadata(const H5mdStatic& info) {
  const Id h5md = createGroup(file.get(), "h5md");
  setIntsAttribute(h5md.get(), "version", {1, 1});
  const Id author = createGroup(h5md.get(), "author");
  setStringAttribute(author.get(), "name", "densus");
  const Id creator = createGroup(h5md.get(), "creator");
  setStringAttribute(creator.get(), "name", "densus");
  setStringAttribute(creator.get(), "version", info.creator_version);
}

void H5mdWriter::Impl::createParticles(const H5mdStatic& info) {
  const hsize_t n = particleCount;
  const Id particles = createGroup(file.get(), "particles");
  const Id all = createGroup(particles.get(), "all");

  const Id box = createGroup(all.get(), "box");
  setIntAttribute(box.get(), "dimension", 3);
  setStringsAttribute(box.get(), "boundary", {"periodic", "periodic", "periodic"});
  setStringAttribute(box.get(), "lees_edwards_shift_convention", kShiftConvention);
  edges = createElement(box.get(), "edges", realType(), {3, 3}, kRecordsPerChunk, "a");

  position = createElement(all.get(), "position", realType(), {n, 3}, kFramesPerChunk, "a");
  velocity = createElement(all.get(), "velocity", realType(), {n, 3}, kFramesPerChunk, "a/t0");
  angularVelocity =
      createElement(all.get(), "angular_velocity", realType(), {n, 3}, kFramesPerChunk, "1/t0");

  const Id radius = writeStaticDataset(all.get(), "radius", realType(), {n}, info.radius.data());
  setStringAttribute(radius.get(), "unit", "a");
  const Id species = writeStaticDataset(all.get(), "species", intType(), {n}, info.species.data());
  setStringAttribute(species.get(), "description", "0: small (radius a), 1: large");
}

void H5mdWriter::Impl::createObservables() {
  const Id observables = createGroup(file.get(), "observables");
  for (const RealObservable& o : kRealObservables) {
    reals.push_back(
        createElement(observables.get(), o.name, realType(), {}, kRecordsPerChunk, o.unit));
  }
  for (const CountObservable& o : kCountObservables) {
    counts.push_back(
        createElement(observables.get(), o.name, intType(), {}, kRecordsPerChunk, "1"));
  }
  const Id stress = createGroup(observables.get(), "stress");
  setStringAttribute(stress.get(), "convention", "tensile positive, divided by the box volume");
  for (const StressObservable& o : kStressObservables) {
    stresses.push_back(
        createElement(stress.get(), o.name, realType(), {6}, kRecordsPerChunk, "F0/a^2"));
    setStringAttribute(stresses.back().value.get(), "components", kStressComponents);
  }
}

void H5mdWriter::Impl::writeConnectivity(const H5mdStatic& info) {
  if (info.bonds.empty()) return;
  const Id connectivity = createGroup(file.get(), "connectivity");
  std::vector<int> pairs;
  for (const auto& [i, j] : info.bonds) {
    pairs.push_back(i);
    pairs.push_back(j);
  }
  const Id bonds = writeStaticDataset(connectivity.get(), "bonds", intType(),
                                      {info.bonds.size(), 2}, pairs.data());
  // H5MD: a connectivity dataset refers to the particles group whose indices it holds.
  hobj_ref_t reference;
  check(H5Rcreate(&reference, file.get(), "/particles/all", H5R_OBJECT, -1),
        "referencing /particles/all");
  writeAttribute(bonds.get(), "particles_group", H5T_STD_REF_OBJ, H5T_STD_REF_OBJ, {}, &reference);
}

void H5mdWriter::Impl::appendObservables(const ObservableRecord& record) {
  for (std::size_t k = 0; k < reals.size(); ++k) {
    const double value = kRealObservables[k].get(record);
    appendElement(reals[k], record.step, record.time, &value);
  }
  for (std::size_t k = 0; k < counts.size(); ++k) {
    const int value = kCountObservables[k].get(record);
    appendElement(counts[k], record.step, record.time, &value);
  }
  for (std::size_t k = 0; k < stresses.size(); ++k) {
    const Sym3 s = kStressObservables[k].get(record);
    const double components[6] = {s.xx, s.yy, s.zz, s.xy, s.xz, s.yz};  // kStressComponents
    appendElement(stresses[k], record.step, record.time, components);
  }
  flush();
}

void H5mdWriter::Impl::appendFrame(std::int64_t step, double time, const LeesEdwardsBox& box,
                                   const std::vector<Vec3>& positions,
                                   const std::vector<Vec3>& velocities,
                                   const std::vector<Vec3>& angularVelocities) {
  if (positions.size() != particleCount || velocities.size() != particleCount ||
      angularVelocities.size() != particleCount) {
    throw std::invalid_argument(path + ": appendFrame: expected " + std::to_string(particleCount) +
                                " particles per array");
  }
  // Row k is edge vector k; the y edge vector carries the Lees–Edwards shift.
  const double L = box.L;
  const double edgeVectors[9] = {L, 0, 0, box.shift, L, 0, 0, 0, L};
  appendElement(edges, step, time, edgeVectors);
  appendElement(position, step, time, positions.data());
  appendElement(velocity, step, time, velocities.data());
  appendElement(angularVelocity, step, time, angularVelocities.data());
  flush();
}

// ---------------------------------------------------------------------------------------------

H5mdWriter::H5mdWriter(const std::string& path, const H5mdStatic& info, bool overwrite)
    : impl_(std::make_unique<Impl>()) {
  const std::size_t n = info.radius.size();
  if (n == 0 || info.species.size() != n) {
    throw std::invalid_argument(path +
                                ": H5MD writer: radius and species must have the same, "
                                "non-zero length");
  }
  for (const auto& [i, j] : info.bonds) {
    if (i < 0 || j < 0 || static_cast<std::size_t>(i) >= n || static_cast<std::size_t>(j) >= n) {
      throw std::invalid_argument(path + ": H5MD writer: bond (" + std::to_string(i) + ", " +
                                  std::to_string(j) + ") refers to a particle out of range");
    }
  }
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors are reported through exceptions

  std::error_code ec;
  const std::filesystem::file_status existing = std::filesystem::symlink_status(path, ec);
  impl_->existedBefore = std::filesystem::exists(existing);
  if (impl_->existedBefore && !overwrite) {
    throw InputError(path + ": output file already exists; refusing to overwrite it");
  }
  if (impl_->existedBefore && !std::filesystem::is_regular_file(existing) &&
      !std::filesystem::is_symlink(existing)) {
    throw InputError(path + ": exists and is not a regular file; refusing to replace it");
  }
  impl_->path = path;
  impl_->particleCount = n;
  try {
    impl_->create(info, overwrite);
  } catch (...) {
    // Do not leave a half-made file behind, but only remove one this writer created.
    const bool created = impl_->created;
    impl_.reset();
    if (created) std::filesystem::remove(path, ec);
    rethrowWithPath(path, "cannot create the H5MD file");
  }
}

H5mdWriter::H5mdWriter(const std::string& path, std::size_t particleCount, std::int64_t lastStep)
    : impl_(std::make_unique<Impl>()) {
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw InputError(path + ": no trajectory to continue (the file is missing)");
  impl_->path = path;
  impl_->particleCount = particleCount;
  try {
    impl_->reopen(lastStep);
  } catch (const Hdf5Error& error) {
    impl_.reset();
    throw InputError(path + ": cannot continue this trajectory: " + error.what());
  }
}

H5mdWriter::~H5mdWriter() {
  // Closing a file after a failed write would flush metadata (new extents) that points at data
  // never written, and leave the file unreadable: such a writer leaks its ids on purpose (the
  // process ends soon; HDF5's exit handler, which would close them, is off).
  if (impl_ && impl_->failed) (void)impl_.release();
}  // otherwise Impl's ids close themselves, the file last

namespace {
// Opens (or creates) the groups of `parents` below `root`, e.g. {"dimers"} or {"oscillation"}.
std::vector<Id> openOrCreateGroups(hid_t root, const std::string& path, std::string& leaf) {
  std::vector<Id> groups;
  leaf = path;
  for (std::size_t cut; (cut = leaf.find('/')) != std::string::npos; leaf = leaf.substr(cut + 1)) {
    const std::string part = leaf.substr(0, cut);
    if (part.empty()) continue;
    const hid_t current = groups.empty() ? root : groups.back().get();
    if (H5Lexists(current, part.c_str(), H5P_DEFAULT) > 0)
      groups.emplace_back(check(H5Gopen2(current, part.c_str(), H5P_DEFAULT), "opening " + part), H5Gclose);
    else
      groups.push_back(createGroup(current, part));
  }
  return groups;
}
}  // namespace

void H5mdWriter::appendSeries(const std::string& name, std::int64_t step, double time,
                              const std::vector<double>& value, const std::string& unit) {
  try {
    auto it = impl_->series.find(name);
    const std::vector<hsize_t> shape =
        value.size() == 1 ? std::vector<hsize_t>{} : std::vector<hsize_t>{value.size()};
    if (it == impl_->series.end()) {
      // Nested names ("order/lambda1") get their intermediate groups.
      hid_t parent = check(H5Gopen2(impl_->file.get(), "/observables", H5P_DEFAULT), "opening /observables");
      Id owner(parent, H5Gclose);
      std::string leaf;
      const std::vector<Id> groups = openOrCreateGroups(owner.get(), name, leaf);
      const hid_t where = groups.empty() ? owner.get() : groups.back().get();
      it = impl_->series.emplace(name, createElement(where, leaf, realType(), shape,
                                                     shape.empty() ? kRecordsPerChunk : 16, unit)).first;
    } else if (it->second.recordShape != shape) {
      throw std::runtime_error("series " + name + " changed its length");
    }
    appendElement(it->second, step, time, value.data());
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot append the series " + name);
  }
}

void H5mdWriter::appendElementAt(const std::string& path, std::int64_t step, double time,
                               const std::vector<double>& value, const std::vector<std::size_t>& shape,
                               const std::string& unit, const std::string& columns) {
  try {
    std::size_t size = 1;
    for (std::size_t n : shape) size *= n;
    if (path.empty() || path[0] != '/' || path.rfind("/observables", 0) == 0)
      throw std::logic_error("appendElementAt: " + path + " is not an absolute path outside /observables");
    if (value.size() != size) throw std::logic_error("appendElementAt: " + path + ": values do not fill the shape");
    const std::vector<hsize_t> recordShape(shape.begin(), shape.end());
    auto it = impl_->series.find(path);
    if (it == impl_->series.end()) {
      std::string leaf;
      const std::vector<Id> groups = openOrCreateGroups(impl_->file.get(), path, leaf);
      const hid_t where = groups.empty() ? impl_->file.get() : groups.back().get();
      // About 64 kB per chunk, at least one record.
      const hsize_t perChunk = shape.empty() ? kRecordsPerChunk : std::max<hsize_t>(1, std::min<hsize_t>(16, 8192 / size));
      it = impl_->series.emplace(path, createElement(where, leaf, realType(), recordShape, perChunk, unit)).first;
      if (!columns.empty()) setStringAttribute(it->second.value.get(), "columns", columns);
    } else if (it->second.recordShape != recordShape) {
      throw std::runtime_error("element " + path + " changed its shape");
    }
    appendElement(it->second, step, time, value.data());
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot append to " + path);
  }
}

void H5mdWriter::appendObservables(const ObservableRecord& record) {
  try {
    impl_->appendObservables(record);
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot append an observables record");
  }
}

void H5mdWriter::appendFrame(std::int64_t step, double time, double /*strain: see /observables*/,
                             const LeesEdwardsBox& box, const std::vector<Vec3>& position,
                             const std::vector<Vec3>& velocity,
                             const std::vector<Vec3>& angular_velocity) {
  try {
    impl_->appendFrame(step, time, box, position, velocity, angular_velocity);
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot append a frame");
  }
}

void H5mdWriter::flush() {
  try {
    impl_->flush();
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot flush");
  }
}

void H5mdWriter::setRunStatus(const std::string& status, const std::map<std::string, double>& values) {
  try {
    const hid_t file = impl_->file.get();
    const Id parameters(check(H5Gopen2(file, "/parameters", H5P_DEFAULT), "opening /parameters"), H5Gclose);
    if (check(H5Lexists(parameters.get(), "run", H5P_DEFAULT), "looking up /parameters/run") > 0)
      check(H5Ldelete(parameters.get(), "run", H5P_DEFAULT), "replacing /parameters/run");
    const Id run = createGroup(parameters.get(), "run");
    setStringAttribute(run.get(), "status", status);
    for (const auto& [name, value] : values)
      writeAttribute(run.get(), name, realType().file, realType().memory, {}, &value);
    impl_->flush();
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot write the run status");
  }
}

void H5mdWriter::setSceneToml(const std::string& sceneToml) {
  try {
    const Id parameters(check(H5Gopen2(impl_->file.get(), "/parameters", H5P_DEFAULT), "opening /parameters"),
                        H5Gclose);
    if (check(H5Aexists(parameters.get(), "scene_toml"), "looking up /parameters scene_toml") > 0)
      check(H5Adelete(parameters.get(), "scene_toml"), "replacing /parameters scene_toml");
    setStringAttribute(parameters.get(), "scene_toml", sceneToml);
    impl_->flush();
  } catch (...) {
    impl_->failed = true;
    rethrowWithPath(impl_->path, "cannot write the scene");
  }
}

}  // namespace densus
