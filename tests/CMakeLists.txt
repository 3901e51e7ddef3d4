find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB DENSUS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(densus_tests ${DENSUS_TEST_SOURCES})
# The tests reach every layer: the core, the backends (directly and through the registry), and
# the application's sweeps and messages.
target_link_libraries(densus_tests PRIVATE densus_app densus_backends densus_core GTest::gtest GTest::gtest_main)
target_compile_definitions(densus_tests PRIVATE
  DENSUS_REFERENCE_JSON="${CMAKE_CURRENT_SOURCE_DIR}/data/PHYSICS_REFERENCE_VALUES.json"
  DENSUS_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  DENSUS_BINARY="$<TARGET_FILE:densus>")
add_dependencies(densus_tests densus)
# Suites named *Long.* (minutes each) carry the label `long`: scripts/test.sh leaves them out
# unless asked (scripts/test.sh -L long).
# Each case runs OpenMP on 2 threads and claims 2 processors, so that `ctest -j 2` on a 2-core
# machine never runs two of them at once: OpenMP threads spin while they wait, and oversubscribed
# 2:1 they make single cases about 30 times slower.
gtest_discover_tests(densus_tests TEST_FILTER "-*Long.*"
                     PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" PROCESSORS 2 DISCOVERY_TIMEOUT 60)
gtest_discover_tests(densus_tests TEST_FILTER "*Long.*"
                     PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" PROCESSORS 2 LABELS long
                     DISCOVERY_TIMEOUT 60)

# The analysis package's tests (python/tests), with Debian's python3 (numpy, scipy, h5py,
# matplotlib come from apt, scripts/setup.sh), when it is there.
find_program(DENSUS_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(DENSUS_PYTHON)
  add_test(NAME python_analysis
           COMMAND ${DENSUS_PYTHON} -m unittest discover -s tests
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}/python)
  set_tests_properties(python_analysis PROPERTIES ENVIRONMENT "MPLBACKEND=Agg" TIMEOUT 900)
  # The default scene before and after new defaults (bench/defaults_before_after.py), tiny.
  add_test(NAME defaults_before_after
           COMMAND ${DENSUS_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bench_scripts/defaults_before_after_test.py
                   $<TARGET_FILE:densus>)
  set_tests_properties(defaults_before_after PROPERTIES TIMEOUT 300)
  # The presets the accuracy map runs on their own are the binary's (bench/accuracy.py MAPPED_PRESETS).
  add_test(NAME accuracy_map_presets
           COMMAND ${DENSUS_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bench_scripts/accuracy_map_presets_test.py
                   $<TARGET_FILE:densus>)
  set_tests_properties(accuracy_map_presets PROPERTIES TIMEOUT 120)
  # What sets a spring dimer's step (bench/spring_dimer_step.py), 30 dimers.
  add_test(NAME spring_dimer_step
           COMMAND ${DENSUS_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bench_scripts/spring_dimer_step_test.py
                   $<TARGET_FILE:densus>)
  set_tests_properties(spring_dimer_step PROPERTIES TIMEOUT 300)
  # Which finished settings a device call costs alone, on which card (bench/device/accuracy_map.sh).
  add_test(NAME accuracy_map_costs
           COMMAND ${DENSUS_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/bench_scripts/accuracy_map_costs_test.py)
  set_tests_properties(accuracy_map_costs PROPERTIES TIMEOUT 120)
endif()

# The Slurm job array on a real one-node cluster on localhost (needs root and Debian's slurm-wlm
# and munge; skipped otherwise). Label `slurm`, outside the default suite: ctest -L slurm.
add_test(NAME slurm_local_cluster
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/local_cluster_test.sh $<TARGET_FILE:densus>)
set_tests_properties(slurm_local_cluster PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)
# The same cluster with the machine's GPUs as GRES and the array of cuda points (skipped
# without a GPU or a CUDA build).
add_test(NAME slurm_local_cluster_gpu
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm/local_cluster_test.sh $<TARGET_FILE:densus> gpu)
set_tests_properties(slurm_local_cluster_gpu PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)

# The device scripts' carried state: a warm machine's newer state kept, a changed archive
# unpacked; archives split for the return join back whole.
add_test(NAME device_scripts_carried_state
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/device_scripts/carried_state_test.sh)
# What a device call would carry, counted before it is made (scripts/carry_size.sh).
add_test(NAME device_scripts_carry_size
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/device_scripts/carry_size_test.sh)
# Committed files a device call does not read set aside and put back (scripts/set_aside_for_call.sh).
add_test(NAME device_scripts_set_aside_for_call
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/device_scripts/set_aside_for_call_test.sh)
# A point continued outside its sweep folded back in, and what that refuses.
add_test(NAME fold_in_continued_point
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/device_scripts/fold_in_continued_point_test.sh)
# Stopped map runs finished on the CPU from their checkpoints, nearest first, up to a deadline.
add_test(NAME device_scripts_finish_map_runs_on_cpu
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/device_scripts/finish_map_runs_on_cpu_test.sh)

# The layers: the core includes no backend and no application header, and none of its messages
# names a command-line option (the application words those).
add_test(NAME core_includes_no_backend_or_app
         COMMAND sh -c "! grep -rnE '#include \"(backends|app)/' src/core"
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
add_test(NAME core_names_no_command_line_option
         COMMAND sh -c "! grep -rnE -- '--(out|resume|force|set|threads|backend|jobs|slurm|in-process|dry-run|runs-per-gpu|points-per-task|gres|run-dirs)' src/core"
         WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
