#include "libs/service_kit/authorization.h"

#include <algorithm>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "libs/service_kit/request_limits.h"

namespace visforce::service_kit {
namespace {

AuthorizationRule Rule(std::string identity, std::vector<std::string> allow) {
  AuthorizationRule rule;
  rule.set_identity(std::move(identity));
  for (auto& a : allow) rule.add_allow(std::move(a));
  return rule;
}

constexpr absl::string_view kReadGroup = "@read";

// "pkg.Service" has a dot, no slash and no blank.
bool IsServiceName(absl::string_view name) {
  return !name.empty() && absl::StrContains(name, '.') &&
         name.find_first_of("/ \t*") == absl::string_view::npos &&
         name.front() != '.' && name.back() != '.';
}

bool IsMethodName(absl::string_view name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
           (c >= '0' && c <= '9') || c == '_';
  });
}

absl::Status CheckAllow(absl::string_view allow, absl::string_view field) {
  if (allow == "*" || allow == kReadGroup) return absl::OkStatus();
  const size_t slash = allow.find('/');
  if (slash != absl::string_view::npos &&
      IsServiceName(allow.substr(0, slash)) &&
      (allow.substr(slash + 1) == "*" ||
       IsMethodName(allow.substr(slash + 1)))) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat(
      field, ": \"", Echo(allow),
      "\" is not \"pkg.Service/Method\", \"pkg.Service/*\", \"*\" or "
      "\"@read\""));
}

// `path` "/pkg.Service/Method" against one allow entry.
bool Matches(absl::string_view allow, absl::string_view path) {
  path = absl::StripPrefix(path, "/");
  if (allow == "*") return true;
  const size_t slash = path.rfind('/');
  if (slash == absl::string_view::npos) return false;
  const absl::string_view service = path.substr(0, slash);
  const absl::string_view method = path.substr(slash + 1);
  if (allow == kReadGroup) return IsReadMethod(method);
  if (absl::EndsWith(allow, "/*")) {
    return allow.substr(0, allow.size() - 2) == service;
  }
  return allow == path;
}

}  // namespace

std::vector<AuthorizationRule> DefaultAuthorizationRules() {
  const std::string coordinator = "visforce.v1.CoordinatorService/";
  std::vector<AuthorizationRule> rules = {
      Rule("coordinator", {"*"}),
      Rule("mes",
           {coordinator + "CreateJob", coordinator + "StartJob",
            coordinator + "AbortJob", coordinator + "ConfirmOperatorStep",
            std::string(kReadGroup)}),
      Rule("reader", {std::string(kReadGroup)}),
  };
  for (const char* service : {"tracking", "sensor", "calibration", "metrology",
                              "planning", "motion"}) {
    rules.push_back(Rule(service, {std::string(kReadGroup)}));
  }
  rules.push_back(Rule("*", {"visforce.v1.MotionService/Stop"}));
  return rules;
}

bool IsOpenMethod(absl::string_view path) {
  return absl::StartsWith(path, "/grpc.health.v1.Health/") ||
         absl::StartsWith(path, "/grpc.reflection.v1alpha.ServerReflection/") ||
         absl::StartsWith(path, "/grpc.reflection.v1.ServerReflection/");
}

bool IsReadMethod(absl::string_view method_name) {
  for (absl::string_view verb : {"Get", "List", "Stream", "Watch"}) {
    // "Get" alone or "Getaway" is no verb: the next letter is a capital.
    if (method_name.size() > verb.size() &&
        absl::StartsWith(method_name, verb) &&
        method_name[verb.size()] >= 'A' && method_name[verb.size()] <= 'Z') {
      return true;
    }
  }
  return false;
}

absl::StatusOr<AuthorizationPolicy> AuthorizationPolicy::Create(
    const AuthorizationOptions& options) {
  AuthorizationPolicy policy;
  for (int i = 0; i < options.rule_size(); ++i) {
    const AuthorizationRule& rule = options.rule(i);
    const std::string field =
        absl::StrCat("server.authorization.rule[", i, "]");
    if (rule.identity().empty() ||
        rule.identity().find_first_of(" \t\r\n") != std::string::npos) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".identity: \"", Echo(rule.identity()),
          "\" is not a certificate name (the CN or a SAN DNS name) or \"*\""));
    }
    if (rule.allow_size() == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".allow: empty; list what \"", rule.identity(),
                       "\" may call (or remove the rule)"));
    }
    for (int j = 0; j < rule.allow_size(); ++j) {
      if (auto s =
              CheckAllow(rule.allow(j), absl::StrCat(field, ".allow[", j, "]"));
          !s.ok()) {
        return s;
      }
    }
    policy.rules_.push_back(rule);
  }
  if (policy.rules_.empty()) policy.rules_ = DefaultAuthorizationRules();
  return policy;
}

bool AuthorizationPolicy::Allows(const std::vector<std::string>& identities,
                                 absl::string_view path) const {
  if (IsOpenMethod(path)) return true;
  for (const AuthorizationRule& rule : rules_) {
    const bool mine = rule.identity() == "*"
                          ? !identities.empty()
                          : std::find(identities.begin(), identities.end(),
                                      rule.identity()) != identities.end();
    if (!mine) continue;
    for (const std::string& allow : rule.allow()) {
      if (Matches(allow, path)) return true;
    }
  }
  return false;
}

}  // namespace visforce::service_kit
