#pragma once
// Pair formulas are shared by the CPU loops and the CUDA kernels (PHYSICS.md is their spec).
#if defined(__CUDACC__)
#define DENSUS_HD __host__ __device__ inline
#else
#define DENSUS_HD inline
#endif
