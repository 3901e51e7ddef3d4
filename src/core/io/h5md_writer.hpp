#pragma once
// One HDF5 file per run, laid out after H5MD 1.1 (docs/output.md). Written incrementally and
// flushed after every record, so a killed run leaves a readable file.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "physics/box.hpp"
#include "../observables.hpp"
#include "physics/vec3.hpp"

namespace densus {

struct H5mdStatic {
  std::string creator_version;
  std::string resolved_scene_toml;      // stored under /parameters (attribute "scene_toml")
  std::vector<double> radius;
  std::vector<int> species;             // 0 small, 1 large
  std::vector<std::pair<int, int>> bonds;  // dimer bonds (i, j); empty for spheres
};

class H5mdWriter {
 public:
  // Creates `path`; if it exists and overwrite is false, throws InputError (nothing is touched).
  H5mdWriter(const std::string& path, const H5mdStatic& info, bool overwrite);
  // Reopens a trajectory written by this class, for a resumed run: every element
  // keeps the records whose step is <= lastStep and drops any later ones, so that appending
  // continues as if the run had never stopped. Throws InputError if the file is missing,
  // unreadable, has another particle count, or lacks records up to lastStep.
  H5mdWriter(const std::string& path, std::size_t particleCount, std::int64_t lastStep);
  ~H5mdWriter();
  H5mdWriter(const H5mdWriter&) = delete;
  H5mdWriter& operator=(const H5mdWriter&) = delete;

  void appendObservables(const ObservableRecord& record);
  // Positions (wrapped), total velocities u and angular velocities omega, and the box edges as a
  // 3x3 matrix whose (y, x) entry carries the Lees–Edwards shift.
  void appendFrame(std::int64_t step, double time, double strain, const LeesEdwardsBox& box,
                   const std::vector<Vec3>& position, const std::vector<Vec3>& velocity,
                   const std::vector<Vec3>& angular_velocity);
  // A named series under /observables (e.g. "order/lambda1" or a histogram): created on first
  // use with the length of `value` (one value: a scalar series); later records must keep it.
  void appendSeries(const std::string& name, std::int64_t step, double time,
                    const std::vector<double>& value, const std::string& unit);
  // An element outside /observables, at an absolute path such as "/oscillation/lissajous", with
  // records of shape `shape` (empty: scalars; `value` holds their product of values, row-major).
  // Created on first use (with a `columns` attribute on value when not empty); later records
  // must keep the shape. A resumed run's writer reopens the elements of /oscillation.
  void appendElementAt(const std::string& path, std::int64_t step, double time,
                     const std::vector<double>& value, const std::vector<std::size_t>& shape,
                     const std::string& unit, const std::string& columns = "");
  void flush();
  // The run's status ("running", "completed", "interrupted", "failed", "jammed") and numbers
  // that go with it, as the attributes of the group /parameters/run; each call replaces them all.
  void setRunStatus(const std::string& status, const std::map<std::string, double>& values = {});
  // Replaces /parameters' scene (attribute "scene_toml"): a resume that moved the end strain.
  void setSceneToml(const std::string& sceneToml);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace densus
