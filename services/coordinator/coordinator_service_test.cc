// The coordinator against an in-process fake of the other services (the
// same CellServices interface RemoteCellServices implements), served over
// gRPC on port 0; an operator thread watches the job and acts on prompts.
#include "services/coordinator/coordinator_service.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "libs/service_kit/client/http_get.h"
#include "libs/service_kit/grpc_client_env.h"
#include "libs/service_kit/metrics.h"

namespace visforce::coordinator {
namespace {

using ::testing::HasSubstr;

v1::Pose Identity(const char* parent, const char* child) {
  v1::Pose p;
  p.set_parent_frame(parent);
  p.set_child_frame(child);
  p.mutable_orientation()->set_w(1);
  return p;
}

// The other services, scripted. Calls that reach the robot are counted;
// `block_*` calls wait until CancelCalls.
class FakeCell : public CellServices {
 public:
  absl::Status tracking_error;       // TrackingStatus fails with it
  absl::Status move_error;           // MoveJoints fails with it ...
  int fail_move_at = -1;             // ... at this move (0-based)
  bool rsi_down = false;             // GetState: no RSI link
  double registration_rms_m = 0.0004;
  bool block_measure = false;        // MeasurePointSet blocks (abort test)
  int measure_lost_at = -1;          // metrology lost at this prompt (0-based)
  absl::Status approach_error;       // e.g. motion's UNIMPLEMENTED
  absl::Status payload_error;        // IdentifyPayload fails with it
  std::atomic<uint32_t> wrench_status{0};  // GetWrench's status word
  bool held_payload = false;         // sensor already has a payload model

  std::atomic<int> moves{0}, stops{0}, executes{0}, approaches{0},
      inserts{0}, cancels{0};

  // The operator put the probe into the prompted hole.
  void PlaceProbe() {
    absl::MutexLock lock(&mu_);
    ++placed_;
  }
  bool measuring() {
    absl::MutexLock lock(&mu_);
    return measuring_;
  }

  absl::StatusOr<v1::TrackingStatus> TrackingStatus() override {
    if (!tracking_error.ok()) return tracking_error;
    v1::TrackingStatus s;
    s.set_connected(true);
    s.set_frame_rate_hz(120);
    return s;
  }
  absl::StatusOr<v1::ListRigidBodiesResponse> ListRigidBodies() override {
    v1::ListRigidBodiesResponse r;
    for (const char* name : {"ee_body", "probe_body"}) {
      auto* b = r.add_bodies();
      b->mutable_definition()->set_name(name);
      b->set_tracked(true);
    }
    return r;
  }
  absl::StatusOr<v1::GetPoseResponse> GetPose(
      const v1::GetPoseRequest& request) override {
    v1::GetPoseResponse r;
    *r.mutable_x_world_body() = Identity("world", request.body().c_str());
    r.mutable_stability()->set_mean_marker_error_m(0.0002);
    return r;
  }
  absl::StatusOr<v1::GetWrenchResponse> GetWrench(
      const v1::GetWrenchRequest&) override {
    v1::GetWrenchResponse r;
    r.mutable_mean()->mutable_f_sensor()->mutable_force()->set_z(-294.3);
    r.mutable_mean()->set_status_word(wrench_status);
    return r;
  }
  absl::StatusOr<v1::IdentifyPayloadResponse> IdentifyPayload(
      const v1::IdentifyPayloadRequest& request) override {
    payload_samples_ = request.samples_size();
    payload_applied_ = request.apply();
    if (!payload_error.ok()) return payload_error;
    v1::IdentifyPayloadResponse r;
    r.mutable_payload()->set_mass_kg(30.01);
    r.mutable_payload()->mutable_p_sensor_com()->set_z(0.21);
    return r;
  }
  absl::StatusOr<v1::PayloadModel> GetPayload() override {
    if (!held_payload) return absl::NotFoundError("no payload model set");
    v1::PayloadModel p;
    p.set_mass_kg(29.9);
    return p;
  }
  absl::StatusOr<v1::GenerateHandEyePosesResponse> GenerateHandEyePoses(
      const v1::GenerateHandEyePosesRequest& request) override {
    hand_eye_nominal_ = request.x_base_tool_nominal();
    v1::GenerateHandEyePosesResponse r;
    for (uint32_t i = 0; i < request.count(); ++i) {
      *r.add_x_base_tool() = Identity("base", "tool");
      r.add_joints()->add_positions(0.1 * i);
    }
    return r;
  }
  absl::StatusOr<v1::SolveHandEyeResponse> SolveHandEye(
      const v1::SolveHandEyeRequest& request) override {
    samples_ = request.samples_size();
    v1::SolveHandEyeResponse r;
    r.mutable_record()->set_id("hand_eye-000007");
    r.mutable_result()->set_translation_rms_m(0.0003);
    return r;
  }
  absl::StatusOr<v1::VerifyHandEyeResponse> VerifyHandEye(
      const v1::VerifyHandEyeRequest&) override {
    v1::VerifyHandEyeResponse r;
    r.set_passed(true);
    return r;
  }
  absl::StatusOr<v1::GetCalibrationResponse> GetCalibration(
      const v1::GetCalibrationRequest& request) override {
    v1::GetCalibrationResponse r;
    if (request.kind() == v1::CALIBRATION_KIND_PROBE_TIP) {
      r.mutable_record()->set_id("probe_tip-000003");
      r.mutable_record()->mutable_probe_tip()->set_probe_body("probe_body");
      return r;
    }
    r.mutable_record()->set_id(request.id().empty() ? "hand_eye-000001"
                                                    : request.id());
    auto* he = r.mutable_record()->mutable_hand_eye();
    *he->mutable_x_world_base() = Identity("world", "base");
    *he->mutable_x_tool_eebody() = Identity("tool", "ee_body");
    for (int i = 0; i < 36; ++i) {
      // 0.2 mm translation sigma on the base, nothing else.
      he->add_x_world_base_covariance(i % 7 == 0 && i < 18 ? 4e-8 : 0);
      he->add_x_tool_eebody_covariance(0);
    }
    return r;
  }
  absl::StatusOr<v1::SolvePivotResponse> CalibrateProbe(
      const v1::CalibrateProbeRequest&) override {
    v1::SolvePivotResponse r;
    r.mutable_record()->set_id("probe_tip-000004");
    r.set_residual_sigma_m(0.0001);
    return r;
  }
  absl::StatusOr<v1::PointSet> MeasurePointSet(
      const v1::MeasurePointSetRequest& request,
      const std::function<void(const v1::MeasurePointSetEvent&)>& on_event)
      override {
    v1::PointSet set;
    set.set_name(request.set_name());
    int want = 0;
    for (const std::string& name : request.point_names()) {
      v1::MeasurePointSetEvent prompt;
      prompt.set_prompt(absl::StrCat("probe into ", name));
      on_event(prompt);
      if (want == measure_lost_at) {
        return absl::UnavailableError(
            "metrology at x (metrology_address) is unreachable "
            "(MeasurePointSet): Socket closed");
      }
      ++want;
      absl::MutexLock lock(&mu_);
      measuring_ = true;
      auto ready = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return cancelled_ || (!block_measure && placed_ >= want);
      };
      mu_.Await(absl::Condition(&ready));
      measuring_ = false;
      if (cancelled_) {
        return absl::CancelledError(
            "MeasurePointSet at metrology at x (metrology_address) was "
            "cancelled");
      }
      mu_.Unlock();
      v1::MeasurePointSetEvent point;
      auto* p = point.mutable_point()->mutable_point_world();
      p->set_name(name);
      p->mutable_position()->set_x(0.1 * want);
      *set.add_points_world() = *p;
      on_event(point);
      mu_.Lock();
    }
    v1::MeasurePointSetEvent done;
    *done.mutable_completed() = set;
    on_event(done);
    return set;
  }
  absl::StatusOr<v1::RegisterPointSetsResponse> RegisterPointSets(
      const v1::RegisterPointSetsRequest& request) override {
    v1::RegisterPointSetsResponse r;
    r.mutable_workpiece_to_mount()->set_frame("world");
    r.mutable_workpiece_to_mount()->mutable_rotation()->set_w(1);
    for (const auto& p : request.workpiece_points()) {
      auto* e = r.add_errors();
      e->set_name(p.name());
      e->mutable_error()->set_x(0.0003);
      e->mutable_error()->set_z(0.0025);  // along the insertion axis
    }
    r.set_rms_3d_m(registration_rms_m);
    return r;
  }
  absl::StatusOr<v1::TargetPose> ComputeTargetPose(
      const v1::ComputeTargetPoseRequest&) override {
    v1::TargetPose t;
    *t.mutable_x_base_tool_target() = Identity("base", "tool");
    t.set_reachable(true);
    return t;
  }
  absl::StatusOr<v1::ApproachPlan> PlanApproach(
      const v1::PlanApproachRequest&) override {
    v1::ApproachPlan p;
    p.set_duration_s(4);
    p.add_waypoints()->set_name("standoff");
    return p;
  }
  absl::StatusOr<v1::RobotState> GetState() override {
    v1::RobotState s;
    // 12 mm before the (identity) target along tool z: where an approach
    // stops at the pins.
    *s.mutable_x_base_tool() = Identity("base", "tool");
    s.mutable_x_base_tool()->mutable_position()->set_z(-0.012);
    *s.mutable_x_flange_tool() = Identity("flange", "tool");
    *s.mutable_x_flange_sensor() = Identity("flange", "sensor");
    s.mutable_joints()->add_positions(0);
    if (rsi_down) {
      // What motion answers before its first telegram: no pose at all.
      v1::RobotState down;
      down.set_mode(v1::MOTION_MODE_DISCONNECTED);
      down.mutable_rsi()->set_last_telegram_age_s(-1);
      down.mutable_rsi()->set_listen_address("127.0.0.1:49152");
      return down;
    }
    return s;
  }
  absl::StatusOr<v1::MoveResult> MoveJoints(
      const v1::MoveJointsRequest&) override {
    if (Refusing()) return absl::CancelledError("MoveJoints cancelled");
    const int n = moves++;
    if (n == fail_move_at) return move_error;
    return v1::MoveResult();
  }
  absl::StatusOr<v1::MoveResult> ExecuteTrajectory(
      const v1::ExecuteTrajectoryRequest&) override {
    ++executes;
    return v1::MoveResult();
  }
  absl::StatusOr<v1::ApproachEvent> Approach(
      const v1::ApproachRequest&,
      const std::function<void(const v1::ApproachEvent&)>& on_event) override {
    ++approaches;
    if (!approach_error.ok()) return approach_error;
    // The hold at the start, a move, a 35 N jolt 42 mm out held for two
    // cycles, the move on, the contact.
    const auto event = [&](bool holding, double remaining_m, double f_n) {
      v1::ApproachEvent e;
      e.set_holding_load(holding);
      e.set_remaining_m(remaining_m);
      e.mutable_f_tool()->mutable_force()->set_z(f_n);
      on_event(e);
    };
    event(true, 0.05, 20);
    event(false, 0.045, 1);
    event(true, 0.042, 35);
    event(true, 0.042, 10);
    event(false, 0.041, 1);
    v1::ApproachEvent e;
    e.set_contact(true);
    e.mutable_f_tool()->mutable_force()->set_z(31);
    on_event(e);
    return e;
  }
  absl::StatusOr<v1::InsertEvent> Insert(
      const v1::InsertRequest& request,
      const std::function<void(const v1::InsertEvent&)>& on_event) override {
    ++inserts;
    insert_force_threshold_ = request.force_threshold_n();
    insert_request_ = request;
    v1::InsertEvent e;
    for (int i = 1; i <= 3; ++i) {
      e.set_depth_m(0.01 * i);
      e.set_seated(i == 3);
      e.mutable_f_tool()->mutable_force()->set_z(20 + i);
      on_event(e);
    }
    return e;
  }
  absl::StatusOr<v1::StopResponse> Stop(const std::string&) override {
    ++stops;
    return v1::StopResponse();
  }
  void CancelCalls() override {
    ++cancels;
    absl::MutexLock lock(&mu_);
    cancelled_ = true;
  }
  void ResumeCalls() override {
    absl::MutexLock lock(&mu_);
    cancelled_ = false;
  }

  int samples_ = 0;
  double insert_force_threshold_ = 0;
  v1::InsertRequest insert_request_;
  v1::Pose hand_eye_nominal_;
  int payload_samples_ = 0;
  bool payload_applied_ = false;

 private:
  bool Refusing() {
    absl::MutexLock lock(&mu_);
    return cancelled_;
  }
  absl::Mutex mu_;
  int placed_ ABSL_GUARDED_BY(mu_) = 0;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool measuring_ ABSL_GUARDED_BY(mu_) = false;
};

std::string TempPath(const std::string& name) {
  const std::string path = absl::StrCat(::testing::TempDir(), "/coordinator_",
                                        name, "_", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove((path + suffix).c_str());
  }
  return path;
}

v1::JobSpec Spec() {
  v1::JobSpec spec;
  spec.set_workpiece_id("wp-1");
  for (const char* h : {"hole_01", "hole_02", "hole_03", "hole_04"}) {
    spec.add_hole_names(h);
  }
  spec.add_pin_holes("hole_01");
  spec.add_pin_holes("hole_04");
  spec.set_force_threshold_n(25);
  return spec;
}

class CoordinatorTest : public ::testing::Test {
 protected:
  void SetUp() override { Serve(TempPath(::testing::UnitTest::GetInstance()->current_test_info()->name())); }
  void TearDown() override { StopServing(); }

  void Serve(const std::string& db) {
    db_ = db;
    CoordinatorOptions o = DefaultOptions();
    o.set_database_path(db);
    o.set_report_dir(db + "_reports");
    o.mutable_hand_eye_poses()->set_count(4);
    // A cell whose pins have 20 mm shanks: its Insert template says so.
    o.mutable_insert()->set_shank_length_m(0.020);
    ASSERT_TRUE(ValidateOptions(o).ok());
    auto store = JobStore::Open(db);
    ASSERT_TRUE(store.ok()) << store.status();
    auto cell = std::make_unique<FakeCell>();
    cell_ = cell.get();
    host_ = std::make_unique<service_kit::ServiceHost>("coordinator");
    service_ = std::make_unique<CoordinatorServiceImpl>(
        o, *std::move(store), std::move(cell), &host_->metrics());
    ASSERT_TRUE(service_->Recover().ok());
    host_->AddService(service_.get(),
                      v1::CoordinatorService::service_full_name());
    host_->OnShutdown([s = service_.get()] { s->Shutdown(); });
    ASSERT_TRUE(host_->Start("127.0.0.1:0", "127.0.0.1:0").ok());
    stub_ = v1::CoordinatorService::NewStub(service_kit::CreateClientChannel(
        absl::StrCat("127.0.0.1:", host_->port())));
  }
  void StopServing() {
    StopOperator();
    if (host_) host_->Shutdown(absl::Seconds(1));
    service_.reset();
    host_.reset();
  }

  grpc::Status Create(const v1::JobSpec& spec, v1::Job* job,
                      const std::string& request_id = "") {
    grpc::ClientContext c;
    v1::CreateJobRequest r;
    *r.mutable_spec() = spec;
    r.set_request_id(request_id);
    return stub_->CreateJob(&c, r, job);
  }
  grpc::Status Start(const std::string& id, v1::Job* job) {
    grpc::ClientContext c;
    v1::StartJobRequest r;
    r.set_job_id(id);
    return stub_->StartJob(&c, r, job);
  }
  v1::Job Get(const std::string& id) {
    grpc::ClientContext c;
    v1::GetJobRequest r;
    r.set_job_id(id);
    v1::Job job;
    EXPECT_TRUE(stub_->GetJob(&c, r, &job).ok());
    return job;
  }
  grpc::Status Confirm(const std::string& id, v1::StepKind step, bool ok,
                       v1::Job* job) {
    grpc::ClientContext c;
    v1::ConfirmOperatorStepRequest r;
    r.set_job_id(id);
    r.set_step(step);
    r.set_confirmed(ok);
    return stub_->ConfirmOperatorStep(&c, r, job);
  }
  // All events of a job until it ends (WatchJob from from_seq).
  std::vector<v1::JobEvent> Watch(const std::string& id, uint64_t from = 0) {
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::WatchJobRequest r;
    r.set_job_id(id);
    r.set_from_seq(from);
    auto reader = stub_->WatchJob(&c, r);
    std::vector<v1::JobEvent> events;
    v1::JobEvent e;
    while (reader->Read(&e)) events.push_back(e);
    EXPECT_TRUE(reader->Finish().ok());
    return events;
  }
  // The operator: watches the job; places the probe when a measurement
  // prompts, confirms any other operator step.
  void StartOperator(const std::string& id) {
    operator_ = std::thread([this, id] {
      grpc::ClientContext c;
      operator_context_ = &c;
      v1::WatchJobRequest r;
      r.set_job_id(id);
      auto reader = stub_->WatchJob(&c, r);
      v1::JobEvent e;
      while (reader->Read(&e)) {
        if (e.job_state() != v1::JOB_STATE_WAITING_FOR_OPERATOR) continue;
        if (e.step() == v1::STEP_KIND_MEASURE_WORKPIECE ||
            e.step() == v1::STEP_KIND_MEASURE_MOUNT) {
          prompts_.push_back(e.message());
          cell_->PlaceProbe();
        } else {
          v1::Job job;
          EXPECT_TRUE(Confirm(id, e.step(), true, &job).ok());
        }
      }
      reader->Finish();
    });
  }
  void StopOperator() {
    if (operator_.joinable()) operator_.join();
  }
  std::string Metrics() {
    auto body = service_kit::client::HttpGet("127.0.0.1", host_->metrics_port(),
                                             "/metrics");
    return body.ok() ? *body : "";
  }
  // Creates and starts a job of `spec`, answers its prompts until it ends
  // and returns it as stored.
  v1::Job RunToTheEnd(const v1::JobSpec& spec) {
    v1::Job job;
    EXPECT_TRUE(Create(spec, &job).ok());
    EXPECT_TRUE(Start(job.id(), &job).ok());
    StartOperator(job.id());
    StopOperator();
    return Get(job.id());
  }
  bool WaitForState(const std::string& id, v1::JobState state) {
    for (int i = 0; i < 1000; ++i) {
      if (Get(id).state() == state) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

  std::string db_;
  FakeCell* cell_ = nullptr;
  std::unique_ptr<service_kit::ServiceHost> host_;
  std::unique_ptr<CoordinatorServiceImpl> service_;
  std::unique_ptr<v1::CoordinatorService::Stub> stub_;
  std::thread operator_;
  grpc::ClientContext* operator_context_ = nullptr;
  std::vector<std::string> prompts_;
};

TEST_F(CoordinatorTest, RunsTheWholeJobToSeatedWithItsRecord) {
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job, "mes-1").ok());
  EXPECT_EQ(job.id(), "job-000001");
  EXPECT_EQ(job.spec().contact_force_n(), 30);  // default filled
  ASSERT_TRUE(Start(job.id(), &job).ok());
  StartOperator(job.id());
  StopOperator();  // the watch ends with the job
  job = Get("job-000001");
  ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.failure();
  EXPECT_TRUE(job.seated());
  EXPECT_EQ(job.final_f_tool().force().z(), 23);
  for (const v1::JobStep& s : job.steps()) {
    EXPECT_EQ(s.state(), v1::JOB_STATE_SUCCEEDED) << s.kind();
  }
  EXPECT_EQ(job.steps(1).produced(0), "hand_eye-000007");
  EXPECT_EQ(job.steps(3).produced(0), "job-000001-workpiece");
  EXPECT_THAT(job.steps(5).message(), HasSubstr("go: predicted pin-tip error"));
  // The approach's holds after it moved are counted (not the start's).
  int approach_steps = 0;
  for (const v1::JobStep& s : job.steps()) {
    if (s.kind() != v1::STEP_KIND_APPROACH) continue;
    ++approach_steps;
    EXPECT_THAT(s.message(),
                HasSubstr("|F| 31.0 N; 1 load(s) before the pins' reach "
                          "waited out (the largest 35.0 N at 42.0 mm to go)"));
  }
  EXPECT_EQ(approach_steps, 1);
  // 4 hand-eye poses + the way back; every pose sampled.
  EXPECT_EQ(cell_->moves, 5);
  EXPECT_EQ(cell_->samples_, 4);
  EXPECT_EQ(cell_->insert_force_threshold_, 25);  // the job's threshold
  // The hand-eye poses vary around the start backed off 0.1 m against
  // the insertion axis (tool z), away from the pins.
  EXPECT_NEAR(cell_->hand_eye_nominal_.position().z(), -0.112, 1e-12);
  // The payload from the sensor's readings at the same poses, applied.
  EXPECT_EQ(cell_->payload_samples_, 4);
  EXPECT_TRUE(cell_->payload_applied_);
  EXPECT_THAT(job.steps(1).message(), HasSubstr("payload 30.01 kg"));
  // Insert starts from the pose at contact, 12 mm before the target, with
  // the pins where the mount's were measured (frames identity here:
  // hole_01 and hole_04 at x 0.1 and 0.4 m).
  EXPECT_NEAR(cell_->insert_request_.seat_depth_m(), 0.012, 1e-12);
  ASSERT_EQ(cell_->insert_request_.guide_pins_tool_size(), 2);
  EXPECT_NEAR(cell_->insert_request_.guide_pins_tool(0).x(), 0.1, 1e-12);
  EXPECT_NEAR(cell_->insert_request_.guide_pins_tool(1).x(), 0.4, 1e-12);
  // The pins' geometry from the cell's options.
  EXPECT_EQ(cell_->insert_request_.shank_length_m(), 0.020);
  EXPECT_EQ(cell_->stops, 0);
  // Eight measurement prompts, each naming the side and the hole.
  ASSERT_EQ(prompts_.size(), 8);
  EXPECT_THAT(prompts_[0], HasSubstr("workpiece hole \"hole_01\""));
  EXPECT_THAT(prompts_[7], HasSubstr("mount hole \"hole_04\""));
  // Every measurement and result is kept.
  for (const char* r : {"hand_eye", "payload", "probe_tip", "workpiece_points",
                        "mount_points", "registration", "target", "go_no_go",
                        "plan", "approach", "insert"}) {
    EXPECT_TRUE(service_->store().GetRecord(job.id(), r).ok()) << r;
  }
  InsertRecord insert;
  ASSERT_TRUE(insert.ParseFromString(
      *service_->store().GetRecord(job.id(), "insert")));
  EXPECT_EQ(insert.events_size(), 3);
  // With the request it sent: the report shows its seat depth beside where
  // the insertion ended.
  EXPECT_NEAR(insert.request().seat_depth_m(), 0.012, 1e-12);
  // Replay: events numbered from 1 without gaps; from_seq replays the tail.
  const auto events = Watch(job.id());
  ASSERT_GT(events.size(), 30);
  for (size_t i = 0; i < events.size(); ++i) EXPECT_EQ(events[i].seq(), i + 1);
  const auto tail = Watch(job.id(), events.size() - 1);
  ASSERT_EQ(tail.size(), 2);
  EXPECT_EQ(tail[1].job_state(), v1::JOB_STATE_SUCCEEDED);
  // Idempotent create: the same job.
  v1::Job again;
  ASSERT_TRUE(Create(Spec(), &again, "mes-1").ok());
  EXPECT_EQ(again.id(), "job-000001");
  EXPECT_EQ(again.state(), v1::JOB_STATE_SUCCEEDED);
  const std::string metrics = Metrics();
  EXPECT_THAT(metrics,
              HasSubstr("visforce_coordinator_jobs_total{result=\"succeeded\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("visforce_coordinator_current_job_state 0"));
  EXPECT_THAT(metrics, HasSubstr(
      "visforce_coordinator_step_duration_seconds_count{step=\"INSERT\"} 1"));
}

TEST_F(CoordinatorTest, TheReportIsServedAndWrittenWhenTheJobEnds) {
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job).ok());
  auto report = [&](const std::string& id, v1::ReportFormat format,
                    v1::JobReport* out) {
    grpc::ClientContext c;
    v1::GetJobReportRequest r;
    r.set_job_id(id);
    r.set_format(format);
    return stub_->GetJobReport(&c, r, out);
  };
  // Not started: reported as it stands, no file yet.
  v1::JobReport created;
  ASSERT_TRUE(report(job.id(), v1::REPORT_FORMAT_UNSPECIFIED, &created).ok());
  EXPECT_THAT(created.html(), HasSubstr("The job has not ended (CREATED)"));
  EXPECT_EQ(created.path(), "");
  ASSERT_TRUE(Start(job.id(), &job).ok());
  StartOperator(job.id());
  StopOperator();
  v1::JobReport both;
  ASSERT_TRUE(report(job.id(), v1::REPORT_FORMAT_UNSPECIFIED, &both).ok());
  EXPECT_THAT(both.json(), HasSubstr("\"state\":\"SUCCEEDED\""));
  EXPECT_THAT(both.json(), HasSubstr("\"record_id\":\"hand_eye-000007\""));
  EXPECT_THAT(both.html(), HasSubstr("<svg id=\"fig11a_force\""));
  EXPECT_THAT(both.html(), HasSubstr("Insertion: seated."));
  EXPECT_THAT(both.html(), HasSubstr("Seat depth given: 12.00 mm"));
  // The file written when the job ended is the report served now.
  EXPECT_EQ(both.path(), db_ + "_reports/job-000001.html");
  std::ifstream file(both.path());
  const std::string written((std::istreambuf_iterator<char>(file)),
                            std::istreambuf_iterator<char>());
  EXPECT_EQ(written, both.html());
  v1::JobReport json_only;
  ASSERT_TRUE(report(job.id(), v1::REPORT_FORMAT_JSON, &json_only).ok());
  EXPECT_EQ(json_only.json(), both.json());
  EXPECT_EQ(json_only.html(), "");
  v1::JobReport none;
  grpc::Status s = report("job-999999", v1::REPORT_FORMAT_HTML, &none);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("job-999999"));
  s = report(job.id(), static_cast<v1::ReportFormat>(7), &none);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("format: 7"));
}

// A cell config with impossible guide pins stops the coordinator at
// start, naming the field, not the first job at its INSERT step.
TEST(CoordinatorOptionsTest, ImpossiblePinsInTheInsertTemplateAreRefused) {
  CoordinatorOptions o = DefaultOptions();
  o.set_database_path("unused.db");
  ASSERT_TRUE(ValidateOptions(o).ok()) << ValidateOptions(o);
  o.mutable_insert()->set_shank_length_m(-0.015);
  absl::Status s = ValidateOptions(o);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("insert.shank_length_m: -0.015"));
  o.mutable_insert()->set_shank_length_m(0.02);
  o.mutable_insert()->set_lead_in_half_angle_rad(M_PI / 2);
  s = ValidateOptions(o);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("insert.lead_in_half_angle_rad"));
  o.mutable_insert()->set_lead_in_half_angle_rad(0.3);
  EXPECT_TRUE(ValidateOptions(o).ok()) << ValidateOptions(o);
}

TEST_F(CoordinatorTest, BadRequestsGetClearErrors) {
  v1::Job job;
  grpc::Status s = Start("job-000042", &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(s.error_message(), HasSubstr("job_id: no job \"job-000042\""));
  s = Start("", &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  v1::JobSpec spec = Spec();
  spec.clear_hole_names();
  s = Create(spec, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("spec.hole_names: 0 holes"));
  spec = Spec();
  spec.add_pin_holes("hole_77");
  s = Create(spec, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("\"hole_77\" is not among"));
  s = Create(Spec(), &job, std::string(200, 'r'));
  EXPECT_THAT(s.error_message(), HasSubstr("request_id: 200 characters"));

  // Confirm when nothing waits; a second job while one runs.
  ASSERT_TRUE(Create(Spec(), &job).ok());
  s = Confirm(job.id(), v1::STEP_KIND_FASTEN, true, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("is CREATED, not waiting"));
  ASSERT_TRUE(Start(job.id(), &job).ok());
  ASSERT_TRUE(WaitForState(job.id(), v1::JOB_STATE_WAITING_FOR_OPERATOR));
  EXPECT_EQ(Get(job.id()).steps(2).state(),
            v1::JOB_STATE_WAITING_FOR_OPERATOR);  // pivot the probe
  s = Confirm(job.id(), v1::STEP_KIND_FASTEN, true, &job);
  EXPECT_THAT(s.error_message(),
              HasSubstr("waits for the operator at PROBE_CALIBRATION, not at FASTEN"));
  v1::Job second;
  ASSERT_TRUE(Create(Spec(), &second).ok());
  s = Start(second.id(), &second);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(),
              HasSubstr("job job-000001 is WAITING_FOR_OPERATOR (step "
                        "PROBE_CALIBRATION): one job moves the robot at a time"));
  // Declining fails the job with the operator's note.
  ASSERT_TRUE(Confirm(job.id(), v1::STEP_KIND_PROBE_CALIBRATION, false, &job).ok());
  ASSERT_TRUE(WaitForState(job.id(), v1::JOB_STATE_FAILED));
  EXPECT_THAT(Get(job.id()).failure(),
              HasSubstr("PROBE_CALIBRATION: the operator declined"));
  // A finished job does not start again; the second one may start now.
  s = Start(job.id(), &job);
  EXPECT_THAT(s.error_message(), HasSubstr("only a CREATED job starts"));
  ASSERT_TRUE(Start(second.id(), &second).ok());
}

TEST_F(CoordinatorTest, AServiceDownAtStartFailsTheStepNamingIt) {
  cell_->tracking_error = absl::UnavailableError(
      "tracking at 127.0.0.1:1 (tracking_address) is unreachable (GetStatus): "
      "connection refused");
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job).ok());
  ASSERT_TRUE(Start(job.id(), &job).ok());
  ASSERT_TRUE(WaitForState(job.id(), v1::JOB_STATE_FAILED));
  job = Get(job.id());
  EXPECT_THAT(job.failure(),
              HasSubstr("CHECK_TRACKER: tracking at 127.0.0.1:1 "
                        "(tracking_address) is unreachable"));
  EXPECT_THAT(job.failure(), HasSubstr("robot stopped"));
  EXPECT_EQ(job.steps(0).state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.steps(1).state(), v1::JOB_STATE_CREATED);
  EXPECT_EQ(cell_->stops, 1);
  EXPECT_EQ(cell_->moves, 0);
  EXPECT_THAT(Metrics(),
              HasSubstr("visforce_coordinator_jobs_total{result=\"failed\"} 1"));
}

TEST_F(CoordinatorTest, AServiceLostMidStepFailsItStopsTheRobotKeepsTheRecord) {
  cell_->fail_move_at = 2;
  cell_->move_error = absl::UnavailableError(
      "motion at 127.0.0.1:50056 (motion_address) is unreachable (MoveJoints)");
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job).ok());
  ASSERT_TRUE(Start(job.id(), &job).ok());
  ASSERT_TRUE(WaitForState(job.id(), v1::JOB_STATE_FAILED));
  job = Get(job.id());
  EXPECT_THAT(job.failure(), HasSubstr("HAND_EYE: motion at"));
  EXPECT_EQ(cell_->stops, 1);
  EXPECT_EQ(cell_->moves, 3);  // nothing moved after the failure
  EXPECT_EQ(job.steps(0).state(), v1::JOB_STATE_SUCCEEDED);
  const auto events = Watch(job.id());
  EXPECT_THAT(events.back().message(), HasSubstr("HAND_EYE: motion at"));
  EXPECT_THAT(events[events.size() - 2].message(), HasSubstr("pose 3 of 4"));
}

// Metrology lost while the job waits for the operator at a hole: the job
// fails (it is not left waiting), the robot is stopped, a new job starts.
TEST_F(CoordinatorTest, AServiceLostWhileTheOperatorIsPromptedFailsTheJob) {
  cell_->measure_lost_at = 2;
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job).ok());
  ASSERT_TRUE(Start(job.id(), &job).ok());
  StartOperator(job.id());
  StopOperator();
  job = Get(job.id());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(job.operator_prompt(), "");
  EXPECT_EQ(job.steps(3).state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("MEASURE_WORKPIECE: metrology at x (metrology_address) "
                        "is unreachable"));
  EXPECT_THAT(job.failure(), HasSubstr("robot stopped"));
  EXPECT_EQ(cell_->stops, 1);
  cell_->measure_lost_at = -1;
  v1::Job next;
  ASSERT_TRUE(Create(Spec(), &next).ok());
  EXPECT_TRUE(Start(next.id(), &next).ok());
}

TEST_F(CoordinatorTest, GoNoGoRefusesToMoveWithTheNumbers) {
  cell_->registration_rms_m = 0.0021;
  v1::JobSpec spec = Spec();
  spec.set_reuse_hand_eye(true);
  spec.set_reuse_probe_calibration(true);
  v1::Job job;
  ASSERT_TRUE(Create(spec, &job).ok());
  ASSERT_TRUE(Start(job.id(), &job).ok());
  StartOperator(job.id());
  StopOperator();
  job = Get(job.id());
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("COMPUTE_TARGET: no-go: registration rms exceeds "
                        "max_registration_rms_m"));
  EXPECT_THAT(job.failure(), HasSubstr("rms 2.10 mm vs max 1.50 mm"));
  EXPECT_EQ(job.steps(1).produced(0), "hand_eye-000001");  // reused
  EXPECT_EQ(job.steps(2).produced(0), "probe_tip-000003");
  EXPECT_EQ(cell_->executes, 0);
  EXPECT_EQ(cell_->approaches, 0);
  auto record = service_->store().GetRecord(job.id(), "go_no_go");
  ASSERT_TRUE(record.ok());
  // 0.3 mm lateral registration error (+) 3 x 0.2 mm base sigma.
  EXPECT_THAT(*record, HasSubstr("hole_01: registration 0.300 mm, hand-eye "
                                 "sigma 0.200 mm, predicted 0.671 mm"));
}

TEST_F(CoordinatorTest, MotionRefusingApproachFailsThereWithItsMessage) {
  cell_->approach_error = absl::UnimplementedError(
      "Approach refused by motion at 127.0.0.1:50056 (motion_address): "
      "MotionService/Approach is not built yet");
  cell_->held_payload = true;
  v1::JobSpec spec = Spec();
  spec.set_reuse_hand_eye(true);
  spec.set_reuse_probe_calibration(true);
  const v1::Job job = RunToTheEnd(spec);
  // A reused hand-eye keeps the payload model sensor holds (the few
  // verification poses are not fitted).
  EXPECT_THAT(job.steps(1).message(),
              HasSubstr("payload 29.90 kg (the model sensor holds)"));
  EXPECT_EQ(cell_->payload_samples_, 0);
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(), HasSubstr("APPROACH: Approach refused by motion"));
  EXPECT_EQ(cell_->executes, 1);
  EXPECT_EQ(cell_->stops, 1);
  EXPECT_TRUE(service_->store().GetRecord(job.id(), "approach").ok());
}

// The payload cannot be identified (e.g. the poses turn the sensor too
// little): HAND_EYE fails saying so, before anything approaches the pins.
TEST_F(CoordinatorTest, APayloadThatCannotBeIdentifiedFailsHandEye) {
  cell_->payload_error = absl::FailedPreconditionError(
      "IdentifyPayload refused by sensor at x (sensor_address): the "
      "orientations span 12.0 deg, at least 30 deg are needed");
  v1::JobSpec spec = Spec();
  spec.set_reuse_probe_calibration(true);
  const v1::Job job = RunToTheEnd(spec);
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("HAND_EYE: payload identification from the 4 "
                        "hand-eye poses: IdentifyPayload refused by sensor"));
  EXPECT_EQ(cell_->approaches, 0);
  EXPECT_EQ(cell_->stops, 1);
}

// A saturated sensor at a hand-eye pose (the workpiece hit something):
// the step fails at that pose saying so, the robot is stopped, and no
// payload is fitted to the reading.
TEST_F(CoordinatorTest, ASaturatedSensorAtAHandEyePoseFailsTheStep) {
  cell_->wrench_status = 0x10000;
  v1::JobSpec spec = Spec();
  spec.set_reuse_probe_calibration(true);
  const v1::Job job = RunToTheEnd(spec);
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("HAND_EYE: the F/T sensor reports status 0x00010000 "
                        "at this hand-eye pose"));
  EXPECT_EQ(cell_->moves, 1);  // the first pose, then nothing
  EXPECT_EQ(cell_->payload_samples_, 0);
  EXPECT_EQ(cell_->stops, 1);
}

// Motion up but the robot's RSI program not running: its state has no
// pose. HAND_EYE fails saying so, before any move, instead of refusing a
// zero quaternion it would have read as the robot's pose.
TEST_F(CoordinatorTest, NoRsiLinkFailsHandEyeSayingSoBeforeAnyMove) {
  cell_->rsi_down = true;
  const v1::Job job = RunToTheEnd(Spec());
  ASSERT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(),
              HasSubstr("HAND_EYE: motion has no RSI link to the robot (mode "
                        "DISCONNECTED, no telegram yet, answering on "
                        "127.0.0.1:49152): start the RSI program"));
  EXPECT_EQ(cell_->moves, 0);
}

TEST_F(CoordinatorTest, AbortStopsTheRobotBeforeItAnswers) {
  cell_->block_measure = true;
  v1::JobSpec spec = Spec();
  spec.set_reuse_hand_eye(true);
  spec.set_reuse_probe_calibration(true);
  v1::Job job;
  ASSERT_TRUE(Create(spec, &job).ok());
  ASSERT_TRUE(Start(job.id(), &job).ok());
  ASSERT_TRUE(WaitForState(job.id(), v1::JOB_STATE_WAITING_FOR_OPERATOR));
  grpc::ClientContext c;
  v1::AbortJobRequest r;
  r.set_job_id(job.id());
  r.set_reason("MES: line stop");
  ASSERT_TRUE(stub_->AbortJob(&c, r, &job).ok());
  EXPECT_EQ(cell_->stops, 1);  // before the answer
  EXPECT_EQ(job.state(), v1::JOB_STATE_ABORTED);
  EXPECT_THAT(job.failure(),
              HasSubstr("MEASURE_WORKPIECE: aborted: MES: line stop; robot stopped"));
  EXPECT_EQ(job.operator_prompt(), "");
  // The worker leaves; the record says ABORTED (not FAILED) for good.
  v1::Job next;
  ASSERT_TRUE(Create(Spec(), &next).ok());
  for (int i = 0; i < 500 && !Start(next.id(), &next).ok(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(Get(job.id()).state(), v1::JOB_STATE_ABORTED);
  grpc::ClientContext c2;
  EXPECT_EQ(stub_->AbortJob(&c2, r, &job).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(CoordinatorTest, RestartMarksTheRunningJobInterruptedAndStopsTheRobot) {
  // A job caught mid-step, as a crash leaves it in the file.
  v1::Job job;
  ASSERT_TRUE(Create(Spec(), &job).ok());
  {
    v1::Job running = job;
    JobMachine m(&running);
    std::vector<v1::JobEvent> events = {*m.Start(absl::Now())};
    for (v1::StepKind kind : StepOrder()) {
      events.push_back(*m.BeginStep(kind, absl::Now()));
      if (kind == v1::STEP_KIND_INSERT) break;
      events.push_back(*m.FinishStep("ok", {}, absl::Now()));
    }
    ASSERT_TRUE(service_->store().Commit(running, events).ok());
  }
  const std::string db = db_;
  StopServing();
  Serve(db);
  job = Get(job.id());
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.failure(), HasSubstr("INSERT: interrupted"));
  EXPECT_EQ(cell_->stops, 1);
  EXPECT_EQ(cell_->inserts, 0);  // nothing resumes by itself
}

}  // namespace
}  // namespace visforce::coordinator
