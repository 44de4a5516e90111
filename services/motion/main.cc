// visforce-motion: see README.md for flags, ports and the options file.
#include "services/motion/motion_service.h"

int main(int argc, char** argv) {
  return visforce::service_kit::RunServiceMain<visforce::motion::MotionOptions,
                                               visforce::motion::ParsedOptions>(
      argc, argv, "motion", visforce::motion::DefaultOptions(),
      visforce::motion::ValidateOptions, visforce::motion::Create);
}
