# Writes OUT, a header defining DENSUS_SOURCE_REVISION (`git describe --always --dirty` of
# SOURCE_DIR, "unknown" outside a git checkout), at every build but only when the text changes:
# a run names the source it was built from, and a commit recompiles only what includes it.
# Usage: cmake -DSOURCE_DIR=DIR -DOUT=FILE -P source_revision.cmake
execute_process(COMMAND git -C "${SOURCE_DIR}" describe --always --dirty --abbrev=12
                OUTPUT_VARIABLE revision OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET RESULT_VARIABLE failed)
if(failed OR revision STREQUAL "")
  set(revision "unknown")
endif()
set(text "// Written by cmake/source_revision.cmake at build time.\n#pragma once\n#define DENSUS_SOURCE_REVISION \"${revision}\"\n")
set(old "")
if(EXISTS "${OUT}")
  file(READ "${OUT}" old)
endif()
if(NOT old STREQUAL text)
  file(WRITE "${OUT}" "${text}")
endif()
