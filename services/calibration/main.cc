// visforce-calibration: see README.md for flags, ports and the options file.
#include "services/calibration/calibration_service.h"

int main(int argc, char** argv) {
  return visforce::service_kit::RunServiceMain<
      visforce::calibration::CalibrationOptions,
      visforce::calibration::ParsedOptions>(
      argc, argv, "calibration", visforce::calibration::DefaultOptions(),
      visforce::calibration::ValidateOptions, visforce::calibration::Create);
}
