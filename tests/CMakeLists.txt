find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB DENSUS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(densus_tests ${DENSUS_TEST_SOURCES})
target_link_libraries(densus_tests PRIVATE densus_core GTest::gtest GTest::gtest_main)
target_compile_definitions(densus_tests PRIVATE
  DENSUS_REFERENCE_JSON="${CMAKE_CURRENT_SOURCE_DIR}/data/PHYSICS_REFERENCE_VALUES.json"
  DENSUS_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  DENSUS_BINARY="$<TARGET_FILE:densus>")
add_dependencies(densus_tests densus)
gtest_discover_tests(densus_tests PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" DISCOVERY_TIMEOUT 60)
