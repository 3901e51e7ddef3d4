#include "device_memory.hpp"

#include <cuda_runtime.h>

#include <cstdio>

#include "device_support.cuh"

namespace densus::cuda {

std::string deviceMemoryFullMessage(double requestedBytes, double freeBytes, double totalBytes, int device,
                                    const std::string& deviceName) {
  char text[640];
  const std::string card = "device " + std::to_string(device) + (deviceName.empty() ? "" : " (" + deviceName + ")");
  if (freeBytes >= 0 && totalBytes > 0)
    std::snprintf(text, sizeof text, "GPU out of memory: %.3g GB more were asked of %s, which had %.3g of %.3g GB free",
                  requestedBytes / 1e9, card.c_str(), freeBytes / 1e9, totalBytes / 1e9);
  else
    std::snprintf(text, sizeof text, "GPU out of memory: %.3g GB more were asked of %s", requestedBytes / 1e9,
                  card.c_str());
  return std::string(text) +
         "; run fewer particles, or fewer runs on one GPU (densus sweep --runs-per-gpu N; other processes on "
         "the card hold memory too: nvidia-smi), or use a card with more memory";
}

void allocateAndFree(std::size_t bytes) { detail::DeviceBuffer<char> buffer(bytes); }

namespace detail {

void throwDeviceMemoryFull(std::size_t requestedBytes) {
  cudaGetLastError();  // clear the failed allocation's error, so that later calls are not blamed
  int device = 0;
  std::size_t freeBytes = 0, totalBytes = 0;
  cudaDeviceProp prop{};
  const bool known = cudaGetDevice(&device) == cudaSuccess && cudaMemGetInfo(&freeBytes, &totalBytes) == cudaSuccess;
  const bool named = cudaGetDeviceProperties(&prop, device) == cudaSuccess;
  cudaGetLastError();
  throw std::runtime_error(deviceMemoryFullMessage(static_cast<double>(requestedBytes),
                                                   known ? static_cast<double>(freeBytes) : -1.0,
                                                   known ? static_cast<double>(totalBytes) : -1.0, device,
                                                   named ? prop.name : ""));
}

}  // namespace detail
}  // namespace densus::cuda
