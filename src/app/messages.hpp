#pragma once
// Errors as the command line says them: the core names directories and scene fields, the
// command line names the options that gave them.
#include <exception>
#include <string>

namespace densus {

// e.what(), except that a run directory is named by its option (--out DIR, --resume DIR), with
// what to do when it already holds a run.
std::string commandLineMessage(const std::exception& e);

}  // namespace densus
