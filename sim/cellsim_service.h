// visforce-cellsim: options, their checks, and the gRPC service.
//
// The service owns one RealtimeCell (sim/realtime_cell.h): the physics on its
// own thread and the RSI, Net F/T and Motive emulators at the option
// addresses. LoadScenario builds the new cell first (a bad scenario is
// INVALID_ARGUMENT and leaves the running one alone), then replaces the
// running one (the ports are released and bound again).
//
// Default scenario: options.scenario_path, or when empty the built-in
// kDefaultScenarioPath (VISFORCE_SOURCE_DIR "/sim/scenarios/
// paper_default.textproto", compiled in).
//
// Hole names for PlaceProbe: "mount/hole_03" (a mount hole of the scenario,
// fixed in world) and "workpiece/hole_03" (a workpiece hole, following the
// workpiece as the robot moves); "mount_hole_03" / "workpiece_hole_03" are
// accepted too. The probe is held as an operator holds it
// (sim/probe_motion.h): the shaft (tip to body origin) out of the hole's
// face along its axis, tilted up to 10 deg, the marker tree turned to face
// the cameras (the tracker's depth axis) give or take 15 deg of yaw, seeded
// by the scenario seed and the hole name. Hand tremor of tremor_m (the
// steady standard deviation per axis of the tip): the ball settling into
// the hole (0.2 s), a slow drift (1.5 s) and 8-12 Hz tremor. RemoveProbe moves the probe 100 m away and hides it from the tracker
// (the start-up state); PlaceProbe and PivotProbe show it again.
//
// Faults run on a scheduler thread (20 ms resolution):
//   TRACKER_DROPOUT  Motive SetBodyHidden(target or both bodies) while active
//   SENSOR_STALL     Net F/T InjectStall, renewed in 100 ms slices while
//                    active (so ClearFaults ends it within 100 ms)
//   PACKET_LOSS      "netft" only (SetPacketLoss); "rsi"/"natnet" are
//                    FAILED_PRECONDITION (the emulators lack it)
//   ROBOT_STOP       KUKA RequestStop at the start; RestartRsi at the end of
//                    a finite duration or on ClearFaults
// FaultSchedule lists the faults pending or active.
#ifndef VISFORCE_SIM_CELLSIM_SERVICE_H_
#define VISFORCE_SIM_CELLSIM_SERVICE_H_

#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "sim/cellsim_options.pb.h"
#include "sim/realtime_cell.h"
#include "visforce/v1/cellsim.grpc.pb.h"

namespace visforce::cellsim {

// The scenario loaded when options.scenario_path is empty.
extern const char kDefaultScenarioPath[];
// Where LoadScenario's path may point when options.scenarios_dir is empty.
extern const char kDefaultScenariosDir[];

// Built-in defaults: loopback addresses and the default ports of README.md.
CellSimOptions DefaultOptions();

// Checked once at start-up; the message names the offending field.
absl::Status ValidateOptions(const CellSimOptions& options);

class CellSimServiceImpl final : public visforce::v1::CellSimService::Service {
 public:
  explicit CellSimServiceImpl(const CellSimOptions& options);
  ~CellSimServiceImpl() override;

  // Loads the start-up scenario and starts the cell and the fault scheduler.
  absl::Status Start();
  // Stops the scheduler and the cell (joins); idempotent.
  void Shutdown();

  grpc::Status LoadScenario(grpc::ServerContext* context,
                            const v1::LoadScenarioRequest* request,
                            v1::ScenarioSummary* response) override;
  grpc::Status GetSimStatus(grpc::ServerContext* context,
                            const v1::GetSimStatusRequest* request,
                            v1::SimStatus* response) override;
  grpc::Status RestartRsi(grpc::ServerContext* context,
                          const v1::RestartRsiRequest* request,
                          v1::SimStatus* response) override;
  grpc::Status PlaceProbe(grpc::ServerContext* context,
                          const v1::PlaceProbeRequest* request,
                          v1::ProbeState* response) override;
  grpc::Status PivotProbe(grpc::ServerContext* context,
                          const v1::PivotProbeRequest* request,
                          v1::ProbeState* response) override;
  grpc::Status RemoveProbe(grpc::ServerContext* context,
                           const v1::RemoveProbeRequest* request,
                           v1::ProbeState* response) override;
  grpc::Status ScheduleFault(grpc::ServerContext* context,
                             const v1::ScheduleFaultRequest* request,
                             v1::FaultSchedule* response) override;
  grpc::Status ClearFaults(grpc::ServerContext* context,
                           const v1::ClearFaultsRequest* request,
                           v1::FaultSchedule* response) override;
  grpc::Status GetGroundTruth(grpc::ServerContext* context,
                              const v1::GetGroundTruthRequest* request,
                              v1::GroundTruth* response) override;

 private:
  struct ActiveFault {
    v1::Fault fault;
    absl::Time start;
    absl::Time end;  // InfiniteFuture when open-ended
    bool active = false;
    absl::Time stall_renew;  // SENSOR_STALL: when to inject the next slice
  };

  // Builds and starts a cell for `scenario`, replacing the running one.
  absl::Status StartCell(const sim::Scenario& scenario)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void SchedulerLoop();
  // One line when RSI stops (with its reason) and one when it restarts.
  void LogRsiTransitions() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ApplyFault(ActiveFault& f, bool on) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ClearAllFaults() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FillSchedule(v1::FaultSchedule* response) ABSL_SHARED_LOCKS_REQUIRED(mu_);
  void HideProbe(bool hidden) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FillProbeState(v1::ProbeState* response)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const CellSimOptions options_;
  absl::Mutex mu_;
  std::unique_ptr<sim::RealtimeCell> cell_ ABSL_GUARDED_BY(mu_);
  std::string probe_state_ ABSL_GUARDED_BY(mu_) = "away";
  std::string probe_hole_ ABSL_GUARDED_BY(mu_);
  std::vector<ActiveFault> faults_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  // RSI's state as the scheduler last saw it, for one line on a stop (with
  // its reason) and one on the restart.
  bool rsi_was_stopped_ ABSL_GUARDED_BY(mu_) = false;
  std::thread scheduler_;
};

// Builds the service, loads the start-up scenario, starts the cell and
// registers it with `host` (stopped at host shutdown).
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CellSimOptions& options, service_kit::ServiceHost& host);

}  // namespace visforce::cellsim

#endif  // VISFORCE_SIM_CELLSIM_SERVICE_H_
