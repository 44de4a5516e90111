#include "sim/wire/truth_source.h"

#include <gtest/gtest.h>

#include "sim/devices/fake_cell_truth.h"

namespace visforce::sim::wire {
namespace {

Eigen::Isometry3d At(double x) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation().x() = x;
  return X;
}

// The emulators read the copy as of the last Publish, not the live truth:
// the physics may step (or change) meanwhile without making them wait.
TEST(SnapshotTruthSourceTest, ReadsTheCopyAsOfTheLastPublish) {
  devices::FakeCellTruth truth;
  truth.set_time_s(1.5);
  truth.set_pose("ee_body", At(0.25));
  geometry::Wrench w;
  w.force = Eigen::Vector3d(1, 2, 3);
  truth.set_wrench(w);
  SnapshotTruthSource source({"ee_body", "probe_body"});
  source.Publish(truth);
  truth.set_time_s(9);
  truth.set_pose("ee_body", At(7));
  source.Read([](const CellTruth& t) {
    EXPECT_EQ(t.time_s(), 1.5);
    ASSERT_TRUE(t.X_world("ee_body").ok());
    EXPECT_EQ(t.X_world("ee_body")->translation().x(), 0.25);
    EXPECT_EQ(t.F_sensor().force, Eigen::Vector3d(1, 2, 3));
    // What the truth said of a body is kept, errors included.
    EXPECT_EQ(t.X_world("probe_body").status().code(),
              absl::StatusCode::kNotFound);
    // A body not copied is unknown.
    EXPECT_EQ(t.X_world("mount").status().code(), absl::StatusCode::kNotFound);
  });
  source.Publish(truth);
  source.Read([](const CellTruth& t) {
    EXPECT_EQ(t.time_s(), 9);
    EXPECT_EQ(t.X_world("ee_body")->translation().x(), 7);
  });
}

}  // namespace
}  // namespace visforce::sim::wire
