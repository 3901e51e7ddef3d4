#include "messages.hpp"

#include "core/simulation.hpp"

namespace densus {

std::string commandLineMessage(const std::exception& e) {
  const auto* directory = dynamic_cast<const RunDirectoryError*>(&e);
  if (directory == nullptr) return e.what();
  const std::string& dir = directory->directory();
  const char* option = directory->use() == RunDirectoryError::Use::Resume ? "--resume" : "--out";
  std::string out = option + (dir.empty() ? "" : " " + dir) + ": " + directory->problem();
  if (directory->kind() == RunDirectoryError::Problem::HoldsARun)
    out += "; choose another directory, pass --force to overwrite it, or --resume " + dir + " to continue it";
  return out;
}

}  // namespace densus
