#include "sim/scenario_loader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "libs/geometry/proto_conversions.h"
#include "libs/kinematics/kr210.h"

namespace visforce::sim {
namespace {

using ::testing::HasSubstr;

const std::string kDefaultPath =
    std::string(VISFORCE_SOURCE_DIR) + "/sim/scenarios/paper_default.textproto";

Scenario Default() {
  auto s = LoadScenarioFile(kDefaultPath);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : Scenario();
}

Eigen::Vector3d V(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

TEST(ScenarioLoaderTest, DefaultFileLoadsAndValidates) {
  auto s = LoadScenarioFile(kDefaultPath);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->name(), "paper_default");
  EXPECT_TRUE(ValidateScenario(*s).ok());
}

// The default mirrors the paper (§5.1, Table 1).
TEST(ScenarioLoaderTest, DefaultMirrorsThePaper) {
  const Scenario s = Default();
  EXPECT_NEAR(s.workpiece().mass_kg(), 30, 3);
  EXPECT_DOUBLE_EQ(s.workpiece().size_m().x(), 0.44);
  EXPECT_DOUBLE_EQ(s.workpiece().size_m().y(), 0.46);
  ASSERT_EQ(s.workpiece().holes_size(), 12);
  ASSERT_EQ(s.mount().holes_size(), 12);
  for (const Hole& h : s.workpiece().holes()) {
    EXPECT_DOUBLE_EQ(h.diameter_m(), 0.007) << h.name();
  }
  // Two rows of four at ~130 mm pitch, ~420 mm apart (Table 1 rows 1-4, 5-8).
  for (int row = 0; row < 2; ++row) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = V(s.workpiece().holes(4 * row + k).position());
      const Eigen::Vector3d b =
          V(s.workpiece().holes(4 * row + k + 1).position());
      EXPECT_NEAR((b - a).norm(), 0.130, 0.005);
    }
  }
  EXPECT_NEAR((V(s.workpiece().holes(0).position()) -
               V(s.workpiece().holes(4).position()))
                  .norm(),
              0.420, 0.01);
  ASSERT_EQ(s.mount().pins_size(), 2);
  for (const Pin& p : s.mount().pins()) {
    EXPECT_DOUBLE_EQ(p.diameter_m(), 0.007);
    EXPECT_GT(p.lead_in_length_m(), 0);
  }
  // Depth noise much worse than lateral (the one-sided camera layout).
  EXPECT_DOUBLE_EQ(s.tracker().depth_stddev_m(), 0.00074);
  EXPECT_DOUBLE_EQ(s.tracker().lateral_stddev_m(), 0.00012);
  EXPECT_NEAR(V(s.probe().p_probebody_tip()).norm(), 0.15, 0.01);
}

TEST(ScenarioLoaderTest, DefaultSeatedPoseIsReachableAndStartIsInFront) {
  const Scenario s = Default();
  auto seated = ComputeSeatedPose(s);
  ASSERT_TRUE(seated.ok()) << seated.status();
  EXPECT_LT(seated->max_residual_m, 1e-6);
  // Face to face: workpiece z against mount z.
  EXPECT_NEAR(seated->X_mount_workpiece.linear().col(2).z(), -1, 1e-9);

  auto X_base_tool = SeatedToolInBase(s);
  ASSERT_TRUE(X_base_tool.ok());
  auto kin = kinematics::Kr210Kinematics::Create();
  ASSERT_TRUE(kin.ok());
  auto frames = GetFrames(s);
  ASSERT_TRUE(frames.ok());
  kinematics::IkOptions options;
  options.X_flange_tool = frames->X_flange_tool;
  auto ik = kin->Inverse(*X_base_tool, options);
  ASSERT_TRUE(ik.ok()) << ik.status();
  ASSERT_FALSE(ik->solutions.empty());
  // A solution well inside the joint limits (not grazing one).
  const auto& limits = kin->parameters().limits;
  bool comfortable = false;
  for (const auto& q : ik->solutions) {
    double margin = 1e9;
    for (int i = 0; i < 6; ++i) {
      margin = std::min(
          {margin, q[i] - limits[i].lower_rad, limits[i].upper_rad - q[i]});
    }
    if (margin > 10 * kinematics::kDegToRad) comfortable = true;
  }
  EXPECT_TRUE(comfortable);

  // The initial joints hold the workpiece ~0.3 m in front of the mount,
  // faces parallel, holes over their mount holes.
  auto q0 = geometry::FromProto(s.robot().initial_joints(), "q0");
  ASSERT_TRUE(q0.ok());
  auto X_base_flange = kin->Forward(*q0);
  ASSERT_TRUE(X_base_flange.ok());
  const Eigen::Isometry3d X_mount_wp =
      frames->X_world_mount.inverse() * frames->X_world_base * *X_base_flange *
      frames->X_flange_tool * frames->X_tool_workpiece;
  EXPECT_NEAR(X_mount_wp.translation().z(), 0.30, 0.001);
  EXPECT_NEAR(X_mount_wp.translation().head<2>().norm(), 0, 0.001);
  EXPECT_NEAR(X_mount_wp.linear().col(2).z(), -1, 1e-6);
  EXPECT_TRUE(((X_mount_wp.linear() - seated->X_mount_workpiece.linear())
                   .cwiseAbs()
                   .maxCoeff()) < 1e-5);
}

TEST(ScenarioLoaderTest, GravityDefaultsToStandard) {
  Scenario s = Default();
  EXPECT_NEAR(GravityWorld(s).z(), -9.80665, 1e-12);
  s.clear_gravity_world();
  EXPECT_EQ(GravityWorld(s), Eigen::Vector3d(0, 0, -kStandardGravity));
}

TEST(ScenarioLoaderTest, ParseErrorsNameLineAndColumn) {
  auto s =
      ParseScenarioText("name: \"x\"\nno_such_field: 3\n", "bad.textproto");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("bad.textproto:2:"));
  EXPECT_THAT(s.status().message(), HasSubstr("no_such_field"));
}

TEST(ScenarioLoaderTest, MissingFileIsNotFound) {
  auto s = LoadScenarioFile("/nonexistent/scenario.textproto");
  EXPECT_EQ(s.status().code(), absl::StatusCode::kNotFound);
}

struct BadCase {
  const char* name;
  std::function<void(Scenario*)> mutate;
  // Substrings the error must contain (the field, and the why).
  std::vector<std::string> expect;
};

class BadFieldTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadFieldTest, IsRejectedByName) {
  Scenario s = Default();
  GetParam().mutate(&s);
  const absl::Status st = ValidateScenario(s);
  ASSERT_FALSE(st.ok()) << GetParam().name;
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  for (const auto& e : GetParam().expect) {
    EXPECT_THAT(std::string(st.message()), HasSubstr(e)) << GetParam().name;
  }
}

Hole* WpHole(Scenario* s, int i) {
  return s->mutable_workpiece()->mutable_holes(i);
}

INSTANTIATE_TEST_SUITE_P(
    Fields, BadFieldTest,
    ::testing::Values(
        BadCase{"mass_zero",
                [](Scenario* s) { s->mutable_workpiece()->set_mass_kg(0); },
                {"workpiece.mass_kg", "> 0"}},
        BadCase{"mass_nan",
                [](Scenario* s) {
                  s->mutable_workpiece()->set_mass_kg(std::nan(""));
                },
                {"workpiece.mass_kg"}},
        BadCase{"size_negative",
                [](Scenario* s) {
                  s->mutable_workpiece()->mutable_size_m()->set_y(-0.46);
                },
                {"workpiece.size_m.y"}},
        BadCase{"hole_unnamed",
                [](Scenario* s) { WpHole(s, 3)->clear_name(); },
                {"workpiece.holes[3].name", "empty"}},
        BadCase{"hole_duplicate",
                [](Scenario* s) { WpHole(s, 3)->set_name("hole_01"); },
                {"workpiece.holes[3] (hole_01).name"}},
        BadCase{"hole_diameter",
                [](Scenario* s) { WpHole(s, 2)->set_diameter_m(0); },
                {"workpiece.holes[2] (hole_03).diameter_m"}},
        BadCase{
            "hole_off_face",
            [](Scenario* s) { WpHole(s, 2)->mutable_position()->set_x(0.3); },
            {"workpiece.holes[2] (hole_03).position", "not inside"}},
        BadCase{
            "hole_z",
            [](Scenario* s) { WpHole(s, 2)->mutable_position()->set_z(0.01); },
            {"workpiece.holes[2] (hole_03).position.z"}},
        BadCase{"mount_hole_unnamed",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_holes(5)->clear_name();
                },
                {"mount.holes[5].name"}},
        BadCase{"names_do_not_pair_workpiece",
                [](Scenario* s) { WpHole(s, 4)->set_name("hole_99"); },
                {"workpiece.holes", "hole_99", "no mount hole"}},
        BadCase{"names_do_not_pair_mount",
                [](Scenario* s) {
                  // Keep the workpiece side intact; an extra mount hole.
                  Hole* h = s->mutable_mount()->add_holes();
                  h->set_name("hole_13");
                  h->set_diameter_m(0.006);
                },
                {"mount.holes", "hole_13", "no workpiece hole"}},
        BadCase{
            "layouts_do_not_match",
            [](Scenario* s) {
              s->mutable_mount()->mutable_holes(6)->mutable_position()->set_x(
                  0.10);
            },
            {"mount.holes", "do not match", "hole_07"}},
        BadCase{"pin_unknown_hole",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_pins(1)->set_hole("hole_42");
                },
                {"mount.pins[1].hole", "hole_42", "not a mount hole"}},
        BadCase{"pin_twice",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_pins(1)->set_hole("hole_01");
                },
                {"mount.pins[1].hole", "already"}},
        BadCase{"pin_too_wide",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_pins(0)->set_diameter_m(0.008);
                },
                {"mount.pins[0].diameter_m", "wider"}},
        BadCase{"pin_tip",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_pins(0)->set_tip_diameter_m(
                      0.007);
                },
                {"mount.pins[0].tip_diameter_m"}},
        BadCase{"pin_shank",
                [](Scenario* s) {
                  s->mutable_mount()->mutable_pins(0)->set_shank_length_m(0);
                },
                {"mount.pins[0].shank_length_m"}},
        BadCase{"too_few_markers",
                [](Scenario* s) {
                  auto* m = s->mutable_ee_body_markers()->mutable_markers();
                  m->DeleteSubrange(2, m->size() - 2);
                },
                {"ee_body_markers.markers", "at least 3"}},
        BadCase{"marker_distances_too_close",
                [](Scenario* s) {
                  // Marker 1 as far from 0 as marker 2 is (within 1 mm).
                  auto* m = s->mutable_probe()->mutable_markers();
                  const Eigen::Vector3d p2 = V(m->markers(2));
                  const Eigen::Vector3d p1 =
                      V(m->markers(1)).normalized() * (p2.norm() + 0.001);
                  m->mutable_markers(1)->set_x(p1.x());
                  m->mutable_markers(1)->set_y(p1.y());
                  m->mutable_markers(1)->set_z(p1.z());
                },
                {"probe.markers", "markers 0-1", "0-2", "tell them apart"}},
        BadCase{"markers_collinear",
                [](Scenario* s) {
                  auto* m = s->mutable_ee_body_markers();
                  m->clear_markers();
                  for (double x : {0.0, 0.05, 0.12}) {
                    auto* p = m->add_markers();
                    p->set_x(x);
                  }
                },
                {"ee_body_markers.markers", "one line"}},
        BadCase{"marker_diameter",
                [](Scenario* s) {
                  s->mutable_ee_body_markers()->set_marker_diameter_m(0);
                },
                {"ee_body_markers.marker_diameter_m"}},
        BadCase{"step_zero",
                [](Scenario* s) { s->set_physics_step_s(0); },
                {"physics_step_s"}},
        BadCase{"step_too_long",
                [](Scenario* s) { s->set_physics_step_s(0.002); },
                {"physics_step_s", "(0, 0.001]"}},
        BadCase{"tracker_noise_negative",
                [](Scenario* s) {
                  s->mutable_tracker()->set_depth_stddev_m(-1e-4);
                },
                {"tracker.depth_stddev_m", ">= 0"}},
        BadCase{"tracker_lateral_noise_negative",
                [](Scenario* s) {
                  s->mutable_tracker()->set_lateral_stddev_m(-1e-4);
                },
                {"tracker.lateral_stddev_m"}},
        BadCase{
            "tracker_rate_low",
            [](Scenario* s) { s->mutable_tracker()->set_frame_rate_hz(60); },
            {"tracker.frame_rate_hz", "120"}},
        BadCase{
            "tracker_rate_high",
            [](Scenario* s) { s->mutable_tracker()->set_frame_rate_hz(500); },
            {"tracker.frame_rate_hz", "360"}},
        BadCase{"tracker_axis_not_unit",
                [](Scenario* s) {
                  s->mutable_tracker()->mutable_depth_axis_world()->set_x(1);
                },
                {"tracker.depth_axis_world", "unit"}},
        BadCase{"sensor_rate_low",
                [](Scenario* s) { s->mutable_sensor()->set_rate_hz(500); },
                {"sensor.rate_hz", "1000"}},
        BadCase{
            "sensor_noise_negative",
            [](Scenario* s) { s->mutable_sensor()->set_force_stddev_n(-1); },
            {"sensor.force_stddev_n"}},
        BadCase{
            "sensor_torque_noise_negative",
            [](Scenario* s) { s->mutable_sensor()->set_torque_stddev_nm(-1); },
            {"sensor.torque_stddev_nm"}},
        BadCase{"sensor_bias_frame",
                [](Scenario* s) {
                  s->mutable_sensor()->mutable_bias()->set_frame("tool");
                },
                {"sensor.bias.frame"}},
        BadCase{"joint_noise_negative",
                [](Scenario* s) {
                  s->mutable_robot()->set_joint_stddev_rad(-1e-5);
                },
                {"robot.joint_stddev_rad"}},
        BadCase{"initial_joints_count",
                [](Scenario* s) {
                  s->mutable_robot()
                      ->mutable_initial_joints()
                      ->mutable_positions()
                      ->RemoveLast();
                },
                {"robot.initial_joints"}},
        BadCase{"initial_joints_limit",
                [](Scenario* s) {
                  s->mutable_robot()->mutable_initial_joints()->set_positions(
                      1, 0.5);
                },
                {"robot.initial_joints", "A2"}},
        BadCase{"quaternion_not_unit",
                [](Scenario* s) {
                  s->mutable_x_world_base()->mutable_orientation()->set_w(0.9);
                },
                {"X_world_base.orientation"}},
        BadCase{"quaternion_not_unit_mount",
                [](Scenario* s) {
                  s->mutable_mount()
                      ->mutable_x_world_mount()
                      ->mutable_orientation()
                      ->set_x(0.7);
                },
                {"mount.X_world_mount.orientation"}},
        BadCase{"quaternion_not_unit_sensor",
                [](Scenario* s) {
                  s->mutable_sensor()
                      ->mutable_x_flange_sensor()
                      ->mutable_orientation()
                      ->set_w(0.5);
                },
                {"sensor.X_flange_sensor.orientation"}},
        BadCase{"quaternion_not_unit_tool",
                [](Scenario* s) {
                  s->mutable_robot()
                      ->mutable_x_flange_tool()
                      ->mutable_orientation()
                      ->set_y(0.5);
                },
                {"robot.X_flange_tool.orientation"}},
        BadCase{"quaternion_not_unit_eebody",
                [](Scenario* s) {
                  s->mutable_x_tool_eebody()->mutable_orientation()->set_z(0.5);
                },
                {"X_tool_eebody.orientation"}},
        BadCase{"pose_wrong_frame",
                [](Scenario* s) {
                  s->mutable_x_world_base()->set_child_frame("tool");
                },
                {"X_world_base.child_frame", "\"base\""}},
        BadCase{"pose_unset",
                [](Scenario* s) { s->clear_x_world_base(); },
                {"X_world_base", "not set"}},
        BadCase{
            "probe_ball",
            [](Scenario* s) { s->mutable_probe()->set_ball_diameter_m(-0.01); },
            {"probe.ball_diameter_m"}},
        BadCase{"rsi_cycle",
                [](Scenario* s) { s->mutable_robot()->set_rsi_cycle_s(0); },
                {"robot.rsi_cycle_s"}},
        BadCase{"gravity_nan",
                [](Scenario*
                       s) { s->mutable_gravity_world()->set_z(std::nan("")); },
                {"gravity_world"}}),
    [](const ::testing::TestParamInfo<BadCase>& info) {
      return std::string(info.param.name);
    });

TEST(ScenarioLoaderTest, FileErrorsArePrefixedWithThePath) {
  auto s = ParseScenarioText("name: \"x\"\n", "my.textproto");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("my.textproto: "));
  EXPECT_THAT(s.status().message(), HasSubstr("X_world_base"));
}


// What a client may name in LoadScenario: files in the scenarios directory
// only, and no error quotes a file. The "secret" is what a hostile client
// hoped to read (issue 12: /etc/shadow's first token came back).
class ScenarioDirectoryTest : public ::testing::Test {
 protected:
  static constexpr char kSecret[] =
      "root:$6$SECRETHASHxyz:19000:0:99999:7:::\nadmin:$6$OTHERHASH:1\n";
  static constexpr size_t kMax = 1 << 20;

  void SetUp() override {
    namespace fs = std::filesystem;
    base_ = fs::path(::testing::TempDir()) /
            ("scenario_dir_" + std::to_string(getpid()));
    fs::remove_all(base_);
    fs::create_directories(base_ / "scenarios" / "sub");
    fs::create_directories(base_ / "outside");
    dir_ = (base_ / "scenarios").string();
    Write(base_ / "outside" / "shadow", kSecret);
    Write(base_ / "scenarios" / "shadow.textproto", kSecret);
    Write(base_ / "scenarios" / "shadow.json", kSecret);
    Write(base_ / "scenarios" / "big.textproto", std::string(kMax + 1, ' '));
    fs::copy_file(kDefaultPath, base_ / "scenarios" / "paper.textproto");
    fs::create_symlink(base_ / "outside" / "shadow",
                       base_ / "scenarios" / "link.textproto");
  }
  void TearDown() override { std::filesystem::remove_all(base_); }

  static void Write(const std::filesystem::path& p, const std::string& text) {
    std::ofstream(p) << text;
  }

  absl::Status Load(const std::string& path) {
    return LoadScenarioFromDirectory(dir_, path, kMax).status();
  }

  static void ExpectNoSecret(const absl::Status& s) {
    for (const char* token : {"root", "SECRETHASH", "admin", "19000", "$6$"}) {
      EXPECT_THAT(std::string(s.message()), ::testing::Not(HasSubstr(token)))
          << s;
    }
  }

  std::filesystem::path base_;
  std::string dir_;
};

TEST_F(ScenarioDirectoryTest, OnlyFilesInTheDirectoryLoad) {
  EXPECT_TRUE(Load("paper.textproto").ok());
  EXPECT_TRUE(Load(dir_ + "/paper.textproto").ok());
  EXPECT_TRUE(Load("sub/../paper.textproto").ok());
  for (const std::string& path :
       {(base_ / "outside" / "shadow").string(), std::string("../outside/shadow"),
        std::string("/etc/shadow"), std::string("link.textproto"),
        std::string("sub/../../outside/shadow"), std::string("")}) {
    const absl::Status s = Load(path);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << path;
    EXPECT_THAT(s.message(), HasSubstr("is outside the scenarios directory"))
        << path;
    ExpectNoSecret(s);
  }
  absl::Status s = Load("sub");
  EXPECT_THAT(s.message(), HasSubstr("\"sub\" is not a regular file"));
  s = Load("missing.textproto");
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  s = Load("big.textproto");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("is 1048577 bytes; a scenario is at most "
                                     "1048576"));
}

TEST_F(ScenarioDirectoryTest, ParseErrorsSayWhereNotWhat) {
  absl::Status s = Load("shadow.textproto");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(),
            "path: \"shadow.textproto\" is not a scenario text proto (error at "
            "line:column 1:5); its content is not shown");
  ExpectNoSecret(s);
  s = Load("shadow.json");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("is not a scenario (proto JSON)"));
  ExpectNoSecret(s);
}

}  // namespace
}  // namespace visforce::sim
