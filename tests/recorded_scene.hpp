#pragma once
// The resolved scene a trajectory records (/parameters, attribute scene_toml; docs/output.md),
// read without HDF5's file lock (a run may hold the file); "" when there is none.
#include <hdf5.h>

#include <filesystem>
#include <string>

namespace densus::testing {

inline std::string recordedSceneToml(const std::filesystem::path& trajectory) {
  const hid_t access = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_file_locking(access, false, true);
  const hid_t file = H5Fopen(trajectory.c_str(), H5F_ACC_RDONLY, access);
  H5Pclose(access);
  if (file < 0) return "";
  std::string text;
  const hid_t attr = H5Aopen_by_name(file, "/parameters", "scene_toml", H5P_DEFAULT, H5P_DEFAULT);
  if (attr >= 0) {
    const hid_t type = H5Aget_type(attr);
    char* value = nullptr;
    if (H5Tis_variable_str(type) > 0 && H5Aread(attr, type, &value) >= 0 && value) {
      text = value;
      H5free_memory(value);
    }
    H5Tclose(type);
    H5Aclose(attr);
  }
  H5Fclose(file);
  return text;
}

}  // namespace densus::testing
