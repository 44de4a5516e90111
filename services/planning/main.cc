// visforce-planning: see README.md for flags, ports and the options file.
#include "services/planning/planning_service.h"

int main(int argc, char** argv) {
  return visforce::service_kit::RunServiceMain<
      visforce::planning::PlanningOptions, visforce::planning::ParsedOptions>(
      argc, argv, "planning", visforce::planning::DefaultOptions(),
      visforce::planning::ValidateOptions, visforce::planning::Create);
}
