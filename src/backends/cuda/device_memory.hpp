#pragma once
// When the GPU's memory is full. cudaMalloc says only "out of memory" at a line of the backend;
// a user who meets it (too many particles for the card, or too many runs sharing it in a sweep)
// needs what was asked, what the card had free, and what to change. A plain C++ header: the
// message is tested without a GPU.
#include <cstddef>
#include <string>

namespace densus::cuda {

// "GPU out of memory: 1.6 GB more were asked of device 0 (NVIDIA H100), which had 0.21 of
// 79.6 GB free; ...". `freeBytes` and `totalBytes` < 0: not known (the query failed too).
std::string deviceMemoryFullMessage(double requestedBytes, double freeBytes, double totalBytes, int device,
                                    const std::string& deviceName);

// Allocates `bytes` on the current device and frees them, through the backend's own buffer:
// what a run that outgrows the card meets (tests).
void allocateAndFree(std::size_t bytes);

}  // namespace densus::cuda
