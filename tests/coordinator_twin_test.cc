// The whole assembly job through the real processes on the cell twin:
// cellsim, tracking, calibration, planning, metrology, motion and the
// coordinator, with the twin's operator (clients/twin_operator.h) acting on
// the prompts. Judged against the twin's ground truth.
//
// A job that reaches APPROACH either seats or fails at APPROACH or INSERT
// with motion's reason and the robot stopped; this test asserts that, and
// everything before it (hand-eye against the true X_world_base, holes
// measured, go/no-go, plan).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <string>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/match.h"
#include "absl/strings/str_replace.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "clients/twin_operator.h"
#include "libs/coordinator/job_machine.h"
#include "libs/geometry/proto_conversions.h"
#include "services/coordinator/coordinator_options.pb.h"
#include "services/coordinator/job_store.h"
#include "tests/twin_processes.h"
#include "visforce/v1/calibration.grpc.pb.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/coordinator.grpc.pb.h"
#include "visforce/v1/motion.grpc.pb.h"

namespace visforce::testing {
namespace {

using ::testing::HasSubstr;

std::string TempDb(const std::string& name) {
  return TempPath(absl::StrCat("job_", name, ".db"));
}

// The job's record `name` from the job store at `db` (false, said, if
// there is none).
template <typename Record>
bool LoadRecord(const std::string& db, const std::string& job_id,
                const std::string& name, Record* record) {
  absl::StatusOr<std::unique_ptr<coordinator::JobStore>> store =
      coordinator::JobStore::Open(db);
  if (!store.ok()) {
    std::printf("%s record: %s\n", name.c_str(),
                store.status().ToString().c_str());
    return false;
  }
  absl::StatusOr<std::string> bytes = (*store)->GetRecord(job_id, name);
  if (!bytes.ok() || !record->ParseFromString(*bytes)) {
    std::printf("%s record: none\n", name.c_str());
    return false;
  }
  return true;
}

// The approach as the job recorded it (one event per 4 ms cycle): how long
// it ran, every 50th cycle, those over 10 N and its last 12, so a switch
// to "contact" away from the pins shows what the law read there. Each with
// the controller's late-packet count (<Delay D>), marked "late" where it
// rose within the 3 cycles before. Then the jolts, cycles moving (the
// setpoint advancing) over 10 N more than 20 mm before the pins were
// touched, and how many of them
// came so soon after a late packet (the robot stood for it, then caught
// up).
void PrintApproachRecord(const coordinator::ApproachRecord& record) {
  const int n = record.events_size();
  std::printf("approach record: %d cycles (%.2f s); every 50th, those over "
              "10 N and the last 12, remaining / |F| (F in tool) / the "
              "setpoint's v_z / <Delay>:\n",
              n, 0.004 * n);
  // Where the pins were touched: the remaining distance of the last
  // cycle still moving in (the seat lies 16-21 mm beyond it, so "out"
  // counts from here, not from the target).
  double touched_m = 0;
  for (const v1::ApproachEvent& e : record.events()) {
    if (e.v_tool().linear().z() > 0) touched_m = e.remaining_m();
  }
  int jolts = 0, jolts_after_late = 0;
  for (int i = 0; i < n; ++i) {
    const v1::ApproachEvent& e = record.events(i);
    const v1::Vector3& F = e.f_tool().force();
    const double f = std::hypot(F.x(), F.y(), F.z());
    bool late = false;
    for (int k = std::max(1, i - 2); k <= i; ++k) {
      late = late || record.events(k).controller_late_telegrams() >
                         record.events(k - 1).controller_late_telegrams();
    }
    if (e.remaining_m() - touched_m > 0.020 && e.v_tool().linear().z() > 0 &&
        f > 10) {
      ++jolts;
      if (late) ++jolts_after_late;
    }
    if (i % 50 != 0 && !(f > 10) && i < n - 12) continue;
    std::printf("  %5d  %6.2f mm  %5.1f N (%6.1f, %6.1f, %6.1f)  v_z %6.2f "
                "mm/s  %lld%s%s\n",
                i, 1e3 * e.remaining_m(), f, F.x(), F.y(), F.z(),
                1e3 * e.v_tool().linear().z(),
                static_cast<long long>(e.controller_late_telegrams()),
                late ? " late" : "", e.contact() ? " contact" : "");
  }
  if (n > 0) {
    std::printf(
        "approach: <Delay> %lld -> %lld; %d cycles moving over 10 N more "
        "than 20 mm before the contact, %d of them within 3 cycles of a "
        "late packet\n",
        static_cast<long long>(record.events(0).controller_late_telegrams()),
        static_cast<long long>(
            record.events(n - 1).controller_late_telegrams()),
        jolts, jolts_after_late);
  }
}

// Each approach event carries its telegram's IPOC (rising in 4 ms steps;
// the last event repeats the last cycle's with the state at the end), the
// controller's <Delay> count (the twin sends it: never -1, never falling
// within the RSI session) and the setpoint's velocity in tool (along z at
// most the approach's 20 mm/s, which it reaches before the last 30 mm).
void ExpectApproachEventsStamped(const coordinator::ApproachRecord& record) {
  const int n = record.events_size();
  ASSERT_GT(n, 1);
  double fastest = 0;
  for (const v1::ApproachEvent& e : record.events()) {
    fastest = std::max(fastest, e.v_tool().linear().z());
  }
  EXPECT_NEAR(fastest, 0.020, 1e-5);
  for (int i = 1; i < n; ++i) {
    const v1::ApproachEvent& a = record.events(i - 1);
    const v1::ApproachEvent& b = record.events(i);
    ASSERT_GE(a.controller_late_telegrams(), 0) << i;
    ASSERT_GE(b.controller_late_telegrams(), a.controller_late_telegrams())
        << i;
    const uint64_t from = a.time().source_sequence();
    const uint64_t to = b.time().source_sequence();
    if (i < n - 1) {
      ASSERT_GT(to, from) << i;
    } else {
      ASSERT_GE(to, from) << i;
    }
    ASSERT_EQ((to - from) % 4, 0u) << i << ": IPOC " << from << " -> " << to;
  }
}

// How the insertion started: the load the approach's stop left on the
// pins, in its first cycle, the most over its first 30 ms (while the
// release takes hold) and how many cycles the release took (|F| under
// 30 N and |T| under 3 N·m).
void PrintInsertStart(const coordinator::InsertRecord& record) {
  const auto load = [&](int i) {
    const v1::Vector3& F = record.events(i).f_tool().force();
    const v1::Vector3& T = record.events(i).f_tool().torque();
    return std::pair{std::hypot(F.x(), F.y(), F.z()),
                     std::hypot(T.x(), T.y(), T.z())};
  };
  const int n = record.events_size();
  if (n == 0) return;
  double f_max = 0, t_max = 0;
  int released = -1;
  for (int i = 0; i < n; ++i) {
    const auto [f, t] = load(i);
    if (i < 8) {
      f_max = std::max(f_max, f);
      t_max = std::max(t_max, t);
    }
    if (f < 30 && t < 3) {
      released = i;
      break;
    }
  }
  std::printf("insertion start: first cycle %.1f N, %.2f N·m; over 30 ms "
              "up to %.1f N, %.2f N·m; under 30 N and 3 N·m from cycle %d\n",
              load(0).first, load(0).second, f_max, t_max, released);
}

// The insertion's record when it did not seat: its first 60 cycles (a
// release of the approach's load shows there) and its last 20, depth,
// phase and the law's F, T, V, W in tool.
void PrintInsertRecord(const coordinator::InsertRecord& record) {
  const int n = record.events_size();
  std::printf("insert record: %d cycles; the first 60 and the last 20, "
              "depth phase | F | T | V (mm/s) | W (mrad/s), in tool:\n",
              n);
  for (int i = 0; i < n; ++i) {
    if (i >= 60 && i < n - 20) continue;
    const v1::InsertEvent& e = record.events(i);
    const v1::Vector3& F = e.f_tool().force();
    const v1::Vector3& T = e.f_tool().torque();
    const v1::Vector3& V = e.v_tool().linear();
    const v1::Vector3& W = e.v_tool().angular();
    std::printf("  %5d %6.2f mm %-10s | %6.1f %6.1f %6.1f | %5.2f %5.2f "
                "%5.2f | %6.2f %6.2f %6.2f | %6.2f %6.2f %6.2f\n",
                i, 1e3 * e.depth_m(), e.phase().c_str(), F.x(), F.y(), F.z(),
                T.x(), T.y(), T.z(), 1e3 * V.x(), 1e3 * V.y(), 1e3 * V.z(),
                1e3 * W.x(), 1e3 * W.y(), 1e3 * W.z());
  }
}

v1::JobSpec TwinSpec() {
  v1::JobSpec spec;
  spec.set_workpiece_id("twin-workpiece");
  spec.set_mount_id("twin-mount");
  for (const char* h : {"hole_01", "hole_02", "hole_03", "hole_04", "hole_05",
                        "hole_06", "hole_07", "hole_08"}) {
    spec.add_hole_names(h);
  }
  spec.add_pin_holes("hole_01");  // sim/scenarios/paper_default.textproto
  spec.add_pin_holes("hole_08");
  return spec;
}

// The joints of the twin's robot (truth) do not change over an observation
// window once motion is not moving: a stopped robot.
void ExpectRobotStill(Running& motion, Running& cellsim) {
  auto stub = v1::MotionService::NewStub(motion.channel);
  ASSERT_TRUE(WaitFor([&] {
    grpc::ClientContext c;
    v1::RobotState s;
    return stub->GetState(&c, {}, &s).ok() &&
           s.mode() != v1::MOTION_MODE_MOVING;
  }));
  auto twin = v1::CellSimService::NewStub(cellsim.channel);
  v1::GroundTruth t1, t2;
  grpc::ClientContext c1, c2;
  ASSERT_TRUE(twin->GetGroundTruth(&c1, {}, &t1).ok());
  absl::SleepFor(absl::Seconds(1));  // an observation window, not a wait
  ASSERT_TRUE(twin->GetGroundTruth(&c2, {}, &t2).ok());
  for (int i = 0; i < t1.joints().positions_size(); ++i) {
    EXPECT_NEAR(t1.joints().positions(i), t2.joints().positions(i), 1e-3) << i;
  }
}

// Both ends' RSI counters (a loaded machine shows here: late replies,
// off-cycle telegrams, the twin's real-time factor). Returns the twin's
// count of late replies (TwinLateReplies; -1: not read).
int64_t PrintRsiCounters(Running& motion, Running& cellsim) {
  grpc::ClientContext c1, c2;
  v1::RobotState s;
  v1::SimStatus sim;
  if (!v1::MotionService::NewStub(motion.channel)->GetState(&c1, {}, &s).ok() ||
      !v1::CellSimService::NewStub(cellsim.channel)
           ->GetSimStatus(&c2, {}, &sim)
           .ok()) {
    std::printf("RSI counters: not read\n");
    return -1;
  }
  const v1::RsiLinkStatus& r = s.rsi();
  std::printf("RSI at motion: %llu telegrams, %llu late replies, %llu off "
              "cycle, %llu missed cycles, controller's <Delay> %lld, longest "
              "turnaround %.2f ms; at the twin: %llu sent, %llu late replies, "
              "real-time factor %.3f\n",
              static_cast<unsigned long long>(r.telegrams()),
              static_cast<unsigned long long>(r.late_replies()),
              static_cast<unsigned long long>(r.off_cycle_packets()),
              static_cast<unsigned long long>(r.missed_cycles()),
              static_cast<long long>(r.controller_late_telegrams()),
              1e3 * r.max_turnaround_s(),
              static_cast<unsigned long long>(sim.rsi_packets_sent()),
              static_cast<unsigned long long>(sim.rsi_late_replies()),
              sim.real_time_factor());
  return static_cast<int64_t>(sim.rsi_late_replies());
}

v1::JobReport Report(v1::CoordinatorService::Stub& stub, const std::string& id) {
  grpc::ClientContext c;
  v1::GetJobReportRequest r;
  r.set_job_id(id);
  v1::JobReport report;
  const grpc::Status s = stub.GetJobReport(&c, r, &report);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return report;
}

class CoordinatorTwin : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    twin_ = StartTwin("coordinator_twin").release();
    ASSERT_TRUE(twin_->ok());
    motion_ = &twin_->motion;
    cellsim_ = &twin_->cellsim;
    calibration_ = &twin_->calibration;
  }
  static void TearDownTestSuite() {
    twin_->Stop();
    delete twin_;
  }

  // A loaded machine can make the twin's controller stop RSI (late
  // replies); each test starts with RSI running, as an operator would
  // restart it on the pendant.
  void SetUp() override {
    auto twin = v1::CellSimService::NewStub(cellsim_->channel);
    // A job that seated left the workpiece on the pins (the twin's gripper
    // does not let go): the next test starts from the scenario's start.
    const v1::GroundTruth truth = Truth();
    bool seated = false;
    for (const v1::PinState& pin : truth.pins()) seated = seated || pin.seated();
    if (seated) {
      grpc::ClientContext l;
      v1::LoadScenarioRequest load;
      load.set_path("paper_default.textproto");
      v1::ScenarioSummary summary;
      const grpc::Status s = twin->LoadScenario(&l, load, &summary);
      ASSERT_TRUE(s.ok()) << s.error_message();
    }
    RestartRsiIfStopped();
  }

  // The twin's controller stops RSI after late replies (a loaded machine);
  // restarted as an operator would on the pendant, then motion is idle.
  static void RestartRsiIfStopped() {
    auto twin = v1::CellSimService::NewStub(cellsim_->channel);
    grpc::ClientContext c;
    v1::SimStatus status;
    ASSERT_TRUE(twin->GetSimStatus(&c, {}, &status).ok());
    if (status.rsi_stopped()) {
      grpc::ClientContext r;
      ASSERT_TRUE(twin->RestartRsi(&r, {}, &status).ok());
    }
    ASSERT_TRUE(WaitFor([] {
      grpc::ClientContext c;
      v1::RobotState s;
      return v1::MotionService::NewStub(motion_->channel)
                 ->GetState(&c, {}, &s)
                 .ok() &&
             s.mode() == v1::MOTION_MODE_IDLE;
    }));
  }

  static std::string CoordinatorConfig(const std::string& db) {
    return twin_->CoordinatorConfig(db, db + "_reports", kTwinJobOptions);
  }
  static v1::Job CreateAndStart(v1::CoordinatorService::Stub& stub,
                                const v1::JobSpec& spec) {
    grpc::ClientContext c;
    v1::CreateJobRequest create;
    *create.mutable_spec() = spec;
    v1::Job job;
    EXPECT_TRUE(stub.CreateJob(&c, create, &job).ok());
    grpc::ClientContext s;
    v1::StartJobRequest start;
    start.set_job_id(job.id());
    const grpc::Status st = stub.StartJob(&s, start, &job);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return job;
  }
  static v1::GroundTruth Truth() {
    grpc::ClientContext c;
    v1::GroundTruth t;
    EXPECT_TRUE(v1::CellSimService::NewStub(cellsim_->channel)
                    ->GetGroundTruth(&c, {}, &t)
                    .ok());
    return t;
  }

  static Twin* twin_;
  static Running* motion_;
  static Running* cellsim_;
  static Running* calibration_;
};
Twin* CoordinatorTwin::twin_ = nullptr;
Running* CoordinatorTwin::motion_ = nullptr;
Running* CoordinatorTwin::cellsim_ = nullptr;
Running* CoordinatorTwin::calibration_ = nullptr;

TEST_F(CoordinatorTwin, RunsTheWholeJobFromHandEyeToTheInsertion) {
  const std::string db = TempDb("job");
  Running coordinator = StartService("coordinator", CoordinatorConfig(db));
  ASSERT_NE(coordinator.channel, nullptr);
  auto stub = v1::CoordinatorService::NewStub(coordinator.channel);
  const absl::Time t0 = absl::Now();
  const int64_t late_before = TwinLateReplies(*cellsim_);
  ASSERT_GE(late_before, 0) << "the twin's RSI counters could not be read";
  v1::Job job = CreateAndStart(*stub, TwinSpec());
  clients::TwinOperator hand(coordinator.channel, cellsim_->channel);
  absl::StatusOr<v1::Job> ended = hand.Run(job.id(), [&](const v1::JobEvent& e) {
    if (absl::StrContains(e.message(), " done: ") ||
        absl::StrContains(e.message(), "inserting: ") ||
        e.job_state() == v1::JOB_STATE_FAILED) {
      std::printf("[%6.1f s] %s\n", absl::ToDoubleSeconds(absl::Now() - t0),
                  e.message().c_str());
    }
  });
  ASSERT_TRUE(ended.ok()) << ended.status();
  job = *ended;
  // Everything up to COMPUTE_TARGET succeeds on the twin; HAND_EYE also
  // identified the payload from the same poses.
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(job.steps(i).state(), v1::JOB_STATE_SUCCEEDED)
        << coordinator::StepName(job.steps(i).kind()) << ": "
        << job.steps(i).message();
  }
  // The payload identified at the hand-eye poses, against the truth's 30 kg.
  {
    const std::string& m = job.steps(1).message();
    const size_t at = m.find("payload ");
    ASSERT_NE(at, std::string::npos) << m;
    EXPECT_NEAR(std::atof(m.c_str() + at + 8), 30.0, 0.05) << m;
  }
  coordinator::ApproachRecord approach;
  const bool have_approach = LoadRecord(db, job.id(), "approach", &approach);
  if (have_approach) PrintApproachRecord(approach);
  const int64_t late_replies =
      PrintRsiCounters(*motion_, *cellsim_) - late_before;
  coordinator::InsertRecord insert;
  if (LoadRecord(db, job.id(), "insert", &insert)) {
    PrintInsertStart(insert);
    if (!job.seated() && absl::StrContains(job.failure(), "INSERT: ")) {
      PrintInsertRecord(insert);
    }
  }
  const v1::GroundTruth after = Truth();
  // What the law stopped on and where the truth has the workpiece: each
  // hole's face gap, tilt and offset on its pin.
  {
    const v1::Wrench& w = job.final_f_tool();
    std::printf("final wrench in tool: F (%.1f, %.1f, %.1f) N, "
                "T (%.2f, %.2f, %.2f) N*m\n",
                w.force().x(), w.force().y(), w.force().z(), w.torque().x(),
                w.torque().y(), w.torque().z());
    for (const v1::PinState& pin : after.pins()) {
      std::printf("truth %s: %s, face gap %.3f mm, tilt %.3f mrad, "
                  "off its pin %.3f mm\n",
                  pin.hole().c_str(), pin.seated() ? "seated" : "NOT seated",
                  1e3 * pin.gap_m(), 1e3 * pin.tilt_rad(),
                  1e3 * pin.lateral_offset_m());
    }
  }
  // The go/no-go decides on the twin's measurement scatter: the pin hole
  // hole_01's lateral matching error varies run to run (0.5-3 mm seen
  // before metrology's dwell stopped averaging in a tip from the previous
  // hole; ~0.5 mm since).
  // A no-go must refuse before anything moves and say why with the
  // numbers; a go must move to the stand-off (motion's ExecuteTrajectory)
  // and approach under the tracker, then seat (the operator fastens, the
  // job succeeds, the twin's pins are in their holes). A failure at
  // APPROACH or INSERT, with motion's reason and the robot stopped, passes
  // only where the twin counted late RSI replies: beside busy loops the
  // insertion has ended on torque_limit, and earlier on an RSI link loss.
  if (job.steps(5).state() == v1::JOB_STATE_FAILED) {
    EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
    EXPECT_THAT(job.failure(),
                HasSubstr("COMPUTE_TARGET: no-go: the pins would not be caught"));
    EXPECT_THAT(job.failure(), HasSubstr("vs allowed 2.50 mm"));
    EXPECT_EQ(job.steps(6).state(), v1::JOB_STATE_CREATED);  // never planned
    EXPECT_THAT(job.failure(), HasSubstr("robot stopped"));
    std::printf("go/no-go said no-go this run\n");
  } else {
    EXPECT_THAT(job.steps(5).message(),
                HasSubstr("go: predicted pin-tip error"));
    EXPECT_EQ(job.steps(6).state(), v1::JOB_STATE_SUCCEEDED);  // PLAN
    ASSERT_NE(job.steps(7).state(), v1::JOB_STATE_CREATED);    // APPROACH ran
    ASSERT_TRUE(have_approach);
    ExpectApproachEventsStamped(approach);
    if (job.seated()) {
      EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.failure();
      for (const v1::PinState& pin : after.pins()) {
        EXPECT_TRUE(pin.seated()) << pin.hole();
        EXPECT_LT(pin.lateral_offset_m(), 1e-4) << pin.hole();
      }
    } else {
      EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
      EXPECT_THAT(job.failure(), ::testing::AnyOf(HasSubstr("APPROACH: "),
                                                  HasSubstr("INSERT: ")));
      EXPECT_THAT(job.failure(), HasSubstr("robot stopped"));
      // Only a machine that did not keep the 4 ms cycle excuses it: of 26
      // whole jobs on the 2-core development machine (9 of them beside
      // busy loops), 25 seated; the one that did not ran beside two busy
      // loops. On a machine that kept real time (no reply late at the
      // twin) a go must seat.
      EXPECT_GT(late_replies, 0)
          << "a go did not seat although the twin counted no late RSI "
             "reply: "
          << job.failure();
    }
  }
  ASSERT_EQ(job.steps(1).produced_size(), 1) << job.failure();
  // The hand-eye record the job made against the twin's truth.
  auto calibration = v1::CalibrationService::NewStub(calibration_->channel);
  grpc::ClientContext c;
  v1::GetCalibrationRequest get;
  get.set_id(job.steps(1).produced(0));
  v1::GetCalibrationResponse record;
  ASSERT_TRUE(calibration->GetCalibration(&c, get, &record).ok());
  const v1::GroundTruth truth = Truth();
  auto estimated = geometry::FromProto(record.record().hand_eye().x_world_base(), "e");
  auto real = geometry::FromProto(truth.x_world_base(), "t");
  ASSERT_TRUE(estimated.ok() && real.ok());
  EXPECT_LT((estimated->translation() - real->translation()).norm(), 0.003);
  EXPECT_EQ(record.record().created_by(), job.id());
  std::printf("job %s ended %s in %.1f s: %s\n", job.id().c_str(),
              coordinator::StateName(job.state()).c_str(),
              absl::ToDoubleSeconds(absl::Now() - t0), job.failure().c_str());
  StopAll({&coordinator});
}

// The coordinator killed (-9) mid-insert: the twin's operator takes the job
// through its prompts to INSERT; once motion has been inserting for 1 s the
// coordinator dies. The restart marks the job FAILED "interrupted" at
// INSERT, tells motion to stop, resumes nothing, and the robot stays. (A
// job that ends before INSERT is run once more; twice fails the test
// saying why.)
TEST_F(CoordinatorTwin, KilledMidInsertTheRestartMarksTheJobInterruptedAndTheRobotStays) {
  const std::string db = TempDb("killed");
  Running coordinator = StartService("coordinator", CoordinatorConfig(db));
  ASSERT_NE(coordinator.channel, nullptr);
  auto stub = v1::CoordinatorService::NewStub(coordinator.channel);
  auto motion = v1::MotionService::NewStub(motion_->channel);
  // One job to 1 s into INSERT; a job that ends before (an approach stopped
  // by the loaded machine, say) is run once more, as an MES would.
  v1::Job job;
  std::unique_ptr<std::thread> operator_thread;
  std::atomic<bool> inserting{false};
  absl::Mutex mu;
  std::string ended;  // the job's last message if it ended
  clients::TwinOperator hand(coordinator.channel, cellsim_->channel);
  for (int attempt = 1;; ++attempt) {
    inserting = false;
    {
      absl::MutexLock lock(&mu);
      ended.clear();
    }
    job = CreateAndStart(*stub, TwinSpec());
    operator_thread = std::make_unique<std::thread>([&] {
      (void)hand.Run(job.id(), [&](const v1::JobEvent& e) {
        if (e.step() == v1::STEP_KIND_INSERT) inserting = true;
        if (coordinator::IsFinal(e.job_state())) {
          absl::MutexLock lock(&mu);
          ended = e.message();
        }
      });
    });
    const bool waited = WaitFor(
        [&] {
          {
            absl::MutexLock lock(&mu);
            if (!ended.empty()) return true;
          }
          if (!inserting) return false;
          grpc::ClientContext sc;
          v1::RobotState state;
          return motion->GetState(&sc, {}, &state).ok() &&
                 state.mode() == v1::MOTION_MODE_MOVING &&
                 state.move().elapsed_s() > 1.0;
        },
        300);
    std::string why;
    {
      absl::MutexLock lock(&mu);
      why = ended;
    }
    if (waited && why.empty()) break;  // mid-insert
    if (why.empty()) {  // still running after 300 s: end it
      grpc::ClientContext ac;
      v1::AbortJobRequest abort;
      abort.set_job_id(job.id());
      v1::Job aborted;
      (void)stub->AbortJob(&ac, abort, &aborted);
      why = "not at INSERT after 300 s";
    }
    operator_thread->join();
    ASSERT_LT(attempt, 2) << "the job did not reach 1 s of INSERT twice: "
                          << why;
    std::printf("attempt %d ended before INSERT: %s\n", attempt, why.c_str());
    RestartRsiIfStopped();
  }
  coordinator.process->Signal(SIGKILL);
  ASSERT_TRUE(coordinator.process->Wait(absl::Seconds(10)).ok());
  operator_thread->join();  // its watch ends with the coordinator

  Running restarted = StartService("coordinator", CoordinatorConfig(db));
  ASSERT_NE(restarted.channel, nullptr);
  auto again = v1::CoordinatorService::NewStub(restarted.channel);
  grpc::ClientContext c;
  v1::GetJobRequest get;
  get.set_job_id(job.id());
  v1::Job after;
  ASSERT_TRUE(again->GetJob(&c, get, &after).ok());
  EXPECT_EQ(after.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(after.failure(), HasSubstr("INSERT: interrupted"));
  EXPECT_THAT(Report(*again, job.id()).html(),
              HasSubstr("Failed at INSERT: interrupted"));
  // Motion was told to stop: the twin's robot stays where it is.
  ASSERT_TRUE(WaitFor([&] {
    grpc::ClientContext sc;
    v1::RobotState s;
    return motion->GetState(&sc, {}, &s).ok() &&
           s.mode() != v1::MOTION_MODE_MOVING;
  }));
  const v1::GroundTruth t1 = Truth();
  absl::SleepFor(absl::Seconds(1));  // an observation window, not a wait
  const v1::GroundTruth t2 = Truth();
  // Inserting, the tool moves 0.15-0.5 mm/s (60-200 urad/s at the joints,
  // 2.5 m out); stopped, the servo settles by a few urad.
  for (int i = 0; i < t1.joints().positions_size(); ++i) {
    EXPECT_NEAR(t1.joints().positions(i), t2.joints().positions(i), 2e-5) << i;
  }
  StopAll({&restarted});
}

TEST_F(CoordinatorTwin, AServiceDownAtStartFailsTheJobAtItsStepNamingIt) {
  const std::string dead = absl::StrCat("127.0.0.1:", FreeTcpPort());
  Running coordinator = StartService(
      "coordinator",
      absl::StrReplaceAll(CoordinatorConfig(TempDb("down")),
                          {{twin_->tracking.endpoints.grpc, dead}}));
  ASSERT_NE(coordinator.channel, nullptr);
  auto stub = v1::CoordinatorService::NewStub(coordinator.channel);
  const v1::Job job = CreateAndStart(*stub, TwinSpec());
  clients::TwinOperator hand(coordinator.channel, cellsim_->channel);
  absl::StatusOr<v1::Job> ended = hand.Run(job.id());
  ASSERT_TRUE(ended.ok()) << ended.status();
  EXPECT_EQ(ended->state(), v1::JOB_STATE_FAILED);
  EXPECT_EQ(ended->steps(0).state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(ended->failure(),
              HasSubstr(absl::StrCat("CHECK_TRACKER: tracking at ", dead,
                                     " (tracking_address) is unreachable")));
  EXPECT_THAT(ended->failure(), HasSubstr("robot stopped"));
  EXPECT_THAT(Report(*stub, job.id()).html(),
              HasSubstr("Failed at CHECK_TRACKER: tracking at"));
  StopAll({&coordinator});
}

// Metrology killed (-9) while MEASURE_WORKPIECE waits for the third hole:
// the step fails naming metrology, the robot is stopped (and stays: twin
// truth), the record up to there is kept.
TEST_F(CoordinatorTwin, AServiceKilledMidStepFailsItStopsTheRobotKeepsTheRecord) {
  Running metrology = StartService(
      "metrology",
      absl::StrReplaceAll(
          LocalConfig("metrology"),
          {{"127.0.0.1:50051", twin_->tracking.endpoints.grpc},
           {"127.0.0.1:50053", calibration_->endpoints.grpc},
           {"visforce-metrology.db", TempPath("killed_met.db")}}));
  ASSERT_NE(metrology.channel, nullptr);
  Running coordinator = StartService(
      "coordinator",
      absl::StrReplaceAll(CoordinatorConfig(TempDb("metrology_killed")),
                          {{twin_->metrology.endpoints.grpc,
                            metrology.endpoints.grpc}}));
  ASSERT_NE(coordinator.channel, nullptr);
  auto stub = v1::CoordinatorService::NewStub(coordinator.channel);
  const v1::Job job = CreateAndStart(*stub, TwinSpec());
  clients::TwinOperator hand(coordinator.channel, cellsim_->channel);
  bool killed = false;
  std::string last;
  absl::StatusOr<v1::Job> ended = hand.Run(job.id(), [&](const v1::JobEvent& e) {
    last = e.message();
    if (!killed && e.step() == v1::STEP_KIND_MEASURE_WORKPIECE &&
        e.job_state() == v1::JOB_STATE_WAITING_FOR_OPERATOR &&
        absl::StrContains(e.message(), "\"hole_03\"")) {
      metrology.process->Signal(SIGKILL);
      killed = true;
    }
  });
  ASSERT_TRUE(killed) << "the job never waited at hole_03; its last event: "
                      << last;
  ASSERT_TRUE(metrology.process->Wait(absl::Seconds(10)).ok());
  // The job may have ended before the hand's last act errs; the record is
  // what counts.
  grpc::ClientContext c;
  v1::GetJobRequest get;
  get.set_job_id(job.id());
  v1::Job after;
  ASSERT_TRUE(stub->GetJob(&c, get, &after).ok());
  EXPECT_EQ(after.state(), v1::JOB_STATE_FAILED) << (ended.ok() ? "" : ended.status().ToString());
  EXPECT_EQ(after.steps(3).state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(after.failure(), HasSubstr(absl::StrCat(
                                   "MEASURE_WORKPIECE: metrology at ",
                                   metrology.endpoints.grpc)));
  EXPECT_THAT(after.failure(), HasSubstr("robot stopped"));
  ExpectRobotStill(*motion_, *cellsim_);
  // Kept: the hand-eye and probe records of the steps before, in the report.
  const v1::JobReport report = Report(*stub, job.id());
  EXPECT_THAT(report.json(), HasSubstr(absl::StrCat("\"record_id\":\"",
                                                    after.steps(1).produced(0),
                                                    "\"")));
  EXPECT_THAT(report.html(), HasSubstr("Failed at MEASURE_WORKPIECE: metrology at"));
  StopAll({&coordinator});
}

}  // namespace
}  // namespace visforce::testing
