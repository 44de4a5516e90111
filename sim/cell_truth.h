// What the device models (sim/devices) read from the simulated cell: the
// truth, without any sensor noise. Implemented by the MuJoCo physics
// (sim/physics); faked in device tests.
#ifndef VISFORCE_SIM_CELL_TRUTH_H_
#define VISFORCE_SIM_CELL_TRUTH_H_

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "libs/geometry/spatial.h"

namespace visforce::sim {

class CellTruth {
 public:
  virtual ~CellTruth() = default;

  // Simulated time since the scenario was loaded, seconds.
  virtual double time_s() const = 0;

  // True pose in world of a tracked body: "ee_body" or "probe_body"; also
  // "tool", "sensor", "workpiece", "mount". NotFound for other names.
  virtual absl::StatusOr<Eigen::Isometry3d> X_world(
      const std::string& body) const = 0;

  // True wrench the sensor measures, in "sensor": payload gravity plus
  // contact, no bias, no noise.
  virtual geometry::Wrench F_sensor() const = 0;
};

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_CELL_TRUTH_H_
