// The MJCF model of the cell twin, generated from a scenario. Pure text
// generation (no MuJoCo calls), so the geometry can be tested on its own.
// See cell_physics.h for the model's structure and why it is built so.
#ifndef VISFORCE_SIM_PHYSICS_MODEL_XML_H_
#define VISFORCE_SIM_PHYSICS_MODEL_XML_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "sim/scenario.pb.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {

// Tuning of the physics; the defaults are what the tests were run with.
struct PhysicsOptions {
  // Weld of sensor_body to the servo target (MuJoCo solref timeconst,
  // dampratio; solimp d constant = weld_impedance). MuJoCo raises timeconst
  // to 2 * timestep if smaller. The weld is the robot's compliance: in
  // force units its stiffness is about m d k / (1 - d) with
  // k = 1 / (d^2 tc^2 dampratio^2): ~7.7e6 N/m along the tool axis with the
  // 30 kg payload (a KR210 at the flange is 1e6-1e7 N/m), which sags
  // 35-40 um under its weight.
  // The impedance sets how hard the weld is within one step, against the
  // contacts it is solved with: at 0.9 (tc 5 ms, the same sag) it held the
  // payload against a pin's cone like a constraint, not a spring, and the
  // contact bounced on and off every 0.5-1.5 ms at 30-48 N where the 4 ms
  // mean was 15 N (peak |T| on the cones 4-6 N·m, 94 % of the loaded
  // cycles with a contact-free step). At 0.5 the payload's inertia takes
  // the impact, as on a real arm: the same Monte-Carlo's lateral peaks
  // halved (bench/insertion_bench).
  double weld_timeconst_s = 0.0022;
  double weld_dampratio = 1.0;
  double weld_impedance = 0.5;
  // Contacts (solref timeconst, dampratio; solimp d0, dmax, width). Much
  // stiffer than the weld (surfaces press in by micrometres), so the
  // cell's compliance is the robot's whatever the number of contact points
  // (MuJoCo's contact stiffness adds up per point: a face contact has ~30).
  double contact_timeconst_s = 0.002;
  double contact_dampratio = 1.0;
  double contact_d0 = 0.9;
  double contact_dmax = 0.95;
  double contact_width_m = 0.001;
  // The F/T sensor's front end: F_sensor() is the mean of the last
  // sensor_average_s of physics steps (the gauges' amplifier and ADC
  // integrate; a real Net F/T samples at 7 kHz inside). Without it the
  // 1 kHz RDT records sampled single 0.5 ms steps of a chattering contact:
  // a 25 N cone load read 2 N for 36 ms, then twice its mean.
  double sensor_average_s = 0.001;
  // Sliding friction coefficient (steel pins on aluminium, lightly oiled).
  double friction = 0.25;
  // Contact dimensionality: 3 = normal + sliding friction.
  int condim = 3;
  // A pin hole narrower than pin + this is widened to it in the physics
  // (a Ø7 pin in a Ø7 hole would be an interference fit): Ø7.1 for the
  // paper's Ø7 pins, 50 um radial clearance, as a drilled Ø7 clearance
  // hole leaves around a ground Ø7 guide pin. It must exceed the payload's
  // sag on the servo (38-45 um for 30 kg on the ~7.7e6 N/m weld), or a
  // correctly aligned insertion jams on the shank (it did with 0.05 mm).
  double min_pin_clearance_m = 1e-4;
  // Polygonal bore of a pin hole: number of wall boxes and wall thickness.
  int hole_ring_boxes = 12;
  double hole_ring_wall_m = 0.004;
  // Facets of the pin mesh (prism + cone, vertices on the pin radius)
  // around its axis.
  int cone_segments = 32;
  // Robot side of the F/T sensor (the free body the weld holds). Not part
  // of the reading.
  double sensor_body_mass_kg = 0.5;
  // Solver.
  int solver_iterations = 50;
  double solver_tolerance = 1e-10;
  // MuJoCo's buffers, allocated (and zeroed) at Create: the contact list
  // and the constraint rows (4 per pyramidal condim-3 contact, 6 for the
  // weld). The face pressed flat has ~30 contacts; a MuJoCo data of 400 /
  // 2400 took 1.2 s to create (a 46 MB njmax^2 block), 150 / 700 13 ms.
  // CellPhysics::BuffersOverflowed() tells if a step ran out.
  int max_contacts = 150;
  int max_constraint_rows = 700;
};

// A pin as modelled.
struct PinInfo {
  std::string hole;
  double pin_radius_m = 0;
  double shank_length_m = 0;
  double lead_in_length_m = 0;
  double tip_radius_m = 0;
  double height_m = 0;          // shank + lead-in
  double bore_radius_m = 0;     // physics bore of the workpiece hole
  double open_half_side_m = 0;  // open square of the plate around the bore
  Eigen::Vector3d p_mount = Eigen::Vector3d::Zero();      // pin axis foot
  Eigen::Vector3d p_workpiece = Eigen::Vector3d::Zero();  // workpiece hole
};

struct ModelInfo {
  std::vector<PinInfo> pins;
  // Plate boxes (without the bore rings), as (x0, x1, y0, y1) in the
  // workpiece frame; the plate spans z in [-thickness, 0].
  std::vector<Eigen::Vector4d> plate_boxes;
  double weld_timeconst_s = 0;  // after MuJoCo's 2 * timestep floor
  Eigen::Isometry3d X_sensor_workpiece = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d workpiece_inertia = Eigen::Matrix3d::Zero();  // at the com

  // The tallest pin's height above the mount face (0 without pins).
  double max_pin_height_m() const {
    double h = 0;
    for (const PinInfo& pin : pins) h = std::max(h, pin.height_m);
    return h;
  }
};

// Names used in the model.
inline constexpr char kSensorBody[] = "sensor_body";
inline constexpr char kWorkpieceBody[] = "workpiece";
inline constexpr char kServoTargetBody[] = "servo_target";
// Mass (kg) and isotropic inertia (kg m^2) of the servo target.
inline constexpr double kServoTargetMassKg = 1e6;
inline constexpr char kMountBody[] = "mount";
inline constexpr char kForceSensor[] = "ft_force";
inline constexpr char kTorqueSensor[] = "ft_torque";

struct ModelXml {
  std::string xml;
  ModelInfo info;
};

// `X_world_sensor0` is where sensor_body and the servo target start.
// InvalidArgument if the pin holes do not fit the plate (an open region
// crossing the plate edge or another one) or an option is out of range.
absl::StatusOr<ModelXml> BuildModelXml(const Scenario& scenario,
                                       const ScenarioFrames& frames,
                                       const Eigen::Isometry3d& X_world_sensor0,
                                       double timestep_s,
                                       const PhysicsOptions& options);

}  // namespace visforce::sim

#endif  // VISFORCE_SIM_PHYSICS_MODEL_XML_H_
