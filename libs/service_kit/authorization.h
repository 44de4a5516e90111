// Who may call which method, by client-certificate identity
// (ServerOptions.authorization): the rules and the decision, no gRPC.
//
// A client's identities are its verified certificate's subject CN and its
// SAN DNS names (transport_security.h verifies and extracts them). A rule
// gives one identity ("*" = any verified client) a list of methods:
// "pkg.Service/Method", "pkg.Service/*", "*", or "@read" (every method named
// Get*, List*, Stream* or Watch*: the suite's read-only RPCs, by the naming
// the protos follow). Health and reflection are open to every client; any
// other method no rule allows is refused.
//
// The defaults (DefaultAuthorizationRules, used when authorization is on and
// lists no rule) are the cell's roles, one list for every service:
//   coordinator                      every method (it drives the cell)
//   mes                              the coordinator's CreateJob, StartJob,
//                                    AbortJob, ConfirmOperatorStep, and @read
//   reader                           @read
//   tracking, sensor, calibration,   @read (what the services ask each other)
//   metrology, planning, motion
//   * (any verified client)          motion's Stop: stopping the robot is
//                                    never refused to a known client
// So only the coordinator may move the robot (MoveJoints, MoveLinear,
// ExecuteTrajectory, Approach, Insert) or write calibrations.
#ifndef VISFORCE_LIBS_SERVICE_KIT_AUTHORIZATION_H_
#define VISFORCE_LIBS_SERVICE_KIT_AUTHORIZATION_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "libs/service_kit/server_options.pb.h"

namespace visforce::service_kit {

// The defaults described above.
std::vector<AuthorizationRule> DefaultAuthorizationRules();

// Health ("/grpc.health.v1.Health/...") and server reflection: callable by
// any client, even one without a certificate.
bool IsOpenMethod(absl::string_view path);

// "GetPose", "ListJobs", "StreamWrench", "WatchJob": the @read group.
bool IsReadMethod(absl::string_view method_name);

class AuthorizationPolicy {
 public:
  // Checks every rule (identity set, each allow entry well formed; the
  // error names the field "server.authorization.rule[2].allow[0]: ...").
  // No rule = DefaultAuthorizationRules().
  static absl::StatusOr<AuthorizationPolicy> Create(
      const AuthorizationOptions& options);

  // True if a rule for one of `identities` (or for "*") allows `path`
  // ("/pkg.Service/Method").
  bool Allows(const std::vector<std::string>& identities,
              absl::string_view path) const;

  const std::vector<AuthorizationRule>& rules() const { return rules_; }

 private:
  std::vector<AuthorizationRule> rules_;
};

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_AUTHORIZATION_H_
