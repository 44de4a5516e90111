#include "services/metrology/metrology_service.h"

#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/service_kit/clock.h"
#include "libs/service_kit/config.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/status.h"

namespace visforce::metrology {

MetrologyOptions DefaultOptions() {
  MetrologyOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50054");
  server.set_metrics_listen("127.0.0.1:9154");
  options.set_tracking_address("127.0.0.1:50051");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_database_path("visforce-metrology.db");
  options.set_call_timeout_s(10);
  options.set_lost_timeout_s(1);
  return options;
}

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kMm = 1e-3;
constexpr char kDefaultProbeBody[] = "probe_body";
constexpr double kDefaultDurationS = 20, kMaxDurationS = 120;
constexpr double kDefaultDwellS = 1, kMaxDwellS = 10;
constexpr double kDefaultRadiusM = 0.2e-3, kMaxRadiusM = 10e-3;
constexpr double kDefaultTimeoutS = 30, kMaxTimeoutS = 300;
// metrology.proto's limits.
constexpr int kMaxNameLength = 64;
constexpr int kMaxPoints = 256;
// A set's next point: the tip must first leave the previous one by this.
constexpr double kMinTravelM = 10e-3;
// The paper's difference form is given poses at least this far apart.
constexpr double kDifferenceMinAngleRad = 10 * kPi / 180;
// At most this many poses go to SolvePivot (evenly thinned).
constexpr size_t kMaxSolveSamples = 10000;
// Pose streams run this much past the time they are needed for.
constexpr absl::Duration kStreamSlack = absl::Seconds(2);

absl::Status CheckName(absl::string_view field, const std::string& name) {
  if (name.empty() || name.size() > kMaxNameLength) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: \"%s\" has %d characters; names are 1-%d characters", field,
        name.substr(0, kMaxNameLength), name.size(), kMaxNameLength));
  }
  for (char c : name) {
    if (!absl::ascii_isalnum(c) && c != '_' && c != '.' && c != '-') {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: \"%s\" has '%c'; names are letters, digits and _ . -", field,
          name, c));
    }
  }
  return absl::OkStatus();
}

// A request Duration in seconds: unset or zero = `fallback`; negative or
// beyond `max_s` is InvalidArgument.
absl::StatusOr<double> Seconds(const google::protobuf::Duration& d,
                               absl::string_view field, double fallback,
                               double max_s) {
  if (d.seconds() < 0 || d.nanos() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": negative; give a positive duration"));
  }
  const double s = service_kit::DurationSeconds(d, fallback);
  if (s > max_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: %g s is more than the %g s allowed", field, s, max_s));
  }
  return s;
}

// The time of a MeasuredPoint's last frame.
v1::MeasuredPoint PointToProto(const std::string& name, const std::string& frame,
                               const EstimatedPoint& p,
                               const v1::SampleTime& time) {
  v1::MeasuredPoint out;
  out.set_name(name);
  out.set_frame(frame);
  *out.mutable_position() = geometry::ToProto(p.position);
  *out.mutable_covariance() = geometry::ToProto(p.covariance);
  *out.mutable_stddev_m() =
      geometry::ToProto(Eigen::Vector3d(p.covariance.diagonal().cwiseSqrt()));
  out.set_samples(static_cast<uint32_t>(p.noise.samples));
  out.set_spread_rms_m(p.noise.spread_rms_m);
  *out.mutable_time() = time;
  return out;
}

// The failure reason of a measurement's error.
absl::string_view MeasureReason(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kDeadlineExceeded:
      return "not_still";
    case absl::StatusCode::kUnavailable:
      return "tracking_unavailable";
    case absl::StatusCode::kCancelled:
      return "cancelled";
    default:
      return "body_lost";
  }
}

absl::string_view TipReason(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kUnavailable:
      return "calibration_unavailable";
    case absl::StatusCode::kInvalidArgument:
      return "invalid_request";
    default:
      return "no_probe_calibration";
  }
}

// The solver fields CalibrateProbe passes on, checked before the operator
// pivots for 20 s (calibration checks them again).
absl::Status CheckSolver(const v1::SolvePivotRequest& solver,
                         const std::string& probe_body) {
  if (solver.samples_size() > 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "solver.samples: ", solver.samples_size(),
        " given; leave it empty, CalibrateProbe records the samples"));
  }
  if (!solver.probe_body().empty() && solver.probe_body() != probe_body) {
    return absl::InvalidArgumentError(absl::StrCat(
        "solver.probe_body: \"", solver.probe_body(), "\" but probe_body is \"",
        probe_body, "\"; leave solver.probe_body empty"));
  }
  if (!v1::PivotMethod_IsValid(solver.method())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "solver.method: ", solver.method(), " is not a PivotMethod"));
  }
  const double trim = solver.trim_factor();
  if (!std::isfinite(trim) || (trim != 0 && !(trim > 1))) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "solver.trim_factor = %g: must be 0 (no trimming) or > 1", trim));
  }
  const double range = solver.min_rotation_range_rad();
  if (!std::isfinite(range) || range < 0 || range > kPi) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "solver.min_rotation_range_rad = %g: must be in [0, pi] (0 = 15 deg)",
        range));
  }
  if (solver.activate() && !solver.store()) {
    return absl::InvalidArgumentError(
        "solver.activate: set without solver.store; only a stored record can "
        "be made active");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateOptions(const MetrologyOptions& options) {
  for (const auto& [address, field] :
       {std::pair{&options.tracking_address(), "tracking_address"},
        std::pair{&options.calibration_address(), "calibration_address"}}) {
    if (absl::Status s = service_kit::CheckAddress(*address, field); !s.ok()) {
      return s;
    }
  }
  if (options.database_path().empty()) {
    return absl::InvalidArgumentError(
        "database_path: empty; name the SQLite file of the point-set store");
  }
  for (const auto& [value, field] :
       {std::pair{options.call_timeout_s(), "call_timeout_s"},
        std::pair{options.lost_timeout_s(), "lost_timeout_s"}}) {
    if (!(value > 0) || !std::isfinite(value)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": ", value, "; must be > 0 seconds"));
    }
  }
  absl::StatusOr<Eigen::Vector3d> systematic = geometry::FromProto(
      options.tracker_systematic_stddev_m(), "tracker_systematic_stddev_m");
  if (!systematic.ok()) return systematic.status();
  if ((systematic->array() < 0).any()) {
    return absl::InvalidArgumentError(
        "tracker_systematic_stddev_m: every component must be >= 0");
  }
  const TrackerNoiseCorrelation& c = options.tracker_noise_correlation();
  if (absl::Status s = CheckNoiseCorrelation({c.fraction(), c.time_s()});
      !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("tracker_noise_correlation.", s.message()));
  }
  if (!(c.frame_rate_hz() >= 0 && c.frame_rate_hz() <= 10000)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tracker_noise_correlation.frame_rate_hz = ", c.frame_rate_hz(),
        ": must be in (0, 10000] Hz (0 = 240)"));
  }
  return absl::OkStatus();
}

namespace {

NoiseCorrelation TrackerCorrelation(const MetrologyOptions& options) {
  return {options.tracker_noise_correlation().fraction(),
          options.tracker_noise_correlation().time_s()};
}

double PivotVarianceFactor(const MetrologyOptions& options) {
  const double rate = options.tracker_noise_correlation().frame_rate_hz();
  return LongRunVarianceFactor(TrackerCorrelation(options),
                               1.0 / (rate > 0 ? rate : 240.0));
}

}  // namespace

MetrologyServiceImpl::MetrologyServiceImpl(
    const MetrologyOptions& options, std::unique_ptr<PointSetStore> store,
    std::unique_ptr<TrackingClient> tracking,
    std::unique_ptr<CalibrationClient> calibration,
    service_kit::Metrics& metrics)
    : options_(options),
      store_(std::move(store)),
      tracking_(std::move(tracking)),
      calibration_(std::move(calibration)),
      points_measured_(
          metrics
              .AddCounter("points_measured_total",
                          "Points measured with the probe (MeasurePoint and "
                          "the points of MeasurePointSet)")
              .With({})),
      dwell_seconds_(
          metrics
              .AddHistogram("dwell_seconds",
                            "Time from the start of a measurement (or its "
                            "prompt) to the point taken, seconds",
                            {0.5, 1, 1.5, 2, 3, 5, 10, 20, 30, 60})
              .With({})),
      failures_(metrics.AddCounter(
          "failures_total",
          "Metrology RPCs refused or failed, by reason")),
      point_sets_(metrics.AddGauge("point_sets", "Point sets stored").With({})) {
  UpdateSetGauge();
}

void MetrologyServiceImpl::Shutdown() { tracking_->registry().CancelAll(); }

absl::Status MetrologyServiceImpl::Failed(absl::string_view reason,
                                          absl::Status status) {
  if (status.code() == absl::StatusCode::kCancelled) reason = "cancelled";
  failures_.With({{"reason", std::string(reason)}}).Increment();
  return status;
}

void MetrologyServiceImpl::UpdateSetGauge() {
  if (absl::StatusOr<int64_t> n = store_->Count(); n.ok()) {
    point_sets_.Set(static_cast<double>(*n));
  }
}

// ------------------------------------------------------ CalibrateProbe --

grpc::Status MetrologyServiceImpl::CalibrateProbe(
    grpc::ServerContext* context, const v1::CalibrateProbeRequest* request,
    v1::SolvePivotResponse* response) {
  return service_kit::ToGrpcStatus(
      DoCalibrateProbe(*context, *request, *response));
}

absl::Status MetrologyServiceImpl::DoCalibrateProbe(
    grpc::ServerContext& context, const v1::CalibrateProbeRequest& request,
    v1::SolvePivotResponse& response) {
  const std::string probe_body =
      request.probe_body().empty() ? kDefaultProbeBody : request.probe_body();
  absl::StatusOr<double> duration_s =
      Seconds(request.duration(), "duration", kDefaultDurationS, kMaxDurationS);
  if (!duration_s.ok()) return Failed("invalid_request", duration_s.status());
  if (absl::Status s = CheckName("probe_body", probe_body); !s.ok()) {
    return Failed("invalid_request", s);
  }
  if (absl::Status s = CheckSolver(request.solver(), probe_body); !s.ok()) {
    return Failed("invalid_request", s);
  }
  if (absl::Status s = tracking_->CheckBodies({{"probe_body", probe_body}});
      !s.ok()) {
    return Failed(s.code() == absl::StatusCode::kUnavailable
                      ? "tracking_unavailable"
                      : "invalid_request",
                  s);
  }

  PivotCoverageOptions coverage;
  coverage.variance_factor = PivotVarianceFactor(options_);
  if (request.solver().min_rotation_range_rad() > 0) {
    coverage.min_rotation_range_rad = request.solver().min_rotation_range_rad();
  }
  PivotRecorder recorder(probe_body, coverage);
  std::unique_ptr<PoseStream> stream = tracking_->Stream(
      {probe_body}, absl::Seconds(*duration_s) + kStreamSlack);
  const double start = service_kit::MonotonicSeconds();
  BodyPose pose;
  v1::SampleTime time;
  bool ended = false;
  while (service_kit::MonotonicSeconds() - start < *duration_s) {
    if (context.IsCancelled()) {
      return Failed("cancelled",
                    absl::CancelledError("cancelled by the caller; nothing "
                                         "solved or stored"));
    }
    if (!stream->Next(&pose, &time)) {
      ended = true;
      break;
    }
    if (recorder.Add(pose)) break;
  }
  if (!ended) stream->Cancel();
  if (absl::Status s = stream->Finish(); !s.ok()) {
    return Failed("tracking_unavailable", s);
  }
  if (absl::Status s = recorder.Check(); !s.ok()) {
    return Failed("pivot_coverage", s);
  }

  v1::SolvePivotRequest solve = request.solver();
  solve.set_probe_body(probe_body);
  std::vector<Eigen::Isometry3d> poses =
      solve.method() == v1::PIVOT_METHOD_DIFFERENCE
          ? ThinForDifferences(recorder.poses(), kDifferenceMinAngleRad)
          : recorder.poses();
  const size_t stride = (poses.size() + kMaxSolveSamples - 1) / kMaxSolveSamples;
  for (size_t i = 0; i < poses.size(); i += stride) {
    *solve.add_samples() = geometry::ToProto(poses[i], "world", probe_body);
  }
  absl::StatusOr<v1::SolvePivotResponse> solved =
      calibration_->SolvePivot(solve);
  if (!solved.ok()) {
    return Failed(solved.status().code() == absl::StatusCode::kUnavailable
                      ? "calibration_unavailable"
                      : "solver",
                  solved.status());
  }
  response = *std::move(solved);
  return absl::OkStatus();
}

// -------------------------------------------------------- MeasurePoint --

absl::StatusOr<MetrologyServiceImpl::PointSetup> MetrologyServiceImpl::Setup(
    const std::string& probe_body_field,
    const std::string& probe_calibration_id, const v1::DwellCriteria& dwell,
    const std::string& relative_to_body) {
  const std::string probe_body =
      probe_body_field.empty() ? kDefaultProbeBody : probe_body_field;
  if (absl::Status s = CheckName("probe_body", probe_body); !s.ok()) {
    return Failed("invalid_request", s);
  }
  if (!relative_to_body.empty()) {
    if (absl::Status s = CheckName("relative_to_body", relative_to_body);
        !s.ok()) {
      return Failed("invalid_request", s);
    }
    if (relative_to_body == probe_body) {
      return Failed("invalid_request",
                    absl::InvalidArgumentError(absl::StrCat(
                        "relative_to_body: \"", relative_to_body,
                        "\" is the probe itself; name the body the point is "
                        "on (e.g. \"ee_body\") or leave it empty")));
    }
  }
  PointSetup setup;
  setup.relative_to_body = relative_to_body;
  PointMeasurementOptions& o = setup.options;
  absl::StatusOr<double> dwell_s =
      Seconds(dwell.dwell(), "dwell.dwell", kDefaultDwellS, kMaxDwellS);
  absl::StatusOr<double> timeout_s =
      Seconds(dwell.timeout(), "dwell.timeout", kDefaultTimeoutS, kMaxTimeoutS);
  for (const absl::Status& s : {dwell_s.status(), timeout_s.status()}) {
    if (!s.ok()) return Failed("invalid_request", s);
  }
  const double radius = dwell.radius_m();
  if (!std::isfinite(radius) || radius < 0 || radius > kMaxRadiusM) {
    return Failed("invalid_request",
                  absl::InvalidArgumentError(absl::StrFormat(
                      "dwell.radius_m = %g: must be in (0, %g] m (0 = 0.2 mm)",
                      radius, kMaxRadiusM)));
  }
  if (*timeout_s <= *dwell_s) {
    return Failed("invalid_request",
                  absl::InvalidArgumentError(absl::StrFormat(
                      "dwell.timeout: %g s is not longer than dwell.dwell "
                      "(%g s)",
                      *timeout_s, *dwell_s)));
  }
  o.dwell.dwell_s = *dwell_s;
  o.dwell.radius_m = radius > 0 ? radius : kDefaultRadiusM;
  o.timeout_s = *timeout_s;
  o.lost_timeout_s = options_.lost_timeout_s();
  o.min_travel_m = kMinTravelM;
  const Eigen::Vector3d systematic =
      *geometry::FromProto(options_.tracker_systematic_stddev_m(), "");
  o.systematic_covariance_world = systematic.cwiseAbs2().asDiagonal();
  o.noise_correlation = TrackerCorrelation(options_);

  std::map<std::string, std::string> bodies = {{"probe_body", probe_body}};
  if (!relative_to_body.empty()) bodies["relative_to_body"] = relative_to_body;
  if (absl::Status s = tracking_->CheckBodies(bodies); !s.ok()) {
    return Failed(s.code() == absl::StatusCode::kUnavailable
                      ? "tracking_unavailable"
                      : "invalid_request",
                  s);
  }
  absl::StatusOr<ProbeTipModel> tip =
      calibration_->ProbeTip(probe_calibration_id, probe_body);
  if (!tip.ok()) return Failed(TipReason(tip.status()), tip.status());
  setup.tip = *std::move(tip);
  return setup;
}

absl::StatusOr<v1::MeasurePointResponse> MetrologyServiceImpl::Measure(
    grpc::ServerContext& context, const PointSetup& setup,
    const std::string& name, const std::optional<Eigen::Vector3d>& previous,
    Eigen::Vector3d* judged) {
  PointMeasurement measurement(setup.tip, setup.relative_to_body,
                               setup.options, previous);
  std::vector<std::string> bodies = {setup.tip.probe_body};
  if (!setup.relative_to_body.empty()) bodies.push_back(setup.relative_to_body);
  std::unique_ptr<PoseStream> stream = tracking_->Stream(
      bodies, absl::Seconds(setup.options.timeout_s) + kStreamSlack);
  const double start = service_kit::MonotonicSeconds();
  BodyPose pose;
  v1::SampleTime time;
  absl::Status failed;
  bool done = false;
  while (!done && failed.ok() && stream->Next(&pose, &time)) {
    if (context.IsCancelled()) {
      failed = absl::CancelledError("cancelled by the caller");
      break;
    }
    absl::StatusOr<bool> added = measurement.Add(pose);
    if (!added.ok()) {
      failed = added.status();
    } else {
      done = *added;
    }
    const double waited = service_kit::MonotonicSeconds() - start;
    if (!done && failed.ok() && waited > setup.options.timeout_s) {
      failed = measurement.TimedOut(waited);
    }
  }
  stream->Cancel();
  const absl::Status ended = stream->Finish();
  if (!failed.ok()) return Failed(MeasureReason(failed), failed);
  if (!done) {
    return Failed(MeasureReason(ended),
                  ended.ok() ? absl::UnavailableError("the pose stream ended")
                             : ended);
  }

  const MeasuredTip tip = measurement.Result();
  v1::MeasurePointResponse out;
  *out.mutable_point_world() = PointToProto(name, "world", tip.world, time);
  if (tip.body.has_value()) {
    *out.mutable_point_body() =
        PointToProto(name, setup.relative_to_body, *tip.body, time);
  }
  out.set_probe_calibration_id(setup.tip.calibration_id);
  out.set_drift_m(tip.stillness.drift_m);
  out.set_noise_m(tip.stillness.noise_m);
  const double elapsed = service_kit::MonotonicSeconds() - start;
  out.set_elapsed_s(elapsed);
  points_measured_.Increment();
  dwell_seconds_.Observe(elapsed);
  if (judged != nullptr) {
    *judged = tip.body.has_value() ? tip.body->position : tip.world.position;
  }
  return out;
}

grpc::Status MetrologyServiceImpl::MeasurePoint(
    grpc::ServerContext* context, const v1::MeasurePointRequest* request,
    v1::MeasurePointResponse* response) {
  if (absl::Status s = CheckName("name", request->name()); !s.ok()) {
    return service_kit::ToGrpcStatus(Failed("invalid_request", s));
  }
  absl::StatusOr<PointSetup> setup =
      Setup(request->probe_body(), request->probe_calibration_id(),
            request->dwell(), request->relative_to_body());
  if (!setup.ok()) return service_kit::ToGrpcStatus(setup.status());
  absl::StatusOr<v1::MeasurePointResponse> point =
      Measure(*context, *setup, request->name(), std::nullopt, nullptr);
  if (!point.ok()) return service_kit::ToGrpcStatus(point.status());
  *response = *std::move(point);
  return grpc::Status::OK;
}

// ----------------------------------------------------- MeasurePointSet --

grpc::Status MetrologyServiceImpl::MeasurePointSet(
    grpc::ServerContext* context, const v1::MeasurePointSetRequest* request,
    grpc::ServerWriter<v1::MeasurePointSetEvent>* writer) {
  return service_kit::ToGrpcStatus(
      DoMeasurePointSet(*context, *request, *writer));
}

absl::Status MetrologyServiceImpl::DoMeasurePointSet(
    grpc::ServerContext& context, const v1::MeasurePointSetRequest& request,
    grpc::ServerWriter<v1::MeasurePointSetEvent>& writer) {
  if (absl::Status s = CheckName("set_name", request.set_name()); !s.ok()) {
    return Failed("invalid_request", s);
  }
  const int n = request.point_names_size();
  if (n == 0 || n > kMaxPoints) {
    return Failed("invalid_request",
                  absl::InvalidArgumentError(absl::StrFormat(
                      "point_names: %d given; a set has 1-%d points", n,
                      kMaxPoints)));
  }
  std::map<std::string, int> seen;
  for (int i = 0; i < n; ++i) {
    const std::string& name = request.point_names(i);
    const std::string field = absl::StrCat("point_names[", i, "]");
    if (absl::Status s = CheckName(field, name); !s.ok()) {
      return Failed("invalid_request", s);
    }
    if (auto [it, fresh] = seen.emplace(name, i); !fresh) {
      return Failed("invalid_request",
                    absl::InvalidArgumentError(absl::StrCat(
                        field, ": \"", name, "\" is point_names[", it->second,
                        "] too; each point once")));
    }
  }
  if (!request.overwrite()) {
    absl::StatusOr<bool> exists = store_->Exists(request.set_name());
    if (!exists.ok()) return Failed("store", exists.status());
    if (*exists) {
      return Failed("set_exists",
                    absl::AlreadyExistsError(absl::StrCat(
                        "set_name: a point set \"", request.set_name(),
                        "\" exists; set overwrite to replace it, or choose "
                        "another name")));
    }
  }
  absl::StatusOr<PointSetup> setup =
      Setup(request.probe_body(), request.probe_calibration_id(),
            request.dwell(), request.relative_to_body());
  if (!setup.ok()) return setup.status();

  v1::PointSet set;
  set.set_name(request.set_name());
  set.set_relative_to_body(request.relative_to_body());
  set.set_probe_calibration_id(setup->tip.calibration_id);
  const absl::Status cancelled =
      absl::CancelledError("the caller went away; nothing stored");
  std::optional<Eigen::Vector3d> previous;
  for (int i = 0; i < n; ++i) {
    const std::string& name = request.point_names(i);
    v1::MeasurePointSetEvent prompt;
    prompt.set_prompt(absl::StrFormat(
        "put the probe tip into %s and hold it still (point %d of %d)", name,
        i + 1, n));
    if (!writer.Write(prompt)) return Failed("cancelled", cancelled);
    Eigen::Vector3d judged;
    absl::StatusOr<v1::MeasurePointResponse> point =
        Measure(context, *setup, name, previous, &judged);
    if (!point.ok()) {
      return absl::Status(
          point.status().code(),
          absl::StrFormat("point %s (%d of %d): %s; nothing stored", name,
                          i + 1, n, point.status().message()));
    }
    previous = judged;
    *set.add_points_world() = point->point_world();
    if (point->has_point_body()) *set.add_points_body() = point->point_body();
    v1::MeasurePointSetEvent event;
    *event.mutable_point() = *std::move(point);
    if (!writer.Write(event)) return Failed("cancelled", cancelled);
  }
  if (context.IsCancelled()) return Failed("cancelled", cancelled);
  absl::StatusOr<v1::PointSet> stored = store_->Put(set, request.overwrite());
  if (!stored.ok()) {
    return Failed(absl::IsAlreadyExists(stored.status()) ? "set_exists" : "store",
                  stored.status());
  }
  UpdateSetGauge();
  v1::MeasurePointSetEvent done;
  *done.mutable_completed() = *std::move(stored);
  writer.Write(done);
  return absl::OkStatus();
}

// ---------------------------------------------------- Get/List/Delete --

grpc::Status MetrologyServiceImpl::GetPointSet(
    grpc::ServerContext*, const v1::GetPointSetRequest* request,
    v1::PointSet* response) {
  if (absl::Status s = CheckName("name", request->name()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  absl::StatusOr<v1::PointSet> set = store_->Get(request->name());
  if (!set.ok()) return service_kit::ToGrpcStatus(set.status());
  *response = *std::move(set);
  return grpc::Status::OK;
}

grpc::Status MetrologyServiceImpl::ListPointSets(
    grpc::ServerContext*, const v1::ListPointSetsRequest* request,
    v1::ListPointSetsResponse* response) {
  absl::StatusOr<PointSetPage> page =
      store_->List(request->page_size(), request->page_token());
  if (!page.ok()) return service_kit::ToGrpcStatus(page.status());
  for (v1::PointSet& set : page->point_sets) {
    *response->add_point_sets() = std::move(set);
  }
  response->set_next_page_token(page->next_page_token);
  return grpc::Status::OK;
}

grpc::Status MetrologyServiceImpl::DeletePointSet(
    grpc::ServerContext*, const v1::DeletePointSetRequest* request,
    v1::DeletePointSetResponse*) {
  if (absl::Status s = CheckName("name", request->name()); !s.ok()) {
    return service_kit::ToGrpcStatus(s);
  }
  const absl::Status s = store_->Delete(request->name());
  if (s.ok()) UpdateSetGauge();
  return service_kit::ToGrpcStatus(s);
}

// ------------------------------------------------------------- Create --

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MetrologyOptions& options, service_kit::ServiceHost& host) {
  absl::StatusOr<std::unique_ptr<PointSetStore>> store =
      PointSetStore::Open(options.database_path());
  if (!store.ok()) return store.status();
  const absl::Duration timeout = absl::Seconds(options.call_timeout_s());
  auto instance =
      std::make_unique<service_kit::OwningInstance<MetrologyServiceImpl>>(
          options, *std::move(store),
          std::make_unique<TrackingClient>(
              service_kit::CreateClientChannel(options.tracking_address()),
              options.tracking_address(), timeout),
          std::make_unique<CalibrationClient>(
              service_kit::CreateClientChannel(options.calibration_address()),
              options.calibration_address(), timeout,
              PivotVarianceFactor(options)),
          host.metrics());
  host.AddService(&instance->service,
                  visforce::v1::MetrologyService::service_full_name());
  host.OnShutdown([service = &instance->service] { service->Shutdown(); });
  return instance;
}

}  // namespace visforce::metrology
