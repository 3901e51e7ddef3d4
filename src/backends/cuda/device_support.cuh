#pragma once
// Small host-side helpers of the CUDA backend: error checking, an owning device buffer with
// std::vector-like capacity rules (so the storage counters read like the CPU's), kernel launch,
// and wrappers of the CUB scan, sort and reduction calls with one reusable scratch buffer.
#include <cuda_runtime.h>
#include <atomic>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_reduce.cuh>
#include <cub/device/device_scan.cuh>
#include <stdexcept>
#include <string>
#include <thrust/iterator/counting_iterator.h>
#include <thrust/iterator/transform_iterator.h>
#include <utility>
#include <vector>

namespace densus::cuda::detail {

[[noreturn]] inline void throwCudaError(const char* call, cudaError_t error, const char* file,
                                        int line) {
  throw std::runtime_error(std::string("CUDA error: ") + call + " failed with " +
                           cudaGetErrorName(error) + " (" + cudaGetErrorString(error) + ") at " +
                           file + ":" + std::to_string(line));
}

// Throws std::runtime_error with deviceMemoryFullMessage (device_memory.hpp): the card's memory
// is full (a cudaMalloc of `requestedBytes` failed).
[[noreturn]] void throwDeviceMemoryFull(std::size_t requestedBytes);

}  // namespace densus::cuda::detail

// Every CUDA runtime call goes through this: an error becomes a std::runtime_error naming it.
#define DENSUS_CUDA_CHECK(call)                                                     \
  do {                                                                              \
    const cudaError_t densusError_ = (call);                                        \
    if (densusError_ != cudaSuccess)                                                \
      ::densus::cuda::detail::throwCudaError(#call, densusError_, __FILE__, __LINE__); \
  } while (0)

namespace densus::cuda::detail {

// DENSUS_CUDA_SYNC=1 synchronises after every kernel, so that an execution error is reported
// with the name of the kernel that caused it (debugging; off by default).
inline bool syncEveryKernel() {
  static const bool on = [] {
    const char* v = std::getenv("DENSUS_CUDA_SYNC");
    return v != nullptr && v[0] != '\0' && v[0] != '0';
  }();
  return on;
}

inline void checkLaunch(const char* kernel, cudaStream_t stream) {
  cudaError_t error = cudaGetLastError();
  if (error == cudaSuccess && syncEveryKernel()) error = cudaStreamSynchronize(stream);
  if (error != cudaSuccess)
    throw std::runtime_error(std::string("CUDA error: kernel ") + kernel + " failed with " +
                             cudaGetErrorName(error) + " (" + cudaGetErrorString(error) + ")");
}

constexpr unsigned kThreads = 256;

// One thread per item; every kernel takes the item count first and returns past it.
template <class... Params, class... Args>
void launch(const char* name, std::size_t count, cudaStream_t stream,
            void (*kernel)(std::size_t, Params...), Args&&... args) {
  if (count == 0) return;  // a grid of zero blocks is an error
  const std::size_t blocks = (count + kThreads - 1) / kThreads;
  kernel<<<static_cast<unsigned>(blocks), kThreads, 0, stream>>>(count, std::forward<Args>(args)...);
  checkLaunch(name, stream);
}

#define DENSUS_LAUNCH(kernel, count, stream, ...) \
  ::densus::cuda::detail::launch(#kernel, (count), (stream), kernel, __VA_ARGS__)

__device__ inline std::size_t threadIndex() {
  return static_cast<std::size_t>(blockIdx.x) * blockDim.x + threadIdx.x;
}

// Device allocations made by DeviceBuffer so far (all threads): cudaMalloc and the cudaFree that
// goes with it synchronise the whole device, so with several runs on one card a step that
// allocates stalls all of them; a test counts them over steps.
inline std::atomic<std::size_t>& deviceAllocationCount() {
  static std::atomic<std::size_t> count{0};
  return count;
}

// Owning cudaMalloc'ed array. capacity() follows std::vector's rules as used by the CPU
// backend (growing raises it to exactly the new size, shrinking keeps it, swap exchanges,
// renew(n) is a fresh vector of n), so the two backends report the same storage; the
// allocation underneath only grows, and always by a quarter more than asked, so that a step's
// pair arrays, whose length fluctuates by a few per cent, stop reallocating after their first
// allocation (headroom from the second growth on left 16 allocations in 1000 steady steps,
// each a device-wide stall).
template <class T>
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  explicit DeviceBuffer(std::size_t n) { resize(n); }
  ~DeviceBuffer() { release(); }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;
  DeviceBuffer(DeviceBuffer&& o) noexcept { swap(o); }
  DeviceBuffer& operator=(DeviceBuffer&& o) noexcept {
    if (this != &o) { release(); swap(o); }
    return *this;
  }
  void swap(DeviceBuffer& o) noexcept {
    std::swap(data_, o.data_);
    std::swap(size_, o.size_);
    std::swap(capacity_, o.capacity_);
    std::swap(allocated_, o.allocated_);
  }

  T* data() { return data_; }
  const T* data() const { return data_; }
  std::size_t size() const { return size_; }
  std::size_t capacity() const { return capacity_; }
  bool empty() const { return size_ == 0; }

  // New elements are not initialised (use assignZero for that).
  void resize(std::size_t n) {
    if (n > allocated_) allocate(n + n / 4);
    if (n > capacity_) capacity_ = n;
    size_ = n;
  }
  // As a newly made buffer of n elements (capacity n), in the allocation it already has.
  void renew(std::size_t n) {
    capacity_ = 0;
    resize(n);
  }
  void clear() { size_ = 0; }
  void release() {
    if (data_ != nullptr) cudaFree(data_);  // no throw from destructors
    data_ = nullptr;
    size_ = capacity_ = allocated_ = 0;
  }
  // All-zero bytes: 0.0 for doubles, {0, 0, 0} for Vec3, 0 for integers.
  void assignZero(std::size_t n, cudaStream_t stream) {
    resize(n);
    if (n) DENSUS_CUDA_CHECK(cudaMemsetAsync(data_, 0, n * sizeof(T), stream));
  }
  void upload(const std::vector<T>& host, cudaStream_t stream) {
    resize(host.size());
    if (!host.empty())
      DENSUS_CUDA_CHECK(cudaMemcpyAsync(data_, host.data(), host.size() * sizeof(T),
                                        cudaMemcpyHostToDevice, stream));
  }
  void copyFrom(const DeviceBuffer& other, cudaStream_t stream) {
    resize(other.size());
    if (size_)
      DENSUS_CUDA_CHECK(cudaMemcpyAsync(data_, other.data_, size_ * sizeof(T),
                                        cudaMemcpyDeviceToDevice, stream));
  }
  std::vector<T> download(cudaStream_t stream) const {
    std::vector<T> host(size_);
    if (size_) {
      DENSUS_CUDA_CHECK(cudaMemcpyAsync(host.data(), data_, size_ * sizeof(T),
                                        cudaMemcpyDeviceToHost, stream));
      DENSUS_CUDA_CHECK(cudaStreamSynchronize(stream));
    }
    return host;
  }
  T downloadAt(std::size_t index, cudaStream_t stream) const {
    T value{};
    DENSUS_CUDA_CHECK(cudaMemcpyAsync(&value, data_ + index, sizeof(T), cudaMemcpyDeviceToHost,
                                      stream));
    DENSUS_CUDA_CHECK(cudaStreamSynchronize(stream));
    return value;
  }

 private:
  // Contents are not kept: every caller rewrites what it resized.
  void allocate(std::size_t elements) {
    release();
    const cudaError_t error = cudaMalloc(reinterpret_cast<void**>(&data_), elements * sizeof(T));
    if (error != cudaSuccess) {
      data_ = nullptr;  // the buffer stays empty and releasable
      if (error == cudaErrorMemoryAllocation) throwDeviceMemoryFull(elements * sizeof(T));
      throwCudaError("cudaMalloc", error, __FILE__, __LINE__);
    }
    allocated_ = elements;
    ++deviceAllocationCount();
  }
  T* data_ = nullptr;
  std::size_t size_ = 0, capacity_ = 0, allocated_ = 0;
};

// Page-locked host memory, grown on demand (never shrunk). Read-backs go through it: a copy to
// pageable memory is staged by the driver, and with several backends in threads of one process
// those staged copies were where the runs waited for each other.
class PinnedBuffer {
 public:
  PinnedBuffer() = default;
  PinnedBuffer(const PinnedBuffer&) = delete;
  PinnedBuffer& operator=(const PinnedBuffer&) = delete;
  ~PinnedBuffer() {
    if (data_ != nullptr) cudaFreeHost(data_);
  }
  void* reserve(std::size_t bytes) {
    if (bytes > capacity_) {
      if (data_ != nullptr) cudaFreeHost(data_);
      data_ = nullptr;
      capacity_ = 0;
      DENSUS_CUDA_CHECK(cudaMallocHost(&data_, bytes));
      capacity_ = bytes;
    }
    return data_;
  }

 private:
  void* data_ = nullptr;
  std::size_t capacity_ = 0;
};

// value = device[0], through pinned staging, after the stream's earlier work.
template <class T>
T readBack(const T* device, PinnedBuffer& staging, cudaStream_t stream) {
  T* host = static_cast<T*>(staging.reserve(sizeof(T)));
  DENSUS_CUDA_CHECK(cudaMemcpyAsync(host, device, sizeof(T), cudaMemcpyDeviceToHost, stream));
  DENSUS_CUDA_CHECK(cudaStreamSynchronize(stream));
  return *host;
}

// Temporary storage of the CUB calls and their one-value results, reused across calls.
struct Workspace {
  cudaStream_t stream = nullptr;
  DeviceBuffer<unsigned char> temp;
  DeviceBuffer<unsigned char> result;
  PinnedBuffer staging;  // host side of one-value results

  void* tempFor(std::size_t bytes) {
    temp.resize(bytes > 0 ? bytes : 1);
    return temp.data();
  }
  template <class T>
  T* resultSlot() {
    result.resize(sizeof(T) > 256 ? sizeof(T) : 256);
    return reinterpret_cast<T*>(result.data());
  }
};

// out[k] = sum of in[0..k) for k < count (CUB exclusive scan; integers, so exact).
template <class T>
void exclusiveScan(const T* in, T* out, std::size_t count, Workspace& ws) {
  if (count == 0) return;
  std::size_t bytes = 0;
  DENSUS_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(nullptr, bytes, in, out, count, ws.stream));
  void* temp = ws.tempFor(bytes);
  DENSUS_CUDA_CHECK(cub::DeviceScan::ExclusiveSum(temp, bytes, in, out, count, ws.stream));
}

// Stable radix sort of (key, value) pairs on the low `bits` bits of the keys.
template <class K, class V>
void sortPairs(const K* keysIn, K* keysOut, const V* valuesIn, V* valuesOut, std::size_t count,
               int bits, Workspace& ws) {
  if (count == 0) return;
  std::size_t bytes = 0;
  DENSUS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(nullptr, bytes, keysIn, keysOut, valuesIn,
                                                    valuesOut, count, 0, bits, ws.stream));
  void* temp = ws.tempFor(bytes);
  DENSUS_CUDA_CHECK(cub::DeviceRadixSort::SortPairs(temp, bytes, keysIn, keysOut, valuesIn,
                                                    valuesOut, count, 0, bits, ws.stream));
}

// Reduction of item(0) ... item(count - 1) with op (CUB, run-to-run deterministic) into *out on
// the device, asynchronously (count > 0).
template <class T, class Item, class Op>
void transformReduceOnDevice(std::size_t count, Item item, Op op, T init, T* out, Workspace& ws) {
  auto in = thrust::make_transform_iterator(thrust::make_counting_iterator<std::size_t>(0), item);
  std::size_t bytes = 0;
  DENSUS_CUDA_CHECK(cub::DeviceReduce::Reduce(nullptr, bytes, in, out, count, op, init, ws.stream));
  void* temp = ws.tempFor(bytes);
  DENSUS_CUDA_CHECK(cub::DeviceReduce::Reduce(temp, bytes, in, out, count, op, init, ws.stream));
}

// The same reduction, to the host.
template <class T, class Item, class Op>
T transformReduce(std::size_t count, Item item, Op op, T init, Workspace& ws) {
  if (count == 0) return init;
  T* out = ws.resultSlot<T>();
  transformReduceOnDevice(count, item, op, init, out, ws);
  return readBack(out, ws.staging, ws.stream);
}

struct MaxOp {
  __host__ __device__ double operator()(double a, double b) const { return a < b ? b : a; }
};
struct SumOp {
  template <class T>
  __host__ __device__ T operator()(const T& a, const T& b) const { return a + b; }
};

// Number of bits needed for keys in [0, limit].
inline int keyBits(std::uint64_t limit) {
  int bits = 1;
  while (bits < 63 && (std::uint64_t{1} << bits) <= limit) ++bits;
  return bits;
}

}  // namespace densus::cuda::detail
