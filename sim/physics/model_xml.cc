#include "sim/physics/model_xml.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace visforce::sim {
namespace {

using absl::StrAppend;
using absl::StrCat;
using absl::StrFormat;

constexpr double kPi = 3.14159265358979323846;

// Collision classes: a pair collides if contype(a) & conaffinity(b) or the
// other way round. Plate - mount, plate - pin, ring - pin; never ring -
// mount (the bore walls are flush with the face and would double the face
// contacts for nothing).
constexpr int kPlateType = 1, kPlateAffinity = 0;
constexpr int kRingType = 2, kRingAffinity = 0;
constexpr int kMountType = 0, kMountAffinity = 1;
constexpr int kPinType = 0, kPinAffinity = 3;

// Pin-hole regions must stay this far inside the plate edge and apart.
constexpr double kRegionMarginM = 0.001;

std::string Num(double v) { return StrFormat("%.17g", v); }

std::string Vec(const Eigen::Vector3d& v) {
  return StrCat(Num(v.x()), " ", Num(v.y()), " ", Num(v.z()));
}

std::string Quat(const Eigen::Matrix3d& R) {
  Eigen::Quaterniond q(R);
  q.normalize();
  return StrCat(Num(q.w()), " ", Num(q.x()), " ", Num(q.y()), " ", Num(q.z()));
}

std::string PoseAttrs(const Eigen::Isometry3d& X) {
  return StrCat("pos=\"", Vec(X.translation()), "\" quat=\"", Quat(X.linear()),
                "\"");
}

std::string Box(const std::string& name, const Eigen::Vector3d& pos,
                double rot_z, const Eigen::Vector3d& half, int contype,
                int conaffinity) {
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(rot_z, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return StrFormat(
      "      <geom name=\"%s\" type=\"box\" pos=\"%s\" quat=\"%s\" "
      "size=\"%s\" contype=\"%d\" conaffinity=\"%d\"/>\n",
      name, Vec(pos), Quat(R), Vec(half), contype, conaffinity);
}

struct Region {
  double cx, cy, a;  // centre and half side of the open square
};

// Rectangles covering the face [-sx/2, sx/2] x [-sy/2, sy/2] except the open
// squares: cut the face along every square edge into a grid, drop the cells
// inside a square, merge what is left column by column.
std::vector<Eigen::Vector4d> PlateBoxes(double sx, double sy,
                                        const std::vector<Region>& regions) {
  std::vector<double> xs = {-sx / 2, sx / 2}, ys = {-sy / 2, sy / 2};
  for (const Region& r : regions) {
    xs.push_back(r.cx - r.a);
    xs.push_back(r.cx + r.a);
    ys.push_back(r.cy - r.a);
    ys.push_back(r.cy + r.a);
  }
  std::sort(xs.begin(), xs.end());
  std::sort(ys.begin(), ys.end());
  std::vector<Eigen::Vector4d> boxes;
  for (size_t i = 0; i + 1 < xs.size(); ++i) {
    const double x0 = xs[i], x1 = xs[i + 1];
    if (x1 - x0 < 1e-9) continue;
    double run_start = 0;
    bool in_run = false;
    for (size_t j = 0; j + 1 < ys.size(); ++j) {
      const double y0 = ys[j], y1 = ys[j + 1];
      if (y1 - y0 < 1e-9) continue;
      const double mx = (x0 + x1) / 2, my = (y0 + y1) / 2;
      bool open = false;
      for (const Region& r : regions) {
        if (std::abs(mx - r.cx) < r.a && std::abs(my - r.cy) < r.a) open = true;
      }
      if (!open && !in_run) {
        run_start = y0;
        in_run = true;
      }
      if (open && in_run) {
        boxes.emplace_back(x0, x1, run_start, y0);
        in_run = false;
      }
    }
    if (in_run) boxes.emplace_back(x0, x1, run_start, ys.back());
  }
  return boxes;
}

// Vertices of a pin: an n-gon prism of circumradius r0 on z in [0, shank],
// then a frustum up to radius r1 at z = shank + lead_in (a single apex if r1
// is 0). One convex hull, so the hole edge slides from the cone onto the
// shank without meeting a seam.
std::string PinVertices(double r0, double r1, double shank, double lead_in,
                        int n) {
  std::string out;
  auto ring = [&](double r, double z) {
    for (int k = 0; k < n; ++k) {
      const double t = 2 * kPi * k / n;
      StrAppend(&out, Num(r * std::cos(t)), " ", Num(r * std::sin(t)), " ",
                Num(z), " ");
    }
  };
  ring(r0, 0);
  ring(r0, shank);
  if (lead_in > 0) {
    if (r1 <= 0) {
      StrAppend(&out, "0 0 ", Num(shank + lead_in));
    } else {
      ring(r1, shank + lead_in);
    }
  }
  return out;
}

absl::Status CheckOptions(const PhysicsOptions& o) {
  auto positive = [](double v, const char* name) -> absl::Status {
    if (v > 0 && std::isfinite(v)) return absl::OkStatus();
    return absl::InvalidArgumentError(
        StrFormat("physics options: %s must be > 0 (got %g)", name, v));
  };
  for (auto [v, name] : std::vector<std::pair<double, const char*>>{
           {o.weld_timeconst_s, "weld_timeconst_s"},
           {o.weld_dampratio, "weld_dampratio"},
           {o.contact_timeconst_s, "contact_timeconst_s"},
           {o.contact_dampratio, "contact_dampratio"},
           {o.contact_width_m, "contact_width_m"},
           {o.min_pin_clearance_m, "min_pin_clearance_m"},
           {o.hole_ring_wall_m, "hole_ring_wall_m"},
           {o.sensor_body_mass_kg, "sensor_body_mass_kg"},
           {o.sensor_average_s, "sensor_average_s"},
           {o.solver_tolerance, "solver_tolerance"}}) {
    if (auto s = positive(v, name); !s.ok()) return s;
  }
  if (!(o.friction >= 0)) {
    return absl::InvalidArgumentError("physics options: friction must be >= 0");
  }
  if (!(o.weld_impedance > 0 && o.weld_impedance < 1) ||
      !(o.contact_d0 > 0 && o.contact_d0 < 1) ||
      !(o.contact_dmax > 0 && o.contact_dmax < 1)) {
    return absl::InvalidArgumentError(
        "physics options: solimp impedances must be in (0, 1)");
  }
  if (o.condim != 1 && o.condim != 3 && o.condim != 4 && o.condim != 6) {
    return absl::InvalidArgumentError(
        "physics options: condim must be 1, 3, 4 or 6");
  }
  if (o.hole_ring_boxes < 6 || o.cone_segments < 6) {
    return absl::InvalidArgumentError(
        "physics options: hole_ring_boxes and cone_segments must be >= 6");
  }
  if (o.solver_iterations < 1 || o.max_contacts < 1 ||
      o.max_constraint_rows < 1) {
    return absl::InvalidArgumentError(
        "physics options: solver_iterations, max_contacts and "
        "max_constraint_rows must be >= 1");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ModelXml> BuildModelXml(const Scenario& sc,
                                       const ScenarioFrames& frames,
                                       const Eigen::Isometry3d& X_world_sensor0,
                                       double timestep_s,
                                       const PhysicsOptions& o) {
  if (auto s = CheckOptions(o); !s.ok()) return s;
  ModelXml out;
  ModelInfo& info = out.info;
  const Workpiece& wp = sc.workpiece();
  const Mount& mount = sc.mount();
  const double sx = wp.size_m().x(), sy = wp.size_m().y(),
               thick = wp.size_m().z();

  std::map<std::string, const Hole*> wp_holes, mount_holes;
  for (const Hole& h : wp.holes()) wp_holes[h.name()] = &h;
  for (const Hole& h : mount.holes()) mount_holes[h.name()] = &h;

  // Pins and their bores.
  std::vector<Region> regions;
  for (int i = 0; i < mount.pins_size(); ++i) {
    const Pin& pin = mount.pins(i);
    const Hole* wh = wp_holes.at(pin.hole());
    const Hole* mh = mount_holes.at(pin.hole());
    PinInfo p;
    p.hole = pin.hole();
    p.pin_radius_m = pin.diameter_m() / 2;
    p.shank_length_m = pin.shank_length_m();
    p.lead_in_length_m = pin.lead_in_length_m();
    p.tip_radius_m =
        pin.lead_in_length_m() > 0 ? pin.tip_diameter_m() / 2 : p.pin_radius_m;
    p.height_m = p.shank_length_m + p.lead_in_length_m;
    p.bore_radius_m = std::max(wh->diameter_m() / 2,
                               p.pin_radius_m + o.min_pin_clearance_m / 2);
    const double outer = p.bore_radius_m + o.hole_ring_wall_m;
    // Between the bore and the largest square the ring still closes.
    p.open_half_side_m = 0.5 * (p.bore_radius_m + outer / std::sqrt(2.0));
    p.p_mount = Eigen::Vector3d(mh->position().x(), mh->position().y(),
                                mh->position().z());
    p.p_workpiece = Eigen::Vector3d(wh->position().x(), wh->position().y(),
                                    wh->position().z());
    if (p.open_half_side_m <= p.bore_radius_m) {
      return absl::InvalidArgumentError(StrFormat(
          "physics options: hole_ring_wall_m %g m is too thin to close the "
          "bore of pin hole %s",
          o.hole_ring_wall_m, p.hole));
    }
    const Region r{p.p_workpiece.x(), p.p_workpiece.y(), p.open_half_side_m};
    if (std::abs(r.cx) + r.a > sx / 2 - kRegionMarginM ||
        std::abs(r.cy) + r.a > sy / 2 - kRegionMarginM) {
      return absl::InvalidArgumentError(StrFormat(
          "mount.pins[%d]: workpiece hole %s at (%.1f, %.1f) mm is too close "
          "to the plate edge for the physics bore (needs %.1f mm of plate "
          "around its centre)",
          i, p.hole, r.cx * 1e3, r.cy * 1e3, (r.a + kRegionMarginM) * 1e3));
    }
    for (size_t k = 0; k < regions.size(); ++k) {
      if (std::abs(r.cx - regions[k].cx) <
              r.a + regions[k].a + kRegionMarginM &&
          std::abs(r.cy - regions[k].cy) <
              r.a + regions[k].a + kRegionMarginM) {
        return absl::InvalidArgumentError(StrFormat(
            "mount.pins[%d]: workpiece hole %s is too close to pin hole %s "
            "for the physics bores",
            i, p.hole, info.pins[k].hole));
      }
    }
    regions.push_back(r);
    info.pins.push_back(p);
  }
  info.plate_boxes = PlateBoxes(sx, sy, regions);

  info.weld_timeconst_s = std::max(o.weld_timeconst_s, 2 * timestep_s);

  info.X_sensor_workpiece = frames.X_flange_sensor.inverse() *
                            frames.X_flange_tool * frames.X_tool_workpiece;
  const Eigen::Vector3d com(wp.p_workpiece_com().x(), wp.p_workpiece_com().y(),
                            wp.p_workpiece_com().z());
  // Inertia: a uniform block over the face, as deep as the plate or twice
  // the centre of mass depth, whichever is more.
  const double hz = std::max(thick, 2 * std::abs(com.z()));
  const double m = wp.mass_kg();
  info.workpiece_inertia = Eigen::Vector3d(m / 12 * (sy * sy + hz * hz),
                                           m / 12 * (sx * sx + hz * hz),
                                           m / 12 * (sx * sx + sy * sy))
                               .asDiagonal();

  const Eigen::Vector3d g = GravityWorld(sc);
  std::string& x = out.xml;
  StrAppend(&x, "<mujoco model=\"visforce_cell\">\n");
  StrAppend(&x, "  <compiler angle=\"radian\" inertiafromgeom=\"false\"/>\n");
  StrAppend(
      &x, StrFormat("  <option timestep=\"%s\" gravity=\"%s\" "
                    "integrator=\"Euler\" cone=\"pyramidal\" "
                    "solver=\"Newton\" iterations=\"%d\" tolerance=\"%s\"/>\n",
                    Num(timestep_s), Vec(g), o.solver_iterations,
                    Num(o.solver_tolerance)));
  StrAppend(&x, StrFormat("  <size nconmax=\"%d\" njmax=\"%d\"/>\n",
                          o.max_contacts, o.max_constraint_rows));
  StrAppend(&x, "  <default>\n");
  StrAppend(&x,
            StrFormat("    <geom condim=\"%d\" friction=\"%s 0.005 0.0001\" "
                      "solref=\"%s %s\" solimp=\"%s %s %s 0.5 2\" margin=\"0\" "
                      "contype=\"0\" conaffinity=\"0\"/>\n",
                      o.condim, Num(o.friction), Num(o.contact_timeconst_s),
                      Num(o.contact_dampratio), Num(o.contact_d0),
                      Num(o.contact_dmax), Num(o.contact_width_m)));
  StrAppend(&x, "  </default>\n");

  // Pin meshes.
  StrAppend(&x, "  <asset>\n");
  for (size_t i = 0; i < info.pins.size(); ++i) {
    const PinInfo& p = info.pins[i];
    StrAppend(&x, StrFormat("    <mesh name=\"pin%d\" vertex=\"%s\"/>\n", i,
                            PinVertices(p.pin_radius_m, p.tip_radius_m,
                                        p.shank_length_m, p.lead_in_length_m,
                                        o.cone_segments)));
  }
  StrAppend(&x, "  </asset>\n");

  StrAppend(&x, "  <worldbody>\n");
  // Mount: face box below z = 0, pins on top.
  const double msx = mount.size_m().x(), msy = mount.size_m().y(),
               msz = mount.size_m().z();
  StrAppend(&x, StrFormat("    <body name=\"%s\" %s>\n", kMountBody,
                          PoseAttrs(frames.X_world_mount)));
  StrAppend(&x, Box("mount_face", Eigen::Vector3d(0, 0, -msz / 2), 0,
                    Eigen::Vector3d(msx / 2, msy / 2, msz / 2), kMountType,
                    kMountAffinity));
  for (size_t i = 0; i < info.pins.size(); ++i) {
    StrAppend(
        &x, StrFormat("      <geom name=\"pin%d\" type=\"mesh\" "
                      "mesh=\"pin%d\" pos=\"%s\" contype=\"%d\" "
                      "conaffinity=\"%d\"/>\n",
                      i, i, Vec(info.pins[i].p_mount), kPinType, kPinAffinity));
  }
  StrAppend(&x, "    </body>\n");

  // The servo target: a free body whose pose and velocity are overwritten
  // before every step (the commanded motion). Unlike a mocap body it has a
  // velocity, so the weld's damping acts on the velocity relative to the
  // command and a steady motion is followed without lag. Its mass is so
  // large that the weld's reaction moves it by nothing within a step; its
  // weight is cancelled by an applied force, its inertia is isotropic (no
  // gyroscopic torque).
  StrAppend(&x, StrFormat("    <body name=\"%s\" %s>\n", kServoTargetBody,
                          PoseAttrs(X_world_sensor0)));
  StrAppend(&x, "      <freejoint name=\"servo_free\"/>\n");
  StrAppend(&x, StrFormat("      <inertial pos=\"0 0 0\" mass=\"%s\" "
                          "diaginertia=\"%s %s %s\"/>\n",
                          Num(kServoTargetMassKg), Num(kServoTargetMassKg),
                          Num(kServoTargetMassKg), Num(kServoTargetMassKg)));
  StrAppend(&x, "    </body>\n");
  const double ms = o.sensor_body_mass_kg;
  // A 0.19 m disc-like sensor half.
  const double is = ms * 0.095 * 0.095 / 2;
  StrAppend(&x, StrFormat("    <body name=\"%s\" %s>\n", kSensorBody,
                          PoseAttrs(X_world_sensor0)));
  StrAppend(&x, "      <freejoint name=\"sensor_free\"/>\n");
  StrAppend(&x, StrFormat("      <inertial pos=\"0 0 0\" mass=\"%s\" "
                          "diaginertia=\"%s %s %s\"/>\n",
                          Num(ms), Num(is), Num(is), Num(is)));
  StrAppend(&x, StrFormat("      <body name=\"%s\" %s>\n", kWorkpieceBody,
                          PoseAttrs(info.X_sensor_workpiece)));
  StrAppend(&x, StrFormat("      <inertial pos=\"%s\" mass=\"%s\" "
                          "diaginertia=\"%s %s %s\"/>\n",
                          Vec(com), Num(m), Num(info.workpiece_inertia(0, 0)),
                          Num(info.workpiece_inertia(1, 1)),
                          Num(info.workpiece_inertia(2, 2))));
  StrAppend(&x, StrFormat("      <site name=\"ft_site\" %s/>\n",
                          PoseAttrs(info.X_sensor_workpiece.inverse())));
  for (size_t i = 0; i < info.plate_boxes.size(); ++i) {
    const Eigen::Vector4d& b = info.plate_boxes[i];
    StrAppend(
        &x,
        Box(StrCat("plate", i),
            Eigen::Vector3d((b[0] + b[1]) / 2, (b[2] + b[3]) / 2, -thick / 2),
            0, Eigen::Vector3d((b[1] - b[0]) / 2, (b[3] - b[2]) / 2, thick / 2),
            kPlateType, kPlateAffinity));
  }
  // Bore walls: boxes whose inner faces are tangent to the bore circle and
  // whose outer edges meet.
  const int n = o.hole_ring_boxes;
  for (size_t i = 0; i < info.pins.size(); ++i) {
    const PinInfo& p = info.pins[i];
    const double w = o.hole_ring_wall_m;
    const double outer = p.bore_radius_m + w;
    const double half_len = outer * std::tan(kPi / n);
    for (int k = 0; k < n; ++k) {
      const double t = 2 * kPi * k / n;
      const Eigen::Vector3d c =
          p.p_workpiece +
          Eigen::Vector3d((p.bore_radius_m + w / 2) * std::cos(t),
                          (p.bore_radius_m + w / 2) * std::sin(t), -thick / 2);
      StrAppend(&x, Box(StrCat("bore", i, "_", k), c, t,
                        Eigen::Vector3d(w / 2, half_len, thick / 2), kRingType,
                        kRingAffinity));
    }
  }
  StrAppend(&x, "      </body>\n");
  StrAppend(&x, "    </body>\n");
  StrAppend(&x, "  </worldbody>\n");

  StrAppend(&x, "  <equality>\n");
  StrAppend(&x, StrFormat("    <weld name=\"servo\" body1=\"%s\" body2=\"%s\" "
                          "relpose=\"0 0 0 1 0 0 0\" solref=\"%s %s\" "
                          "solimp=\"%s %s 0.001 0.5 2\"/>\n",
                          kSensorBody, kServoTargetBody,
                          Num(o.weld_timeconst_s), Num(o.weld_dampratio),
                          Num(o.weld_impedance), Num(o.weld_impedance)));
  StrAppend(&x, "  </equality>\n");
  StrAppend(&x, "  <sensor>\n");
  StrAppend(&x, StrFormat("    <force name=\"%s\" site=\"ft_site\"/>\n",
                          kForceSensor));
  StrAppend(&x, StrFormat("    <torque name=\"%s\" site=\"ft_site\"/>\n",
                          kTorqueSensor));
  StrAppend(&x, "  </sensor>\n");
  StrAppend(&x, "</mujoco>\n");
  return out;
}

}  // namespace visforce::sim
