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
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(tomlplusplus 3 REQUIRED)
find_package(CLI11 2 REQUIRED CONFIG)

set(DENSUS_WARNINGS -Wall -Wextra -Wpedantic)

file(GLOB_RECURSE DENSUS_CORE_SOURCES CONFIGURE_DEPENDS src/core/*.cpp)
file(GLOB_RECURSE DENSUS_CPU_SOURCES CONFIGURE_DEPENDS src/backends/cpu/*.cpp)
add_library(densus_core STATIC ${DENSUS_CORE_SOURCES} ${DENSUS_CPU_SOURCES})
target_include_directories(densus_core PUBLIC src ${HDF5_INCLUDE_DIRS})
target_link_libraries(densus_core PUBLIC OpenMP::OpenMP_CXX Eigen3::Eigen ${HDF5_C_LIBRARIES}
                      nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(densus_core PRIVATE ${DENSUS_WARNINGS})
target_compile_definitions(densus_core PUBLIC DENSUS_VERSION="${PROJECT_VERSION}"
                           TOML_EXCEPTIONS=1)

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
    # Only the headers of src: densus_core links densus_cuda, not the other way round.
    target_include_directories(densus_cuda PUBLIC ${PROJECT_SOURCE_DIR}/src)
    target_link_libraries(densus_cuda PUBLIC CUDA::cudart)
    target_link_libraries(densus_cuda PUBLIC densus_core)
    set_target_properties(densus_cuda PROPERTIES CUDA_ARCHITECTURES "90-real;90-virtual")
    # Without FMA contraction the kernels round like the CPU build (x86-64, no FMA), so pair
    # lists, flags and gathers agree bitwise except where device log/exp differ by an ulp.
    target_compile_options(densus_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-O3>)
    if(NOT DENSUS_CUDA_FMAD)
      target_compile_options(densus_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
    endif()
    target_compile_definitions(densus_core PUBLIC DENSUS_HAVE_CUDA=1)
    target_link_libraries(densus_core PUBLIC densus_cuda)
  else()
    message(WARNING "DENSUS_CUDA=ON but src/backends/cuda has no sources yet: CPU backend only")
  endif()
endif()

add_executable(densus apps/densus/main.cpp)
target_link_libraries(densus PRIVATE densus_core)
target_link_libraries(densus PRIVATE CLI11::CLI11)
target_compile_options(densus PRIVATE ${DENSUS_WARNINGS})

file(GLOB DENSUS_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
foreach(src ${DENSUS_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE densus_core)
endforeach()

if(DENSUS_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
