// Host driver of the CUDA backend: owns the device arrays, sequences the kernels of
// neighbour_search.cu, pair_kernels.cu and operator_kernels.cu exactly as cpu_backend.cpp
// sequences its loops, and keeps the same counters. Timings are host clocks read after a stream
// synchronisation, so each phase's time includes its kernels.
#include "cuda_backend.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include "core/backend_accounting.hpp"
#include "core/conjugate_gradient.hpp"
#include "core/scene.hpp"
#include "core/spatial_order.hpp"
#include "launchers.cuh"

namespace densus::cuda {

namespace {
// Backends in threads of one process (densus sweep, bench_throughput --concurrent) each have a
// stream; the device multiplexes streams onto CUDA_DEVICE_MAX_CONNECTIONS hardware queues (8
// unless set) and streams that share a queue wait for each other: 16 runs at N = 1000 gave 8 %
// more strain per hour with 32 (bench/RESULTS.md). The runtime reads the variable when it
// creates the context, so it is set at load time, before any CUDA call, unless the user has.
const bool kWorkQueuesSet = [] { return setenv("CUDA_DEVICE_MAX_CONNECTIONS", "32", 0) == 0; }();
}  // namespace

bool deviceAvailable() {
  int count = 0;
  const cudaError_t error = cudaGetDeviceCount(&count);
  if (error != cudaSuccess) {
    cudaGetLastError();  // clear the (non-sticky) error: no driver or no device
    return false;
  }
  return count > 0;
}

std::size_t deviceAllocations() { return detail::deviceAllocationCount().load(); }

int deviceCount() {
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess) {
    cudaGetLastError();
    return 0;
  }
  return count;
}

namespace {

class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};


}  // namespace

struct CudaBackend::Impl {
  int device = 0;
  std::string deviceName, pciBusId;
  cudaStream_t stream = nullptr;
  Workspace ws;
  PhysicsParameters params;
  std::size_t n = 0;
  double maxRadius = 1.0;  // radii never change after upload: kept on the host
  std::vector<std::uint32_t> order, slot;  // stored index -> state index, and back
  LeesEdwardsBox box, savedBox;

  DeviceBuffer<Vec3> position, savedPosition;
  DeviceBuffer<double> radius;
  DeviceBuffer<int> partner;

  // Neighbour list (sorted by (i, j)), its per-pair geometry and state, its Verlet rows.
  DeviceBuffer<std::uint32_t> pairI, pairJ, pairStart;
  DeviceBuffer<std::uint32_t> rowStart, rowPairs;
  DeviceBuffer<Vec3> separation;
  DeviceBuffer<double> gap;
  DeviceBuffer<std::uint8_t> flags;
  DeviceBuffer<Vec3> displacementSinceBuild;
  // The list before the current one, whose arrays the next rebuild reuses.
  struct SparePairList {
    DeviceBuffer<std::uint32_t> i, j, start;
    DeviceBuffer<std::uint8_t> flags;
    DeviceBuffer<Vec3> stretch, rollStretch;
  } spare;
  double strainSinceBuild = 0;
  bool listValid = false;

  // Contact history: saved flags with contacts on, stretches and their rates only with friction.
  DeviceBuffer<Vec3> stretch, savedStretch, ratePredictor, rateCorrector;
  DeviceBuffer<std::uint8_t> savedFlags;
  // Rolling stretches, their saved copy and rates, only with rolling resistance.
  DeviceBuffer<Vec3> rollStretch, savedRollStretch, rollRatePredictor, rollRateCorrector;

  // Compact operator rows over lubricated pairs and contacts.
  DeviceBuffer<std::uint32_t> operatorStart, operatorPairs;
  DeviceBuffer<OperatorEntry> operatorRows;
  DeviceBuffer<lubrication::PairResistance> blocks;  // stored mode only
  DeviceBuffer<PairResistanceF> blocksF;             // stored mode, mixed precision
  DeviceBuffer<double> preconditioner;               // 36 (block) or 6 (diagonal) per particle
  OperatorCounts operatorCounts;

  DeviceBuffer<double> vectors[6];
  DeviceBuffer<CgControl> cgControl;
  CgControl* cgHost = nullptr;  // pinned, for the asynchronous read-back of the loop's state
  DeviceBuffer<double> cgHistory;
  detail::PinnedBuffer historyHost;  // the history's read-back
  int lastCgIterations = 0;
  bool deviceLoop = true;  // setDeviceLoop(false): the host-driven loop (tests, before/after)
  // The device loop launches its iterations as one CUDA graph of kGraphIterations iterations
  // (8 small kernels each, the two reductions included): at N = 1000 launches cost as much as
  // the work. Re-captured every solve (the pair arrays may have moved), updated in place when
  // the topology allows.
  static constexpr int kGraphIterations = 4;
  bool cgGraph = true;
  cudaGraphExec_t cgGraphExec = nullptr;
  // Systems of up to cgClusterLimit particles solve in one launch on a thread-block cluster
  // (cluster_cg.cu) where the device supports clusters.
  std::size_t cgClusterLimit = kDefaultCgClusterLimit;
  ClusterShape clusterShape;
  bool clusterSupported = false;
  DeviceBuffer<Vec6> velocityPredictor, lastVelocity, velocityWork;
  DeviceBuffer<Vec3> displacementPredictor;
  double lastGammaDot = 0;

  // Dimer bonds (spring model), their geometry, saved stretches and rates (predictor, corrector).
  DeviceBuffer<std::uint32_t> bondI, bondJ;
  DeviceBuffer<double> bondRest;
  DeviceBuffer<Vec3> bondXiT, bondXiA, savedXiT, savedXiA, bondVector;
  DeviceBuffer<Vec3> bondRateT[2], bondRateA[2];
  DeviceBuffer<int> bondOf;

  // Rigid dimers (rigid_body_kernels.cu): the solver's unknowns are the bodies (members first,
  // second or -1), with the members' arms and vectors in sphere space.
  std::size_t unknowns = 0;  // n, or the bodies
  std::vector<std::array<int, 2>> bodyMembers;  // host copy, for checkpoints
  DeviceBuffer<int> bodyFirst, bodySecond, bodyOf;
  DeviceBuffer<Vec3> arm, bodyVelocityPredictor, bodySpinPredictor;
  DeviceBuffer<double> sphereX, sphereQ, sphereRhs;
  bool blocksFresh = false;  // the stored blocks are of the current geometry

  NeighbourScratch neighbourScratch;
  OperatorScratch operatorScratch;
  RunSummary counters;

  explicit Impl(int deviceIndex) : device(deviceIndex) {
    int count = 0;
    if (cudaGetDeviceCount(&count) != cudaSuccess || count == 0) {
      cudaGetLastError();
      throw std::runtime_error("CUDA backend: no CUDA device is available");
    }
    if (device < 0 || device >= count)
      throw std::runtime_error("CUDA backend: device " + std::to_string(device) + " is not visible (" +
                               std::to_string(count) + " visible: 0 to " + std::to_string(count - 1) + ")");
    makeCurrent();
    cudaDeviceProp properties{};
    DENSUS_CUDA_CHECK(cudaGetDeviceProperties(&properties, device));
    deviceName = properties.name;
    char busId[32] = {};
    DENSUS_CUDA_CHECK(cudaDeviceGetPCIBusId(busId, sizeof busId, device));
    pciBusId = busId;
    // Non-blocking: several backends (threads of one process) share the GPU without the legacy
    // default stream serialising them.
    DENSUS_CUDA_CHECK(cudaStreamCreateWithFlags(&stream, cudaStreamNonBlocking));
    DENSUS_CUDA_CHECK(cudaMallocHost(reinterpret_cast<void**>(&cgHost), sizeof(CgControl)));
    cgControl.resize(1);
    ws.stream = stream;
    clusterSupported = clusterCgSupported();
  }
  ~Impl() {
    cudaSetDevice(device);  // the buffers, the stream and the graph belong to it
    if (stream != nullptr) {
      cudaStreamSynchronize(stream);
      cudaStreamDestroy(stream);
    }
    if (cgHost != nullptr) cudaFreeHost(cgHost);
    if (cgGraphExec != nullptr) cudaGraphExecDestroy(cgGraphExec);
  }

  // The runtime's current device is per host thread: each entry point that may come from a
  // new thread (a step, a transfer) makes this backend's device current first.
  void makeCurrent() const { DENSUS_CUDA_CHECK(cudaSetDevice(device)); }

  void clusterSolve(const CgOptions& options, CgResult& result);
  void finishCg(CgResult& result);

  // One iteration of the device loop (rigid bodies: on the projected operator).
  void deviceCgIteration(const CgVectors& v) {
    const BodyProjection projection{bodyView()};
    cgIteration(particles(), pairView(), operatorView(), box, params, preconditioner.data(), v,
                cgControl.data(), ws, rigid() ? &projection : nullptr);
  }
  // Captures kGraphIterations CG iterations into cgGraphExec.
  void captureCgIterations(const CgVectors& v) {
    reserveCgWorkspace(n, ws);
    cudaGraph_t graph = nullptr;
    DENSUS_CUDA_CHECK(cudaStreamBeginCapture(stream, cudaStreamCaptureModeThreadLocal));
    try {
      for (int k = 0; k < kGraphIterations; ++k) deviceCgIteration(v);
    } catch (...) {
      cudaStreamEndCapture(stream, &graph);
      if (graph != nullptr) cudaGraphDestroy(graph);
      throw;
    }
    DENSUS_CUDA_CHECK(cudaStreamEndCapture(stream, &graph));
    if (cgGraphExec != nullptr) {
      cudaGraphExecUpdateResultInfo info;
      if (cudaGraphExecUpdate(cgGraphExec, graph, &info) != cudaSuccess) {
        cudaGetLastError();
        cudaGraphExecDestroy(cgGraphExec);
        cgGraphExec = nullptr;
      }
    }
    if (cgGraphExec == nullptr) {
      const cudaError_t e = cudaGraphInstantiate(&cgGraphExec, graph, 0);
      cudaGraphDestroy(graph);
      DENSUS_CUDA_CHECK(e);
    } else {
      cudaGraphDestroy(graph);
    }
  }

  bool frictional() const { return params.contact && params.contactLaw.mu > 0; }
  bool rolls() const { return params.rolling; }
  bool dimers() const { return !bondI.empty(); }
  bool rigid() const { return params.rigidDimers && dimers(); }
  BodyView bodyView() const {
    return {bodyFirst.size(), bodyFirst.data(), bodySecond.data(), arm.data(), bodyOf.data()};
  }
  // The particles' solution columns: X itself, or with rigid bodies their members' Pi X - e
  // (expanded into sphereX).
  const double* particleSolution() {
    if (!rigid()) return vec(SolverVector::X).data();
    expandBodies(bodyView(), vec(SolverVector::X).data(), true, sphereX.data(), stream);
    return sphereX.data();
  }
  // V = gamma_dot X0 + X1 per particle; with rigid bodies from the bodies' X directly.
  void currentVelocities(double gammaDot, Vec6* V) {
    if (rigid()) memberCurrentVelocity(n, bodyView(), vec(SolverVector::X).data(), gammaDot, V, stream);
    else currentVelocity(n, vec(SolverVector::X).data(), gammaDot, V, stream);
  }
  void buildBodies(const std::vector<int>& partner);
  void computeStoredBlocks();
  // y = R_FU x over the particles (sphere space).
  void applySpheres(const double* x, double* y) {
    cuda::applyResistance(particles(), pairView(), operatorView(), box, params, x, y, stream);
  }
  // The state a step saves and a failed step puts back: copy(saved, current) for each array.
  template <class Copy>
  void eachStepState(Copy&& copy) {
    copy(savedPosition, position);
    if (params.contact) copy(savedFlags, flags);
    if (frictional()) copy(savedStretch, stretch);
    if (rolls()) copy(savedRollStretch, rollStretch);
    if (dimers()) {
      copy(savedXiT, bondXiT);
      copy(savedXiA, bondXiA);
    }
  }
  bool bondDashpots() const {
    return dimers() && (params.bondLaw.gammaT > 0 || params.bondLaw.gammaA > 0);
  }
  DeviceBuffer<double>& vec(SolverVector v) { return vectors[static_cast<int>(v)]; }

  void sync() { DENSUS_CUDA_CHECK(cudaStreamSynchronize(stream)); }
  // Phase times need the stream drained; without phase timing a phase only counts its calls
  // (seconds 0) and the host runs ahead of the device until a value is needed. Off unless asked
  // for (bench_throughput): a run's steps are not to wait for the card at every phase.
  bool phaseTiming = false;
  double stop(const Timer& t) {
    if (!phaseTiming) return 0.0;
    sync();
    return t.seconds();
  }
  void tally(const char* phase, double seconds) {
    PhaseCounter& c = counters.phases[phase];
    ++c.calls;
    c.seconds += seconds;
  }
  void tallyEffect(const char* effect, double seconds) {
    PhaseCounter& c = counters.effects[effect];
    ++c.calls;
    c.seconds += seconds;
  }

  ParticleView particles() const { return {n, position.data(), radius.data()}; }
  PairView pairView() const {
    PairView v;
    v.count = pairI.size();
    v.i = pairI.data();
    v.j = pairJ.data();
    v.separation = separation.data();
    v.gap = gap.data();
    v.flags = flags.data();
    v.stretch = frictional() ? stretch.data() : nullptr;
    v.rollStretch = rolls() ? rollStretch.data() : nullptr;
    v.rowStart = rowStart.data();
    v.rowPairs = rowPairs.data();
    return v;
  }
  OperatorView operatorView() const {
    const bool mixed = params.mixedPrecision;
    OperatorView v{operatorStart.data(), operatorRows.data(),
                params.storedResistance && !mixed ? blocks.data() : nullptr,
                params.storedResistance && mixed ? blocksF.data() : nullptr};
    if (bondDashpots()) {
      v.bondOf = bondOf.data();
      v.bondI = bondI.data();
      v.bondJ = bondJ.data();
      v.bondVector = bondVector.data();
    }
    return v;
  }
  BondView bondView() const {
    return {bondI.size(), bondI.data(), bondJ.data(), bondRest.data(),
            bondXiT.data(), bondXiA.data(), bondVector.data()};
  }

  void rebuildPairList();
  void updatePairs(bool allowRebuild);
};

// ---------------------------------------------------------------------------------------------
// Setup and transfer

CudaBackend::CudaBackend(int device) : impl_(std::make_unique<Impl>(device)) {}
CudaBackend::~CudaBackend() = default;

int CudaBackend::device() const { return impl_->device; }

std::map<std::string, std::string> CudaBackend::deviceInfo() const {
  return {{"gpu", std::to_string(impl_->device)}, {"gpu_name", impl_->deviceName},
          {"gpu_pci_bus_id", impl_->pciBusId}};
}

const LeesEdwardsBox& CudaBackend::box() const { return impl_->box; }
RunSummary& CudaBackend::counters() { return impl_->counters; }

void CudaBackend::configure(const PhysicsParameters& parameters) {
  impl_->params = parameters;
  impl_->blocksFresh = false;  // the blocks depend on the laws (contact dashpots) and precision
}

// Particles are stored in the shared spatial order (core/spatial_order.hpp), as on the CPU, so
// both backends have the same vector layout and the same pair indices.
void CudaBackend::upload(const SimulationState& state) {
  Impl& d = *impl_;
  d.makeCurrent();
  cudaStream_t s = d.stream;
  d.n = state.size();
  if (state.radius.size() != d.n)
    throw std::invalid_argument("CudaBackend::upload: " + std::to_string(state.radius.size()) +
                                " radii for " + std::to_string(d.n) + " positions");
  d.order = spatialOrder(state.position, state.box.L);
  d.slot.resize(d.n);
  for (std::size_t p = 0; p < d.n; ++p) d.slot[d.order[p]] = static_cast<std::uint32_t>(p);
  std::vector<Vec3> position(d.n);
  std::vector<double> radius(d.n);
  std::vector<int> partner(d.n, -1);
  std::vector<Vec6> velocity(d.n);
  for (std::size_t p = 0; p < d.n; ++p) {
    const std::uint32_t e = d.order[p];
    position[p] = state.position[e];
    radius[p] = state.radius[e];
    if (!state.partner.empty() && state.partner[e] >= 0)
      partner[p] = static_cast<int>(d.slot[state.partner[e]]);
    if (state.velocity.size() == d.n) velocity[p] = state.velocity[e];
  }
  d.position.upload(position, s);
  d.radius.upload(radius, s);
  d.partner.upload(partner, s);
  d.lastVelocity.upload(velocity, s);
  d.maxRadius = d.n ? *std::max_element(state.radius.begin(), state.radius.end()) : 1.0;
  d.box = state.box;
  // The uploaded contacts become the "old" list that the first rebuild merges from. A pair whose
  // order flips gets the opposite stretch (n and u_t change sign with the order).
  std::vector<std::uint32_t> ci, cj;
  std::vector<std::uint8_t> cf;
  std::vector<Vec3> cx, cr;
  if (d.params.contact) {
    for (const ContactRecord& c : renumberContacts(state.contacts, d.slot)) {
      ci.push_back(c.i);
      cj.push_back(c.j);
      cf.push_back(InContact | (c.sticking ? Sticking : 0));
      if (d.frictional()) cx.push_back(c.xi);
      if (d.rolls()) cr.push_back(c.xiRoll);
    }
  }
  d.pairI.upload(ci, s);
  d.pairJ.upload(cj, s);
  d.flags.upload(cf, s);
  d.stretch.upload(cx, s);
  d.rollStretch.upload(cr, s);
  // Bonds keep their orientation (i -> j), so their stretches need no change.
  std::vector<std::uint32_t> bi, bj;
  std::vector<double> rest;
  std::vector<Vec3> xiT, xiA;
  std::vector<int> bondOf(state.bonds.empty() ? 0 : d.n, -1);
  for (const DimerBond& b : state.bonds) {
    bondOf[d.slot[b.i]] = bondOf[d.slot[b.j]] = static_cast<int>(bi.size());
    bi.push_back(d.slot[b.i]);
    bj.push_back(d.slot[b.j]);
    rest.push_back(b.rest);
    xiT.push_back(b.xiT);
    xiA.push_back(b.xiA);
  }
  d.bondI.upload(bi, s);
  d.bondJ.upload(bj, s);
  d.bondRest.upload(rest, s);
  d.bondXiT.upload(xiT, s);
  d.bondXiA.upload(xiA, s);
  d.bondOf.upload(bondOf, s);
  d.bondVector.resize(bi.size());
  for (int k = 0; k < 2; ++k) {
    d.bondRateT[k].assignZero(bi.size(), s);
    d.bondRateA[k].assignZero(bi.size(), s);
  }
  recordBondStorage(d.counters, bi.size(), d.n);
  d.buildBodies(partner);
  for (auto& v : d.vectors) v.assignZero(d.unknowns * kStride, s);
  d.listValid = false;
  d.sync();  // the host vectors above are temporaries
}

// Bodies as the CPU numbers them: in order of their first (lower) member.
void CudaBackend::Impl::buildBodies(const std::vector<int>& partner) {
  bodyMembers.clear();
  std::vector<int> first, second;
  if (rigid()) {
    for (std::size_t p = 0; p < n; ++p) {
      const int q = partner[p];
      if (q < 0) bodyMembers.push_back({static_cast<int>(p), -1});
      else if (q > static_cast<int>(p)) bodyMembers.push_back({static_cast<int>(p), q});
    }
    for (const auto& m : bodyMembers) first.push_back(m[0]), second.push_back(m[1]);
  }
  std::vector<int> of(rigid() ? n : 0, -1);
  for (std::size_t b = 0; b < bodyMembers.size(); ++b)
    for (int m : bodyMembers[b])
      if (m >= 0) of[m] = static_cast<int>(b);
  bodyFirst.upload(first, stream);
  bodySecond.upload(second, stream);
  bodyOf.upload(of, stream);
  unknowns = rigid() ? bodyMembers.size() : n;
  if (!rigid()) return;
  arm.assignZero(n, stream);
  for (auto* v : {&sphereX, &sphereQ, &sphereRhs}) v->assignZero(n * kStride, stream);
  bodyVelocityPredictor.assignZero(unknowns, stream);
  bodySpinPredictor.assignZero(unknowns, stream);
}

void CudaBackend::download(SimulationState& state) {
  Impl& d = *impl_;
  d.makeCurrent();
  cudaStream_t s = d.stream;
  const std::vector<Vec3> position = d.position.download(s);
  const std::vector<Vec6> velocity = d.lastVelocity.download(s);
  state.position.resize(d.n);
  state.velocity.resize(d.n);
  for (std::size_t p = 0; p < d.n; ++p) {
    state.position[d.order[p]] = position[p];
    state.velocity[d.order[p]] = velocity[p];
  }
  state.box = d.box;
  state.bonds.clear();
  if (d.dimers()) {
    const auto bi = d.bondI.download(s), bj = d.bondJ.download(s);
    const auto rest = d.bondRest.download(s);
    const auto xiT = d.bondXiT.download(s), xiA = d.bondXiA.download(s);
    for (std::size_t b = 0; b < bi.size(); ++b)
      state.bonds.push_back({d.order[bi[b]], d.order[bj[b]], rest[b], xiT[b], xiA[b]});
  }
  state.contacts.clear();
  if (!d.params.contact) return;
  const auto i = d.pairI.download(s), j = d.pairJ.download(s);
  const auto f = d.flags.download(s);
  const auto xi = d.frictional() ? d.stretch.download(s) : std::vector<Vec3>{};
  const auto xr = d.rolls() ? d.rollStretch.download(s) : std::vector<Vec3>{};
  std::vector<ContactRecord> stored;
  for (std::size_t k = 0; k < i.size(); ++k)
    if (f[k] & InContact)
      stored.push_back({i[k], j[k], d.frictional() ? xi[k] : Vec3{}, (f[k] & Sticking) != 0,
                        d.rolls() ? xr[k] : Vec3{}});
  state.contacts = renumberContacts(std::move(stored), d.order);
}

std::size_t CudaBackend::slot(std::size_t p) const { return impl_->slot[p]; }

std::vector<double> CudaBackend::readVector(SolverVector v) const {
  return impl_->vectors[static_cast<int>(v)].download(impl_->stream);
}

void CudaBackend::writeVector(SolverVector v, const std::vector<double>& values) {
  Impl& d = *impl_;
  if (values.size() != d.unknowns * kStride)
    throw std::invalid_argument("CudaBackend::writeVector: " + std::to_string(values.size()) +
                                " values, expected " + std::to_string(d.unknowns * kStride));
  d.vec(v).upload(values, d.stream);
  d.sync();
}

ListedPairs CudaBackend::listedPairs() const {
  ListedPairs list;
  list.i = impl_->pairI.download(impl_->stream);
  list.j = impl_->pairJ.download(impl_->stream);
  list.gap = impl_->gap.download(impl_->stream);
  list.flags = impl_->flags.download(impl_->stream);
  return list;
}

// ---------------------------------------------------------------------------------------------
// Pairs

void CudaBackend::Impl::rebuildPairList() {
  Timer timer;
  // The new list is built in the spare arrays, which hold the list before the last (their
  // allocations kept, so that a rebuild allocates nothing), then swapped in.
  DeviceBuffer<std::uint32_t> &freshI = spare.i, &freshJ = spare.j, &freshStart = spare.start;
  freshI.renew(0);
  freshJ.renew(0);
  freshStart.renew(0);
  buildPairList(position.data(), radius.data(), partner.data(), n, box, params.interactionRange(),
                params.skin, maxRadius, neighbourScratch, freshI, freshJ, freshStart, ws);
  const std::size_t count = freshI.size();
  DeviceBuffer<std::uint8_t>& freshFlags = spare.flags;
  DeviceBuffer<Vec3> &freshStretch = spare.stretch, &freshRollStretch = spare.rollStretch;
  freshFlags.renew(count);
  freshStretch.renew(frictional() ? count : 0);
  freshRollStretch.renew(rolls() ? count : 0);
  freshFlags.assignZero(count, stream);
  if (frictional()) freshStretch.assignZero(count, stream);
  if (rolls()) freshRollStretch.assignZero(count, stream);
  // Contact history survives the rebuild: each new key (i, j) is looked up in the old list.
  if (params.contact)
    mergeContactHistory(freshI.data(), freshJ.data(), count, pairI.data(), pairJ.data(),
                        flags.data(), frictional() ? stretch.data() : nullptr, pairI.size(),
                        freshFlags.data(), frictional() ? freshStretch.data() : nullptr, stream);
  if (params.contact && rolls())  // the same lookup for the rolling stretches (flags rewritten alike)
    mergeContactHistory(freshI.data(), freshJ.data(), count, pairI.data(), pairJ.data(),
                        flags.data(), rollStretch.data(), pairI.size(), freshFlags.data(),
                        freshRollStretch.data(), stream);
  pairI.swap(freshI);
  pairJ.swap(freshJ);
  pairStart.swap(freshStart);
  flags.swap(freshFlags);
  stretch.swap(freshStretch);
  rollStretch.swap(freshRollStretch);
  separation.resize(count);  // filled by computeGeometry, which always follows
  gap.resize(count);
  if (frictional()) {
    ratePredictor.assignZero(count, stream);
    rateCorrector.assignZero(count, stream);
  }
  if (rolls()) {
    rollRatePredictor.assignZero(count, stream);
    rollRateCorrector.assignZero(count, stream);
  }
  buildVerletRows(pairI.data(), pairJ.data(), pairStart.data(), count, n, neighbourScratch,
                  rowStart, rowPairs, ws);
  displacementSinceBuild.assignZero(n, stream);
  strainSinceBuild = 0;
  listValid = true;
  tally("neighbour_search", stop(timer));
}

void CudaBackend::Impl::updatePairs(bool allowRebuild) {
  bool rebuild = !listValid;
  if (!rebuild && allowRebuild) {
    const double maxDisplacement = maxNorm(displacementSinceBuild.data(), n, ws);
    const double amax = n ? maxRadius : 1.0;
    const double reach = 2 * amax * (1 + 0.5 * params.interactionRange()) + params.skin;
    // Margin for the moves of the next step, which are of order epsilon.
    rebuild = 2 * maxDisplacement + strainSinceBuild * reach > 0.9 * params.skin;
  }
  if (rebuild) rebuildPairList();
  Timer timer;
  computeGeometry(particles(), box, pairI.data(), pairJ.data(), pairI.size(), separation.data(),
                  gap.data(), stream);
  {
    Timer contactTimer;
    updateContacts(particles(), pairView(), params, frictional(), flags.data(),
                   frictional() ? stretch.data() : nullptr, stream,
                   rolls() ? rollStretch.data() : nullptr);
    if (frictional()) tallyEffect("friction", stop(contactTimer));
  }
  if (dimers()) bondGeometry(particles(), box, bondView(), bondVector.data(), stream);
  if (rigid()) bodyArms(bodyView(), position.data(), box, arm.data(), stream);
  blocksFresh = false;
  operatorCounts = buildOperatorRows(pairView(), n, operatorScratch, operatorPairs, operatorStart, operatorRows, ws);
  tally("pair_geometry", stop(timer));
}

void CudaBackend::updatePairs(bool allowRebuild) { impl_->updatePairs(allowRebuild); }

PairStatistics CudaBackend::pairStatistics() {
  Impl& d = *impl_;
  PairStatistics s = cuda::pairStatistics(d.pairView(), d.params.contactLaw.mu, d.ws);
  s.bonds = static_cast<int>(d.bondI.size());
  if (d.dimers()) s.maxBondStretch = bondMaxStretch(d.bondView(), d.ws);
  return s;
}

// ---------------------------------------------------------------------------------------------
// Right-hand sides (§9.1): column 0 = R_FE:E^ - R^C U^inf (gamma_dot = 1), column 1 = springs
// and repulsion; one pass per effect.

void CudaBackend::computeRhs() {
  Impl& d = *impl_;
  Timer timer;
  // Rigid dimers: the particles' right-hand sides first, then projected on the bodies.
  DeviceBuffer<double>& target = d.rigid() ? d.sphereRhs : d.vec(SolverVector::B);
  target.assignZero(d.n * kStride, d.stream);
  double* B = target.data();
  const ParticleView pt = d.particles();
  const PairView pv = d.pairView();
  if (d.params.lubrication) {
    Timer t;
    rhsLubrication(pt, pv, d.params, B, d.stream);
    d.tallyEffect("lubrication", d.stop(t));
  }
  if (d.params.contact) {
    Timer t;
    rhsContact(pt, pv, d.params, B, d.stream);
    d.tallyEffect("contact", d.stop(t));
  }
  if (d.params.repulsion) {
    Timer t;
    rhsRepulsion(pt, pv, d.params, B, d.stream);
    d.tallyEffect("repulsion", d.stop(t));
  }
  if (d.rolls()) {
    Timer t;
    rhsRolling(pt, pv, d.params, B, d.stream);
    d.tallyEffect("rolling", d.stop(t));
  }
  if (d.params.cohesion) {
    Timer t;
    rhsCohesion(pt, pv, d.params, B, d.stream);
    d.tallyEffect("cohesion", d.stop(t));
  }
  if (d.dimers() && !d.rigid()) {
    Timer t;
    bondRhs(d.bondView(), d.params, d.bondDashpots(), B, d.stream);
    d.tallyEffect("bond", d.stop(t));
  }
  if (d.rigid()) {  // Pi^T (B + R e): R e needs the operator of this configuration
    d.computeStoredBlocks();
    projectedStrainRhs(pt, pv, d.operatorView(), d.box, d.params, d.bodyView(), d.sphereRhs.data(),
                       d.vec(SolverVector::B).data(), d.stream);
  }
  d.tally("rhs", d.stop(timer));
}

// ---------------------------------------------------------------------------------------------
// Resistance operator (§4.1)

void CudaBackend::prepareOperator() {
  Impl& d = *impl_;
  Timer timer;
  const bool stored = d.params.storedResistance;
  d.computeStoredBlocks();
  const int per = d.params.blockJacobi ? 36 : 6;
  d.preconditioner.resize(d.unknowns * per);
  if (d.rigid()) {  // the members' blocks (without the bond dashpots, as the CPU), projected
    OperatorView withoutBonds = d.operatorView();
    withoutBonds.bondOf = nullptr;
    bodyPreconditioner(d.particles(), d.pairView(), withoutBonds, d.box, d.params, d.bodyView(),
                       d.preconditioner.data(), d.stream);
  } else {
    computePreconditioner(d.particles(), d.pairView(), d.operatorView(), d.box, d.params,
                          d.preconditioner.data(), d.stream);
  }
  // Storage per effect (peak), for the summary: the CPU's accounting.
  PairStorage storage;
  storage.lubricatedBlocks = static_cast<std::int64_t>(d.operatorCounts.lubricated);
  storage.contactBlocks = static_cast<std::int64_t>(d.operatorCounts.contacts);
  storage.blockBytes =
      !stored ? 0 : d.params.mixedPrecision ? sizeof(PairResistanceF) : sizeof(lubrication::PairResistance);
  storage.contactStateBytes = static_cast<std::int64_t>(d.savedFlags.capacity());
  storage.frictionBytes = static_cast<std::int64_t>(
      (d.stretch.capacity() + d.savedStretch.capacity() + d.ratePredictor.capacity() +
       d.rateCorrector.capacity()) *
      sizeof(Vec3));
  storage.rollingBytes = static_cast<std::int64_t>(
      (d.rollStretch.capacity() + d.savedRollStretch.capacity() + d.rollRatePredictor.capacity() +
       d.rollRateCorrector.capacity()) *
      sizeof(Vec3));
  recordPairStorage(d.counters, d.params, d.frictional(), storage);
  d.tally("prepare_operator", d.stop(timer));
}

// Stored mode: one block per operator pair, once per geometry.
void CudaBackend::Impl::computeStoredBlocks() {
  if (blocksFresh || !params.storedResistance) return;
  if (params.mixedPrecision) {
    blocksF.resize(operatorCounts.blocks);
    computeBlocks(particles(), pairView(), box, params, operatorPairs.data(), operatorCounts.blocks,
                  nullptr, blocksF.data(), stream);
  } else {
    blocks.resize(operatorCounts.blocks);
    computeBlocks(particles(), pairView(), box, params, operatorPairs.data(), operatorCounts.blocks,
                  blocks.data(), nullptr, stream);
  }
  blocksFresh = true;
}

void CudaBackend::applyResistance(SolverVector in, SolverVector out) {
  Impl& d = *impl_;
  Timer timer;
  if (d.rigid()) {  // R projected on rigid motions
    applyProjected(d.particles(), d.pairView(), d.operatorView(), d.box, d.params, d.bodyView(),
                   d.vec(in).data(), d.vec(out).data(), d.stream);
  } else {
    d.applySpheres(d.vec(in).data(), d.vec(out).data());
  }
  d.tally("resistance_apply", d.stop(timer));
}

PerColumn CudaBackend::dot(SolverVector a, SolverVector b) {
  Impl& d = *impl_;
  return dotColumns(d.unknowns, d.vec(a).data(), d.vec(b).data(), d.ws);
}

void CudaBackend::zero(SolverVector v) {
  Impl& d = *impl_;
  d.vec(v).assignZero(d.unknowns * kStride, d.stream);
}

void CudaBackend::scale(SolverVector v, const PerColumn& factor) {
  Impl& d = *impl_;
  scaleColumns(d.unknowns, d.vec(v).data(), factor, d.stream);
}

PerColumn CudaBackend::startResidual() {
  Impl& d = *impl_;
  Timer timer;
  double* R = d.vec(SolverVector::R).data();
  double* Z = d.vec(SolverVector::Z).data();
  subtract(d.unknowns, d.vec(SolverVector::B).data(), d.vec(SolverVector::Q).data(), R, d.stream);
  applyPreconditioner(d.unknowns, d.params.blockJacobi, d.preconditioner.data(), R, Z, d.stream);
  d.vec(SolverVector::P).copyFrom(d.vec(SolverVector::Z), d.stream);
  const PerColumn rz = dotColumns(d.unknowns, R, Z, d.ws);
  d.tally("cg_vector", d.stop(timer));
  return rz;
}

std::array<PerColumn, 2> CudaBackend::updateIterate(const PerColumn& alpha) {
  Impl& d = *impl_;
  Timer timer;
  double* R = d.vec(SolverVector::R).data();
  double* Z = d.vec(SolverVector::Z).data();
  advanceIterate(d.unknowns, alpha, d.vec(SolverVector::P).data(), d.vec(SolverVector::Q).data(),
                 d.vec(SolverVector::X).data(), R, d.stream);
  applyPreconditioner(d.unknowns, d.params.blockJacobi, d.preconditioner.data(), R, Z, d.stream);
  const std::array<PerColumn, 2> sums = residualNorms(d.unknowns, R, Z, d.ws);
  d.tally("cg_vector", d.stop(timer));
  return sums;
}

void CudaBackend::updateDirection(const PerColumn& beta) {
  Impl& d = *impl_;
  Timer timer;
  cuda::updateDirection(d.unknowns, beta, d.vec(SolverVector::Z).data(), d.vec(SolverVector::P).data(),
                        d.stream);
  d.tally("cg_vector", d.stop(timer));
}

void CudaBackend::setDeviceLoop(bool on) { impl_->deviceLoop = on; }
void CudaBackend::setPhaseTiming(bool on) { impl_->phaseTiming = on; }
void CudaBackend::setCgGraph(bool on) { impl_->cgGraph = on; }
void CudaBackend::setCgClusterLimit(std::size_t particles) { impl_->cgClusterLimit = particles; }
void CudaBackend::setCgClusterShape(unsigned threads, unsigned maxBlocks, std::size_t particlesPerBlock) {
  if (threads != 128 && threads != 256 && threads != 512)
    throw std::invalid_argument("cluster CG: threads per block = " + std::to_string(threads) +
                                ": allowed are 128, 256, 512");
  if (maxBlocks < 1 || maxBlocks > 8)
    throw std::invalid_argument("cluster CG: most blocks = " + std::to_string(maxBlocks) +
                                ": allowed are 1 to 8 (the portable cluster size)");
  if (particlesPerBlock < 1)
    throw std::invalid_argument("cluster CG: particles per block = 0: must be at least 1");
  impl_->clusterShape = ClusterShape{threads, maxBlocks, particlesPerBlock};
}

bool CudaBackend::usesClusterCg() const {
  const Impl& d = *impl_;
  return d.deviceLoop && d.clusterSupported && d.n > 0 && d.n <= d.cgClusterLimit &&
         clusterCgFits(d.n, d.clusterShape, d.rigid() ? d.unknowns : 0);
}

// The solve of up to a few thousand particles: one launch, one read-back.
void CudaBackend::Impl::clusterSolve(const CgOptions& options, CgResult& result) {
  Timer timer;
  cgHistory.resize(2 * (static_cast<std::size_t>(std::max(options.maxIterations, 0)) + 1));
  historyHost.reserve(cgHistory.size() * sizeof(double));
  using V = SolverVector;
  const CgVectors v{vec(V::X).data(), vec(V::R).data(), vec(V::Z).data(),
                    vec(V::P).data(), vec(V::Q).data(), cgHistory.data()};
  const CgSetup setup{limitsOf(options), options.warmStart};
  const BodyProjection projection{bodyView()};
  clusterConjugateGradient(particles(), pairView(), operatorView(), box, params,
                           preconditioner.data(), vec(V::B).data(), v, setup, clusterShape,
                           cgControl.data(), stream, rigid() ? &projection : nullptr);
  DENSUS_CUDA_CHECK(cudaMemcpyAsync(cgHost, cgControl.data(), sizeof(CgControl),
                                    cudaMemcpyDeviceToHost, stream));
  finishCg(result);
  tally("cg_loop", timer.seconds());
}

// CgResult from the device's CgControl (copied to cgHost, on the stream) and history.
void CudaBackend::Impl::finishCg(CgResult& result) {
  sync();
  const CgControl& c = *cgHost;
  const std::size_t values = 2 * (static_cast<std::size_t>(c.iterations) + 1);
  double* history = static_cast<double*>(historyHost.reserve(values * sizeof(double)));
  DENSUS_CUDA_CHECK(cudaMemcpyAsync(history, cgHistory.data(), values * sizeof(double),
                                    cudaMemcpyDeviceToHost, stream));
  sync();
  lastCgIterations = c.iterations;
  std::vector<PerColumn> residuals;
  for (std::size_t k = 0; k + 1 < values; k += 2) residuals.push_back(PerColumn{history[k], history[k + 1]});
  result = cgResult(c, std::move(residuals));
}

bool CudaBackend::runConjugateGradient(const CgOptions& options, CgResult& result) {
  Impl& d = *impl_;
  if (!d.deviceLoop) return false;
  if (usesClusterCg()) {
    d.clusterSolve(options, result);
    return true;
  }
  using V = SolverVector;
  // The set-up through this backend's vector operations (a few host reductions per solve).
  CgControl& c = *d.cgHost;
  c = startConjugateGradient(*this, options);
  Timer timer;
  const PerColumn first{relativeResidual(c, 0), relativeResidual(c, 1)};
  d.cgHistory.resize(2 * (static_cast<std::size_t>(std::max(options.maxIterations, 0)) + 1));
  double* firstHost = static_cast<double*>(d.historyHost.reserve(d.cgHistory.size() * sizeof(double)));
  firstHost[0] = first[0];
  firstHost[1] = first[1];
  DENSUS_CUDA_CHECK(cudaMemcpyAsync(d.cgHistory.data(), firstHost, 2 * sizeof(double),
                                    cudaMemcpyHostToDevice, d.stream));
  DENSUS_CUDA_CHECK(cudaMemcpyAsync(d.cgControl.data(), d.cgHost, sizeof(CgControl),
                                    cudaMemcpyHostToDevice, d.stream));
  const CgVectors v{d.vec(V::X).data(), d.vec(V::R).data(), d.vec(V::Z).data(),
                    d.vec(V::P).data(), d.vec(V::Q).data(), d.cgHistory.data()};
  // Read the state back after about as many iterations as the last solve took, then every few:
  // iterations launched after the loop's end are no-ops, so this choice changes only the cost.
  int chunk = std::max(1, (3 * d.lastCgIterations) / 4);
  const bool graph = d.cgGraph && c.active && !detail::syncEveryKernel();
  if (graph) d.captureCgIterations(v);
  while (c.active) {
    if (graph) {
      for (int k = 0; k < chunk; k += Impl::kGraphIterations)
        DENSUS_CUDA_CHECK(cudaGraphLaunch(d.cgGraphExec, d.stream));
    } else {
      for (int k = 0; k < chunk; ++k) d.deviceCgIteration(v);
    }
    DENSUS_CUDA_CHECK(cudaMemcpyAsync(d.cgHost, d.cgControl.data(), sizeof(CgControl),
                                      cudaMemcpyDeviceToHost, d.stream));
    d.sync();
    chunk = 4;
  }
  d.finishCg(result);
  d.tally("cg_loop", timer.seconds());
  return true;
}

// ---------------------------------------------------------------------------------------------
// Stresslets (§4.6, §8, §9.2)

StressSplit CudaBackend::stresslets() {
  Impl& d = *impl_;
  Timer timer;
  const double* X = d.particleSolution();
  const StressSums s = stressletSums(d.particles(), d.pairView(), d.params, X, d.ws);
  StressSplit split = pairStressSplit(s, d.box.L);
  const double inverseVolume = 1.0 / (d.box.L * d.box.L * d.box.L);
  if (d.rigid()) {  // the internal bond force f = R V - B on each body's first member
    d.applySpheres(X, d.sphereQ.data());
    const auto bond = rigidBondVirials(d.bodyView(), d.sphereQ.data(), d.sphereRhs.data(),
                                       d.params.dimerStressDoubleCount, d.ws);
    split.prop.bond = inverseVolume * bond[0];
    split.indep.bond = inverseVolume * bond[1];
  } else if (d.dimers()) {
    const auto bond = bondVirials(d.bondView(), d.params, d.bondDashpots(),
                                  d.vec(SolverVector::X).data(), d.ws);
    split.prop.bond = inverseVolume * bond[0];
    split.indep.bond = inverseVolume * bond[1];
  }
  d.tally("stresslets", d.stop(timer));
  return split;
}

// ---------------------------------------------------------------------------------------------
// Time stepping (§10)

double CudaBackend::maxVelocity(double gammaDot) {
  Impl& d = *impl_;
  d.velocityWork.resize(d.n);
  d.currentVelocities(gammaDot, d.velocityWork.data());
  const double pairs = cuda::maxVelocity(d.particles(), d.pairView(), d.velocityWork.data(),
                                         gammaDot, d.params.interactionRange(), d.frictional(), d.ws,
                                         d.rolls());
  if (!d.dimers() || d.rigid()) return pairs;
  return std::max(pairs, bondMaxVelocity(d.bondView(), d.velocityWork.data(), gammaDot, d.ws));
}

void CudaBackend::beginStep() {
  Impl& d = *impl_;
  d.makeCurrent();
  d.eachStepState([&](auto& saved, auto& current) { saved.copyFrom(current, d.stream); });
  d.savedBox = d.box;
}

void CudaBackend::predictorMove(double gammaDot, double dt, double shiftDisplacement) {
  Impl& d = *impl_;
  Timer timer;
  d.velocityPredictor.resize(d.n);
  d.currentVelocities(gammaDot, d.velocityPredictor.data());
  d.displacementPredictor.resize(d.n);
  if (d.frictional()) {
    // Rates at the saved geometry (separation is that of the step's start).
    slidingRates(d.particles(), d.pairView(), d.velocityPredictor.data(), gammaDot,
                 d.ratePredictor.data(), d.stream);
    predictorStretch(d.pairI.size(), d.flags.data(), d.savedStretch.data(), d.ratePredictor.data(),
                     dt, d.stretch.data(), d.stream);
  }
  if (d.rolls()) {
    rollingRates(d.particles(), d.pairView(), d.velocityPredictor.data(), d.rollRatePredictor.data(),
                 d.stream);
    predictorStretch(d.pairI.size(), d.flags.data(), d.savedRollStretch.data(),
                     d.rollRatePredictor.data(), dt, d.rollStretch.data(), d.stream);
  }
  if (d.dimers() && !d.rigid()) {  // rates at the saved bond geometry
    bondRates(d.bondView(), d.velocityPredictor.data(), gammaDot, d.bondRateT[0].data(),
              d.bondRateA[0].data(), d.stream);
    bondPredictorStretch(d.bondI.size(), d.savedXiT.data(), d.savedXiA.data(),
                         d.bondRateT[0].data(), d.bondRateA[0].data(), dt, d.bondXiT.data(),
                         d.bondXiA.data(), d.stream);
  }
  d.box = d.savedBox;
  d.box.advanceShift(shiftDisplacement);
  predictorParticles(d.n, d.velocityPredictor.data(), d.savedPosition.data(), gammaDot, dt, d.box,
                     d.displacementPredictor.data(), d.position.data(), d.stream);
  if (d.rigid())
    moveBodies(d.bodyView(), d.vec(SolverVector::X).data(), d.savedPosition.data(), d.savedBox,
               d.box, gammaDot, dt, true, d.bodyVelocityPredictor.data(),
               d.bodySpinPredictor.data(), d.position.data(), d.stream);
  d.tally("move", d.stop(timer));
}

void CudaBackend::correctorMove(double gammaDot, double dt, double shiftDisplacement) {
  Impl& d = *impl_;
  Timer timer;
  d.velocityWork.resize(d.n);
  const Vec6* V = d.velocityWork.data();
  d.currentVelocities(gammaDot, d.velocityWork.data());
  if (d.frictional())  // rates at the predictor geometry
    slidingRates(d.particles(), d.pairView(), V, gammaDot, d.rateCorrector.data(), d.stream);
  if (d.rolls()) {  // before the flags are restored: they tell whether the contact held
    rollingRates(d.particles(), d.pairView(), V, d.rollRateCorrector.data(), d.stream);
    correctorRolling(d.pairI.size(), d.flags.data(), d.savedFlags.data(), d.savedRollStretch.data(),
                     d.rollRatePredictor.data(), d.rollRateCorrector.data(), dt,
                     d.rollStretch.data(), d.stream);
  }
  if (d.params.contact)
    correctorContacts(d.pairI.size(), d.flags.data(), d.savedFlags.data(), d.frictional(),
                      d.savedStretch.data(), d.ratePredictor.data(), d.rateCorrector.data(), dt,
                      d.stretch.data(), d.stream);
  if (d.dimers() && !d.rigid()) {  // Heun: the average of the predictor and corrector rates (§10.1)
    bondRates(d.bondView(), V, gammaDot, d.bondRateT[1].data(), d.bondRateA[1].data(), d.stream);
    bondCorrectorStretch(d.bondI.size(), d.savedXiT.data(), d.savedXiA.data(),
                         d.bondRateT[0].data(), d.bondRateA[0].data(), d.bondRateT[1].data(),
                         d.bondRateA[1].data(), dt, d.bondXiT.data(), d.bondXiA.data(), d.stream);
  }
  d.box = d.savedBox;
  d.box.advanceShift(shiftDisplacement);
  correctorParticles(d.n, V, d.velocityPredictor.data(), d.savedPosition.data(),
                     d.displacementPredictor.data(), gammaDot, dt, d.box, d.position.data(),
                     d.displacementSinceBuild.data(), d.stream);
  if (d.rigid())
    moveBodies(d.bodyView(), d.vec(SolverVector::X).data(), d.savedPosition.data(), d.savedBox,
               d.box, gammaDot, dt, false, d.bodyVelocityPredictor.data(),
               d.bodySpinPredictor.data(), d.position.data(), d.stream);
  d.strainSinceBuild += std::fabs(shiftDisplacement) / d.box.L;
  d.lastVelocity.swap(d.velocityWork);  // lastVelocity = V
  d.lastGammaDot = gammaDot;
  d.tally("move", d.stop(timer));
}

// ---------------------------------------------------------------------------------------------
// Checkpoints and failed steps (as cpu_backend.cpp)

std::vector<double> CudaBackend::solution() {
  Impl& d = *impl_;
  const std::vector<double> X = d.vec(SolverVector::X).download(d.stream);
  std::vector<double> out(d.n * kStride, 0.0);
  auto copyRow = [&](std::size_t from, std::size_t particle) {
    std::copy(X.begin() + from * kStride, X.begin() + (from + 1) * kStride,
              out.begin() + d.order[particle] * kStride);
  };
  if (d.rigid()) {  // the body's values on each member, as the CPU's checkpoints
    for (std::size_t b = 0; b < d.bodyMembers.size(); ++b)
      for (int p : d.bodyMembers[b])
        if (p >= 0) copyRow(b, static_cast<std::size_t>(p));
  } else {
    for (std::size_t p = 0; p < d.n; ++p) copyRow(p, p);
  }
  return out;
}

void CudaBackend::setSolution(const std::vector<double>& x) {
  Impl& d = *impl_;
  if (x.empty()) return;
  if (x.size() != d.n * kStride)
    throw std::invalid_argument("setSolution: expected " + std::to_string(d.n * kStride) + " values");
  std::vector<double> X(d.unknowns * kStride);
  auto copyRow = [&](std::size_t particle, std::size_t to) {
    const auto from = x.begin() + d.order[particle] * kStride;
    std::copy(from, from + kStride, X.begin() + to * kStride);
  };
  if (d.rigid()) {
    for (std::size_t b = 0; b < d.bodyMembers.size(); ++b)
      copyRow(static_cast<std::size_t>(d.bodyMembers[b][0]), b);
  } else {
    for (std::size_t p = 0; p < d.n; ++p) copyRow(p, p);
  }
  writeVector(SolverVector::X, X);
}

bool CudaBackend::revertStep() {
  Impl& d = *impl_;
  // No rebuild happens inside a step, so the saved per-pair arrays still match the list.
  if (d.savedPosition.size() != d.n || (d.params.contact && d.savedFlags.size() != d.pairI.size()))
    return false;
  d.eachStepState([&](auto& saved, auto& current) { current.copyFrom(saved, d.stream); });
  d.box = d.savedBox;
  computeGeometry(d.particles(), d.box, d.pairI.data(), d.pairJ.data(), d.pairI.size(),
                  d.separation.data(), d.gap.data(), d.stream);
  if (!d.params.contact)  // only the lubrication and repulsion flags
    updateContacts(d.particles(), d.pairView(), d.params, false, d.flags.data(), nullptr, d.stream);
  if (d.dimers()) bondGeometry(d.particles(), d.box, d.bondView(), d.bondVector.data(), d.stream);
  if (d.rigid()) bodyArms(d.bodyView(), d.position.data(), d.box, d.arm.data(), d.stream);
  d.blocksFresh = false;
  d.operatorCounts =
      buildOperatorRows(d.pairView(), d.n, d.operatorScratch, d.operatorPairs, d.operatorStart, d.operatorRows, d.ws);
  d.sync();
  return true;
}

}  // namespace densus::cuda
