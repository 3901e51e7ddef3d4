cmake_minimum_required(VERSION 3.22)
project(densus VERSION 0.1.0 LANGUAGES C CXX)

option(DENSUS_CUDA "Build the CUDA backend" OFF)
option(DENSUS_TESTS "Build the tests" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(tomlplusplus 3 REQUIRED)
find_package(CLI11 2 REQUIRED CONFIG)

set(DENSUS_WARNINGS -Wall -Wextra -Wpedantic)

# Layers, each a target that links only the ones below it:
#   densus_physics  header-only pair formulas, vectors, the box (src/physics)
#   densus_core     scene, time loop, solver, output; knows backends only through core/backend.hpp
#   densus_cpu      the CPU backend (src/backends/cpu)
#   densus_cuda     the CUDA backend (src/backends/cuda, DENSUS_CUDA=ON)
#   densus_backends the registry: the built backends and what each can run
#   densus_app      the command line's parts: sweeps, progress line, messages naming options
#   densus          the executable
add_library(densus_physics INTERFACE)
target_include_directories(densus_physics INTERFACE ${PROJECT_SOURCE_DIR}/src)

file(GLOB_RECURSE DENSUS_CORE_SOURCES CONFIGURE_DEPENDS src/core/*.cpp)
add_library(densus_core STATIC ${DENSUS_CORE_SOURCES})
target_include_directories(densus_core PUBLIC src ${HDF5_INCLUDE_DIRS})
target_link_libraries(densus_core PUBLIC densus_physics OpenMP::OpenMP_CXX Eigen3::Eigen ${HDF5_C_LIBRARIES}
                      nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(densus_core PRIVATE ${DENSUS_WARNINGS})
target_compile_definitions(densus_core PUBLIC DENSUS_VERSION="${PROJECT_VERSION}"
                           TOML_EXCEPTIONS=1)
# The source revision a binary was built from (summary.json, `densus version`), rewritten at
# every build only when it changes.
set(DENSUS_REVISION_HEADER ${PROJECT_BINARY_DIR}/generated/densus/source_revision.hpp)
add_custom_target(densus_source_revision
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${DENSUS_REVISION_HEADER}
          -P ${PROJECT_SOURCE_DIR}/cmake/source_revision.cmake
  BYPRODUCTS ${DENSUS_REVISION_HEADER} VERBATIM)
add_dependencies(densus_core densus_source_revision)
target_include_directories(densus_core PUBLIC ${PROJECT_BINARY_DIR}/generated)

file(GLOB_RECURSE DENSUS_CPU_SOURCES CONFIGURE_DEPENDS src/backends/cpu/*.cpp)
add_library(densus_cpu STATIC ${DENSUS_CPU_SOURCES})
target_link_libraries(densus_cpu PUBLIC densus_core Threads::Threads)
target_compile_options(densus_cpu PRIVATE ${DENSUS_WARNINGS})

add_library(densus_backends STATIC src/backends/registry.cpp)
target_link_libraries(densus_backends PUBLIC densus_core densus_cpu)
target_compile_options(densus_backends PRIVATE ${DENSUS_WARNINGS})

if(DENSUS_CUDA)
  # Hopper (sm_90) machine code plus PTX that later GPUs can compile.
  set(CMAKE_CUDA_ARCHITECTURES "90-real;90-virtual")
  enable_language(CUDA)
  set(CMAKE_CUDA_STANDARD 17)
  set(CMAKE_CUDA_STANDARD_REQUIRED ON)
  find_package(CUDAToolkit REQUIRED)
  option(DENSUS_CUDA_FMAD "CUDA backend: let nvcc contract a*b+c into FMA (faster, round-off differs from the CPU)" OFF)
  file(GLOB_RECURSE DENSUS_CUDA_SOURCES CONFIGURE_DEPENDS src/backends/cuda/*.cu src/backends/cuda/*.cpp)
  if(DENSUS_CUDA_SOURCES)
    add_library(densus_cuda STATIC ${DENSUS_CUDA_SOURCES})
    target_link_libraries(densus_cuda PUBLIC densus_core CUDA::cudart)
    set_target_properties(densus_cuda PROPERTIES CUDA_ARCHITECTURES "90-real;90-virtual")
    # Without FMA contraction the kernels round like the CPU build (x86-64, no FMA), so pair
    # lists, flags and gathers agree bitwise except where device log/exp differ by an ulp.
    target_compile_options(densus_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-O3>)
    if(NOT DENSUS_CUDA_FMAD)
      target_compile_options(densus_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
    endif()
    # What links the CUDA backend (the registry, tests, benchmarks) may name it.
    target_compile_definitions(densus_cuda INTERFACE DENSUS_HAVE_CUDA=1)
    target_link_libraries(densus_backends PUBLIC densus_cuda)
  else()
    message(WARNING "DENSUS_CUDA=ON but src/backends/cuda has no sources yet: CPU backend only")
  endif()
endif()

file(GLOB_RECURSE DENSUS_APP_SOURCES CONFIGURE_DEPENDS src/app/*.cpp)
add_library(densus_app STATIC ${DENSUS_APP_SOURCES})
target_link_libraries(densus_app PUBLIC densus_backends densus_core)
target_compile_options(densus_app PRIVATE ${DENSUS_WARNINGS})

add_executable(densus apps/densus/main.cpp)
target_link_libraries(densus PRIVATE densus_app CLI11::CLI11)
target_compile_options(densus PRIVATE ${DENSUS_WARNINGS})

# Benchmarks make their backends through the registry (and some name the backends directly).
file(GLOB DENSUS_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
foreach(src ${DENSUS_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE densus_backends)
endforeach()

if(DENSUS_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
