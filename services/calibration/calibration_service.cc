#include "services/calibration/calibration_service.h"

#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/service_kit/config.h"
#include "libs/calibration/hand_eye.h"
#include "libs/calibration/pivot.h"
#include "libs/calibration/pose_generator.h"
#include "libs/geometry/proto_conversions.h"
#include "libs/geometry/rotation.h"
#include "libs/service_kit/request_limits.h"
#include "libs/service_kit/status.h"

namespace visforce::calibration {

CalibrationOptions DefaultOptions() {
  CalibrationOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50053");
  server.set_metrics_listen("127.0.0.1:9153");
  options.set_database_path("visforce-calibration.db");
  return options;
}

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
// VerifyHandEye pass limits when the request leaves them 0.
constexpr double kDefaultMaxTranslationErrorM = 1e-3;
constexpr double kDefaultMaxRotationErrorRad = 0.2 * kDeg;
// GenerateHandEyePoses defaults (the proto's).
constexpr double kDefaultPoseRotationRad = 20 * kDeg;
constexpr double kDefaultPoseTranslationM = 0.1;

absl::Status WithField(const absl::Status& status, absl::string_view field) {
  return absl::Status(status.code(),
                      absl::StrCat(field, ": ", status.message()));
}

absl::Status CheckActivate(bool store, bool activate) {
  if (activate && !store) {
    return absl::InvalidArgumentError(
        "activate: set without store; only a stored record can be made "
        "active");
  }
  return absl::OkStatus();
}

// A request double that may be 0 (= default) but not negative or NaN.
absl::Status CheckNonNegative(double value, absl::string_view field,
                              absl::string_view unit) {
  if (!std::isfinite(value) || value < 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s = %g %s: must be finite and >= 0 (0 = default)",
                        field, value, unit));
  }
  return absl::OkStatus();
}

// ----------------------------------------------------------- hand-eye --

absl::StatusOr<HandEyeMethod> HandEyeMethodFromProto(v1::HandEyeMethod m) {
  switch (m) {
    case v1::HAND_EYE_METHOD_UNSPECIFIED:
    case v1::HAND_EYE_METHOD_REFINED:
      return HandEyeMethod::kRefined;
    case v1::HAND_EYE_METHOD_PARK_MARTIN:
      return HandEyeMethod::kParkMartin;
    case v1::HAND_EYE_METHOD_TSAI_LENZ:
      return HandEyeMethod::kTsaiLenz;
    case v1::HAND_EYE_METHOD_SHAH:
      return HandEyeMethod::kShah;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "method: ", static_cast<int>(m), " is not a HandEyeMethod"));
  }
}

std::string HandEyeMethodLabel(v1::HandEyeMethod m) {
  absl::StatusOr<HandEyeMethod> method = HandEyeMethodFromProto(m);
  return method.ok() ? std::string(HandEyeMethodName(*method)) : "invalid";
}

// Fields left 0 keep the library defaults.
absl::StatusOr<HandEyeNoise> NoiseFromProto(const v1::HandEyeNoise& proto) {
  HandEyeNoise noise;
  absl::StatusOr<Eigen::Vector3d> sigma = geometry::FromProto(
      proto.tracker_position_stddev_m(), "noise.tracker_position_stddev_m");
  if (!sigma.ok()) return sigma.status();
  if (!sigma->isZero(0)) {
    if (!(sigma->array() > 0).all()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "noise.tracker_position_stddev_m = (%g, %g, %g) m: every component "
          "must be > 0 (or all three 0 for the default)",
          sigma->x(), sigma->y(), sigma->z()));
    }
    noise.tracker_translation_covariance_world =
        sigma->cwiseAbs2().asDiagonal();
  }
  const std::pair<double, double*> scalars[] = {
      {proto.tracker_rotation_stddev_rad(), &noise.tracker_rotation_sigma_rad},
      {proto.robot_position_stddev_m(), &noise.robot_translation_sigma_m},
      {proto.robot_rotation_stddev_rad(), &noise.robot_rotation_sigma_rad}};
  const char* names[] = {"noise.tracker_rotation_stddev_rad",
                         "noise.robot_position_stddev_m",
                         "noise.robot_rotation_stddev_rad"};
  for (int i = 0; i < 3; ++i) {
    if (absl::Status s = CheckNonNegative(scalars[i].first, names[i], "");
        !s.ok()) {
      return s;
    }
    if (scalars[i].first > 0) *scalars[i].second = scalars[i].first;
  }
  return noise;
}

absl::StatusOr<std::vector<HandEyeSample>> HandEyeSamplesFromProto(
    const google::protobuf::RepeatedPtrField<v1::HandEyeSample>& samples) {
  // Before converting: the solver's limit holds for VerifyHandEye too.
  if (absl::Status s = service_kit::CheckCount("samples", samples.size(),
                                               calibration::kMaxHandEyeSamples);
      !s.ok()) {
    return s;
  }
  std::vector<HandEyeSample> out;
  out.reserve(samples.size());
  for (int i = 0; i < samples.size(); ++i) {
    const v1::HandEyeSample& p = samples[i];
    const std::string field = absl::StrCat("samples[", i, "]");
    HandEyeSample s;
    absl::StatusOr<Eigen::Isometry3d> B = geometry::FromProto(
        p.x_base_tool(), absl::StrCat(field, ".X_base_tool"), "base", "tool");
    if (!B.ok()) return B.status();
    absl::StatusOr<Eigen::Isometry3d> D = geometry::FromProto(
        p.x_world_eebody(), absl::StrCat(field, ".X_world_eebody"), "world",
        "ee_body");
    if (!D.ok()) return D.status();
    s.X_base_tool = *B;
    s.X_world_eebody = *D;
    if (p.tracker_position_covariance().row_major_size() > 0) {
      absl::StatusOr<Eigen::Matrix3d> cov = geometry::FromProto(
          p.tracker_position_covariance(),
          absl::StrCat(field, ".tracker_position_covariance"));
      if (!cov.ok()) return cov.status();
      s.tracker_translation_covariance_world = *cov;
    }
    out.push_back(std::move(s));
  }
  return out;
}

v1::HandEyeSampleResidual ResidualToProto(const HandEyeSampleResidual& r,
                                          bool outlier) {
  v1::HandEyeSampleResidual out;
  out.set_rotation_rad(r.rotation_rad);
  out.set_translation_m(r.translation_m);
  out.set_normalized(r.normalized);
  out.set_outlier(outlier);
  return out;
}

void FillHandEyeResponse(const HandEyeResult& r,
                         v1::SolveHandEyeResponse& response) {
  // Only the refined method has a robust loss that drops samples; the
  // closed forms use every sample (their `outlier` flags stay false).
  const bool robust = r.method == HandEyeMethod::kRefined;
  v1::HandEyeCalibration& result = *response.mutable_result();
  *result.mutable_x_world_base() =
      geometry::ToProto(r.X_world_base, "world", "base");
  *result.mutable_x_tool_eebody() =
      geometry::ToProto(r.X_tool_eebody, "tool", "ee_body");
  result.set_rotation_rms_rad(r.rms_rotation_rad);
  result.set_translation_rms_m(r.rms_translation_m);
  const int n = static_cast<int>(r.samples.size());
  result.set_samples_used(
      robust ? n - static_cast<int>(r.outlier_indices.size()) : n);
  if (robust) {
    for (int i : r.outlier_indices) result.add_outlier_samples(i);
  }
  if (r.has_covariance) {
    for (int row = 0; row < 6; ++row) {
      for (int col = 0; col < 6; ++col) {
        result.add_x_world_base_covariance(r.covariance_world_base(row, col));
        result.add_x_tool_eebody_covariance(r.covariance_tool_eebody(row, col));
      }
    }
  }
  double cost = 0;
  for (const HandEyeSampleResidual& s : r.samples) {
    const bool outlier = robust && s.outlier;
    *response.add_residuals() = ResidualToProto(s, outlier);
    if (!outlier) cost += 0.5 * s.normalized * s.normalized;
  }
  v1::HandEyeDiagnostics& d = *response.mutable_diagnostics();
  d.set_noise_scale(r.diagnostics.noise_scale);
  d.set_degrees_of_freedom(r.diagnostics.degrees_of_freedom);
  switch (r.diagnostics.noise_model_fit) {
    case HandEyeDiagnostics::NoiseModelFit::kConsistent:
      d.set_noise_model_fit(v1::NOISE_MODEL_FIT_CONSISTENT);
      break;
    case HandEyeDiagnostics::NoiseModelFit::kTooOptimistic:
      d.set_noise_model_fit(v1::NOISE_MODEL_FIT_TOO_OPTIMISTIC);
      break;
    case HandEyeDiagnostics::NoiseModelFit::kTooPessimistic:
      d.set_noise_model_fit(v1::NOISE_MODEL_FIT_TOO_PESSIMISTIC);
      break;
  }
  d.set_usable_pairs(r.diagnostics.num_pairs_used);
  d.set_rotation_axis_spread(r.diagnostics.axis_singular_values(2));
  d.set_smallest_rotation_rad(r.diagnostics.min_pair_rotation_rad);
  if (robust) {
    d.set_iterations(r.diagnostics.iterations);
    // Ceres' cost at the estimate: half the sum of squared whitened
    // residuals of the samples kept.
    d.set_final_cost(cost);
  }
}

// -------------------------------------------------------------- pivot --

absl::StatusOr<PivotMethod> PivotMethodFromProto(v1::PivotMethod m) {
  switch (m) {
    case v1::PIVOT_METHOD_UNSPECIFIED:
    case v1::PIVOT_METHOD_LEAST_SQUARES:
      return PivotMethod::kLeastSquares;
    case v1::PIVOT_METHOD_DIFFERENCE:
      return PivotMethod::kDifference;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "method: ", static_cast<int>(m), " is not a PivotMethod"));
  }
}

std::string PivotMethodLabel(v1::PivotMethod m) {
  absl::StatusOr<PivotMethod> method = PivotMethodFromProto(m);
  return method.ok() ? std::string(PivotMethodName(*method)) : "invalid";
}

absl::StatusOr<PivotOptions> PivotOptionsFromProto(
    const v1::SolvePivotRequest& request) {
  PivotOptions options;
  absl::StatusOr<PivotMethod> method = PivotMethodFromProto(request.method());
  if (!method.ok()) return method.status();
  options.method = *method;
  const double trim = request.trim_factor();
  if (trim == 0) {
    options.trim_outliers = false;
  } else if (!std::isfinite(trim) || !(trim > 1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "trim_factor = %g: must be 0 (no trimming) or > 1 (a multiple of the "
        "median error)",
        trim));
  } else {
    options.trim_outliers = true;
    options.trim_median_factor = trim;
  }
  const double range = request.min_rotation_range_rad();
  if (!std::isfinite(range) || range < 0 || range > kPi) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "min_rotation_range_rad = %g: must be in [0, pi] (0 = 15 deg)", range));
  }
  if (range > 0) options.min_rotation_range_rad = range;
  return options;
}

}  // namespace

absl::StatusOr<ParsedOptions> ValidateOptions(
    const CalibrationOptions& options) {
  if (options.database_path().empty()) {
    return absl::InvalidArgumentError(
        "database_path: empty; name the SQLite file of the calibration store");
  }
  ParsedOptions parsed;
  if (options.has_x_flange_tool()) {
    absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(
        options.x_flange_tool(), "X_flange_tool", "flange", "tool");
    if (!X.ok()) return X.status();
    parsed.X_flange_tool = *X;
    parsed.has_X_flange_tool = true;
  }
  if (!options.motion_address().empty()) {
    if (absl::Status s = service_kit::CheckAddress(options.motion_address(),
                                                   "motion_address");
        !s.ok()) {
      return s;
    }
  }
  if (!(options.motion_timeout_s() >= 0) ||
      !std::isfinite(options.motion_timeout_s())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "motion_timeout_s = %g: must be >= 0 seconds (0 = 5 s)",
        options.motion_timeout_s()));
  }
  return parsed;
}

CalibrationServiceImpl::CalibrationServiceImpl(
    std::unique_ptr<CalibrationStore> store,
    kinematics::Kr210Kinematics kinematics,
    std::shared_ptr<services::ToolSource> tool, service_kit::Metrics& metrics)
    : store_(std::move(store)),
      kinematics_(std::move(kinematics)),
      tool_(std::move(tool)),
      solves_(metrics.AddCounter(
          "solves_total",
          "Calibration solves by kind, method and status code")),
      records_(metrics.AddGauge("records",
                                "Calibration records in the store by kind")) {
  UpdateRecordGauges();
}

void CalibrationServiceImpl::CountSolve(const char* kind,
                                        const std::string& method,
                                        const absl::Status& status) {
  solves_
      .With({{"kind", kind},
             {"method", method},
             {"code", absl::StatusCodeToString(status.code())}})
      .Increment();
}

void CalibrationServiceImpl::UpdateRecordGauges() {
  for (v1::CalibrationKind kind :
       {v1::CALIBRATION_KIND_HAND_EYE, v1::CALIBRATION_KIND_PROBE_TIP,
        v1::CALIBRATION_KIND_PAYLOAD}) {
    absl::StatusOr<int64_t> n = store_->Count(kind);
    if (n.ok()) {
      records_.With({{"kind", *CalibrationKindName(kind)}})
          .Set(static_cast<double>(*n));
    }
  }
}

// ------------------------------------------------------------ handlers --

grpc::Status CalibrationServiceImpl::SolveHandEye(
    grpc::ServerContext* context, const v1::SolveHandEyeRequest* request,
    v1::SolveHandEyeResponse* response) {
  const absl::Status status = DoSolveHandEye(
      *request, service_kit::InterruptOf(*context, "SolveHandEye"), *response);
  CountSolve("hand_eye", HandEyeMethodLabel(request->method()), status);
  return service_kit::ToGrpcStatus(status);
}

absl::Status CalibrationServiceImpl::DoSolveHandEye(
    const v1::SolveHandEyeRequest& request,
    std::function<absl::Status()> check_interrupt,
    v1::SolveHandEyeResponse& response) {
  HandEyeOptions options;
  options.check_interrupt = std::move(check_interrupt);
  absl::StatusOr<HandEyeMethod> method =
      HandEyeMethodFromProto(request.method());
  if (!method.ok()) return method.status();
  options.method = *method;
  absl::StatusOr<HandEyeNoise> noise = NoiseFromProto(request.noise());
  if (!noise.ok()) return noise.status();
  options.noise = *noise;
  if (absl::Status s = CheckActivate(request.store(), request.activate());
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          CalibrationStore::CheckText(request.created_by(), request.note());
      !s.ok()) {
    return s;
  }
  absl::StatusOr<std::vector<HandEyeSample>> samples =
      HandEyeSamplesFromProto(request.samples());
  if (!samples.ok()) return samples.status();

  absl::StatusOr<HandEyeResult> result =
      calibration::SolveHandEye(*samples, options);
  if (!result.ok()) return result.status();
  FillHandEyeResponse(*result, response);

  if (request.store()) {
    v1::CalibrationRecord record;
    record.set_kind(v1::CALIBRATION_KIND_HAND_EYE);
    record.set_method(std::string(HandEyeMethodName(result->method)));
    *record.mutable_hand_eye() = response.result();
    v1::CalibrationInputs inputs;
    *inputs.mutable_hand_eye() = request;
    absl::StatusOr<v1::CalibrationRecord> stored =
        StoreSolved(std::move(record), inputs, request.created_by(),
                    request.note(), request.activate());
    if (!stored.ok()) return stored.status();
    *response.mutable_record() = *std::move(stored);
  }
  return absl::OkStatus();
}

grpc::Status CalibrationServiceImpl::SolvePivot(
    grpc::ServerContext*, const v1::SolvePivotRequest* request,
    v1::SolvePivotResponse* response) {
  const absl::Status status = DoSolvePivot(*request, *response);
  CountSolve("probe_tip", PivotMethodLabel(request->method()), status);
  return service_kit::ToGrpcStatus(status);
}

absl::Status CalibrationServiceImpl::DoSolvePivot(
    const v1::SolvePivotRequest& request, v1::SolvePivotResponse& response) {
  if (request.probe_body().empty()) {
    return absl::InvalidArgumentError(
        "probe_body: empty; name the probe's rigid body (e.g. \"probe\")");
  }
  if (absl::Status s =
          service_kit::CheckLength("probe_body", request.probe_body(), 64);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          CalibrationStore::CheckText(request.created_by(), request.note());
      !s.ok()) {
    return s;
  }
  if (absl::Status s = service_kit::CheckCount(
          "samples", request.samples_size(), calibration::kMaxPivotSamples);
      !s.ok()) {
    return s;
  }
  absl::StatusOr<PivotOptions> options = PivotOptionsFromProto(request);
  if (!options.ok()) return options.status();
  if (absl::Status s = CheckActivate(request.store(), request.activate());
      !s.ok()) {
    return s;
  }
  std::vector<Eigen::Isometry3d> X_world_probebody;
  X_world_probebody.reserve(request.samples_size());
  for (int i = 0; i < request.samples_size(); ++i) {
    absl::StatusOr<Eigen::Isometry3d> X = geometry::FromProto(
        request.samples(i), absl::StrCat("samples[", i, "]"), "world");
    if (!X.ok()) return X.status();
    X_world_probebody.push_back(*X);
  }

  absl::StatusOr<PivotResult> r =
      calibration::SolvePivot(X_world_probebody, *options);
  if (!r.ok()) return r.status();
  v1::ProbeTipCalibration& result = *response.mutable_result();
  result.set_probe_body(request.probe_body());
  *result.mutable_p_probebody_tip() = geometry::ToProto(r->p_probebody_tip);
  *result.mutable_p_world_pivot() = geometry::ToProto(r->p_world_pivot);
  result.set_rms_3d_m(r->rms_3d_m);
  result.set_mean_distance_m(r->mean_distance_m);
  *result.mutable_rms_per_axis_m() =
      geometry::ToProto(Eigen::Vector3d(r->rms_x_m, r->rms_y_m, r->rms_z_m));
  result.set_samples_used(r->num_samples_used);
  for (int i : r->dropped_indices) result.add_trimmed_samples(i);
  result.set_rotation_range_rad(r->rotation_range_rad);
  for (double e : r->sample_error_m) response.add_sample_error_m(e);
  response.set_condition_number(r->condition_number);
  *response.mutable_residual_covariance() =
      geometry::ToProto(r->residual_covariance_world);
  response.set_residual_sigma_m(r->residual_sigma_m);
  *response.mutable_tip_covariance() =
      geometry::ToProto(r->tip_covariance_probebody);
  *response.mutable_pivot_covariance() =
      geometry::ToProto(r->pivot_covariance_world);

  if (request.store()) {
    v1::CalibrationRecord record;
    record.set_kind(v1::CALIBRATION_KIND_PROBE_TIP);
    record.set_method(std::string(PivotMethodName(r->method)));
    *record.mutable_probe_tip() = result;
    v1::CalibrationInputs inputs;
    *inputs.mutable_probe_tip() = request;
    absl::StatusOr<v1::CalibrationRecord> stored =
        StoreSolved(std::move(record), inputs, request.created_by(),
                    request.note(), request.activate());
    if (!stored.ok()) return stored.status();
    *response.mutable_record() = *std::move(stored);
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::CalibrationRecord> CalibrationServiceImpl::StoreSolved(
    v1::CalibrationRecord record, const v1::CalibrationInputs& inputs,
    const std::string& created_by, const std::string& note, bool activate) {
  record.set_created_by(created_by);
  record.set_note(note);
  absl::StatusOr<v1::CalibrationRecord> stored =
      store_->Add(record, inputs, activate);
  if (stored.ok()) UpdateRecordGauges();
  return stored;
}

grpc::Status CalibrationServiceImpl::VerifyHandEye(
    grpc::ServerContext*, const v1::VerifyHandEyeRequest* request,
    v1::VerifyHandEyeResponse* response) {
  return service_kit::ToGrpcStatus(DoVerifyHandEye(*request, *response));
}

absl::Status CalibrationServiceImpl::DoVerifyHandEye(
    const v1::VerifyHandEyeRequest& request,
    v1::VerifyHandEyeResponse& response) {
  if (absl::Status s = CheckNonNegative(request.max_translation_error_m(),
                                        "max_translation_error_m", "m");
      !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckNonNegative(request.max_rotation_error_rad(),
                                        "max_rotation_error_rad", "rad");
      !s.ok()) {
    return s;
  }
  const double max_t = request.max_translation_error_m() > 0
                           ? request.max_translation_error_m()
                           : kDefaultMaxTranslationErrorM;
  const double max_r = request.max_rotation_error_rad() > 0
                           ? request.max_rotation_error_rad()
                           : kDefaultMaxRotationErrorRad;
  if (request.samples().empty()) {
    return absl::InvalidArgumentError(
        "samples: empty; give at least one robot/tracker sample to verify");
  }
  absl::StatusOr<std::vector<HandEyeSample>> samples =
      HandEyeSamplesFromProto(request.samples());
  if (!samples.ok()) return samples.status();

  absl::StatusOr<StoredCalibration> stored =
      request.calibration_id().empty()
          ? store_->GetActive(v1::CALIBRATION_KIND_HAND_EYE, true)
          : store_->Get(request.calibration_id(), true);
  if (!stored.ok()) {
    if (!absl::IsNotFound(stored.status())) return stored.status();
    if (request.calibration_id().empty()) {
      return absl::FailedPreconditionError(
          "calibration_id: empty and no hand_eye calibration is active; "
          "activate one or name a record");
    }
    return WithField(stored.status(), "calibration_id");
  }
  const v1::CalibrationRecord& record = stored->record;
  if (record.kind() != v1::CALIBRATION_KIND_HAND_EYE ||
      !record.has_hand_eye()) {
    return absl::FailedPreconditionError(
        absl::StrCat("calibration_id: \"", record.id(), "\" is a ",
                     v1::CalibrationKind_Name(record.kind()),
                     " record; VerifyHandEye needs a hand-eye record"));
  }
  absl::StatusOr<Eigen::Isometry3d> A = geometry::FromProto(
      record.hand_eye().x_world_base(), "X_world_base", "world", "base");
  absl::StatusOr<Eigen::Isometry3d> C = geometry::FromProto(
      record.hand_eye().x_tool_eebody(), "X_tool_eebody", "tool", "ee_body");
  if (!A.ok() || !C.ok()) {
    return absl::DataLossError(absl::StrCat(
        "stored record \"", record.id(),
        "\" is damaged: ", (!A.ok() ? A.status() : C.status()).message()));
  }
  HandEyeNoise noise;
  if (stored->inputs.has_hand_eye()) {
    absl::StatusOr<HandEyeNoise> n =
        NoiseFromProto(stored->inputs.hand_eye().noise());
    if (n.ok()) noise = *n;
  }

  absl::StatusOr<std::vector<HandEyeSampleResidual>> residuals =
      HandEyeResiduals(*samples, *A, *C, noise);
  if (!residuals.ok()) {
    return WithField(residuals.status(),
                     "samples (with the record's noise model)");
  }
  response.set_calibration_id(record.id());
  double sum_t2 = 0, sum_r2 = 0;
  bool passed = true;
  for (const HandEyeSampleResidual& r : *residuals) {
    const bool outside = r.translation_m > max_t || r.rotation_rad > max_r;
    passed = passed && !outside;
    *response.add_residuals() = ResidualToProto(r, outside);
    sum_t2 += r.translation_m * r.translation_m;
    sum_r2 += r.rotation_rad * r.rotation_rad;
  }
  const double n = static_cast<double>(samples->size());
  response.set_translation_rms_m(std::sqrt(sum_t2 / n));
  response.set_rotation_rms_rad(std::sqrt(sum_r2 / n));
  response.set_passed(passed);
  return absl::OkStatus();
}

grpc::Status CalibrationServiceImpl::GenerateHandEyePoses(
    grpc::ServerContext*, const v1::GenerateHandEyePosesRequest* request,
    v1::GenerateHandEyePosesResponse* response) {
  return service_kit::ToGrpcStatus(DoGenerateHandEyePoses(*request, *response));
}

absl::Status CalibrationServiceImpl::DoGenerateHandEyePoses(
    const v1::GenerateHandEyePosesRequest& request,
    v1::GenerateHandEyePosesResponse& response) {
  absl::StatusOr<Eigen::Isometry3d> nominal = geometry::FromProto(
      request.x_base_tool_nominal(), "X_base_tool_nominal", "base", "tool");
  if (!nominal.ok()) return nominal.status();

  CalibrationPoseOptions options;
  const int full = NumCalibrationPoseCandidates(options);
  options.include_half_angle = true;
  const int most = NumCalibrationPoseCandidates(options);
  if (request.count() < 3 || request.count() > static_cast<uint32_t>(most)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "count = %d: must be in [3, %d] (the nominal pose and 26 tilts at the "
        "full and at half the angle)",
        request.count(), most));
  }
  options.include_half_angle = request.count() > static_cast<uint32_t>(full);
  options.max_poses = static_cast<int>(request.count());

  const double rotation = request.max_rotation_rad();
  if (!std::isfinite(rotation) || rotation < 0 || rotation >= kPi) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_rotation_rad = %g: must be in [0, pi) (0 = 20 deg)", rotation));
  }
  options.rotation_angle_rad =
      rotation > 0 ? rotation : kDefaultPoseRotationRad;
  if (absl::Status s = CheckNonNegative(request.max_translation_m(),
                                        "max_translation_m", "m");
      !s.ok()) {
    return s;
  }
  options.translation_step_m = request.max_translation_m() > 0
                                   ? request.max_translation_m()
                                   : kDefaultPoseTranslationM;

  absl::StatusOr<Eigen::Vector3d> normal =
      geometry::FromProto(request.marker_normal_tool(), "marker_normal_tool");
  if (!normal.ok()) return normal.status();
  absl::StatusOr<Eigen::Vector3d> towards_cameras = geometry::FromProto(
      request.camera_direction_base(), "camera_direction_base");
  if (!towards_cameras.ok()) return towards_cameras.status();
  if (normal->isZero(0)) {
    options.max_view_angle_rad = kPi;  // no facing filter
  } else {
    if (towards_cameras->isZero(0)) {
      return absl::InvalidArgumentError(
          "camera_direction_base: not set; it is needed with "
          "marker_normal_tool (the direction from the robot towards the "
          "cameras, in base)");
    }
    options.marker_normal_tool = *normal;
    options.camera_viewing_direction_base = -*towards_cameras;
    const double angle = request.max_marker_angle_rad();
    if (!std::isfinite(angle) || angle < 0 || angle > kPi) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "max_marker_angle_rad = %g: must be in [0, pi] (0 = 60 deg)", angle));
    }
    if (angle > 0) options.max_view_angle_rad = angle;
  }

  absl::StatusOr<Eigen::Isometry3d> tool = tool_->X_flange_tool();
  if (!tool.ok()) return tool.status();
  kinematics::IkOptions ik;
  ik.X_flange_tool = *tool;
  const ReachabilityPredicate reachable = [&](const Eigen::Isometry3d& X) {
    return kinematics_.CheckReachable(X, ik).ok();
  };
  absl::StatusOr<CalibrationPoseSet> poses =
      GenerateCalibrationPoses(*nominal, options, reachable);
  if (!poses.ok()) return poses.status();

  geometry::Joints previous = kinematics::HomeJoints();
  for (size_t i = 0; i < poses->X_base_tool.size(); ++i) {
    const Eigen::Isometry3d& X = poses->X_base_tool[i];
    absl::StatusOr<geometry::Joints> q =
        kinematics_.InverseNearest(X, previous, ik);
    if (!q.ok()) {
      return absl::InternalError(absl::StrCat(
          "pose ", i, " passed the reachability check but has no IK solution: ",
          q.status().message()));
    }
    *response.add_x_base_tool() = geometry::ToProto(X, "base", "tool");
    *response.add_joints() = geometry::ToProto(*q);
    previous = *q;
  }
  return absl::OkStatus();
}

grpc::Status CalibrationServiceImpl::GetCalibration(
    grpc::ServerContext*, const v1::GetCalibrationRequest* request,
    v1::GetCalibrationResponse* response) {
  return service_kit::ToGrpcStatus(DoGetCalibration(*request, *response));
}

absl::Status CalibrationServiceImpl::DoGetCalibration(
    const v1::GetCalibrationRequest& request,
    v1::GetCalibrationResponse& response) {
  absl::StatusOr<StoredCalibration> stored;
  if (!request.id().empty()) {
    stored = store_->Get(request.id(), request.include_inputs());
    if (!stored.ok()) {
      return absl::IsNotFound(stored.status())
                 ? WithField(stored.status(), "id")
                 : stored.status();
    }
    if (request.kind() != v1::CALIBRATION_KIND_UNSPECIFIED &&
        request.kind() != stored->record.kind()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "kind: ", v1::CalibrationKind_Name(request.kind()), ", but record \"",
          service_kit::Echo(request.id()), "\" is ",
          v1::CalibrationKind_Name(stored->record.kind())));
    }
  } else {
    if (request.kind() == v1::CALIBRATION_KIND_UNSPECIFIED) {
      return absl::InvalidArgumentError(
          "id: empty and kind: unspecified; give a record id, or a kind to "
          "get its active record");
    }
    stored = store_->GetActive(request.kind(), request.include_inputs());
    if (!stored.ok()) {
      return absl::IsNotFound(stored.status())
                 ? WithField(stored.status(), "kind")
                 : stored.status();
    }
  }
  *response.mutable_record() = std::move(stored->record);
  if (request.include_inputs()) {
    *response.mutable_inputs() = std::move(stored->inputs);
  }
  return absl::OkStatus();
}

grpc::Status CalibrationServiceImpl::ListCalibrations(
    grpc::ServerContext*, const v1::ListCalibrationsRequest* request,
    v1::ListCalibrationsResponse* response) {
  absl::StatusOr<CalibrationPage> page = store_->List(
      request->kind(), request->page_size(), request->page_token());
  if (!page.ok()) return service_kit::ToGrpcStatus(page.status());
  for (v1::CalibrationRecord& record : page->records) {
    *response->add_records() = std::move(record);
  }
  response->set_next_page_token(page->next_page_token);
  return grpc::Status::OK;
}

grpc::Status CalibrationServiceImpl::ActivateCalibration(
    grpc::ServerContext*, const v1::ActivateCalibrationRequest* request,
    v1::CalibrationRecord* response) {
  if (request->id().empty()) {
    return service_kit::ToGrpcStatus(absl::InvalidArgumentError(
        "id: empty; give the record id (e.g. \"hand_eye-000007\")"));
  }
  absl::StatusOr<v1::CalibrationRecord> record =
      store_->Activate(request->id());
  if (!record.ok()) {
    return service_kit::ToGrpcStatus(absl::IsNotFound(record.status())
                                         ? WithField(record.status(), "id")
                                         : record.status());
  }
  *response = *std::move(record);
  return grpc::Status::OK;
}

// ------------------------------------------------------------- Create --

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CalibrationOptions& options, const ParsedOptions& parsed,
    service_kit::ServiceHost& host) {
  absl::StatusOr<kinematics::Kr210Kinematics> kinematics =
      kinematics::Kr210Kinematics::Create();
  if (!kinematics.ok()) return kinematics.status();
  absl::StatusOr<std::unique_ptr<CalibrationStore>> store =
      CalibrationStore::Open(options.database_path());
  if (!store.ok()) return store.status();
  // The tool from its owner, motion, when it is configured.
  std::shared_ptr<services::ToolSource> tool = services::MakeToolSource(
      options.motion_address(),
      absl::Seconds(options.motion_timeout_s() > 0 ? options.motion_timeout_s()
                                                   : 5.0),
      parsed.has_X_flange_tool
          ? std::optional<Eigen::Isometry3d>(parsed.X_flange_tool)
          : std::nullopt,
      "calibration");
  auto instance =
      std::make_unique<service_kit::OwningInstance<CalibrationServiceImpl>>(
          *std::move(store), *std::move(kinematics), std::move(tool),
          host.metrics());
  host.AddService(&instance->service,
                  visforce::v1::CalibrationService::service_full_name());
  return instance;
}

}  // namespace visforce::calibration
