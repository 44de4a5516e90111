// Seeded random streams for the device models.
//
// Every device draws from its own std::mt19937 derived from the scenario seed
// and a per-device stream id, so adding noise draws to one device does not
// shift another's sequence, and a scenario with the same seed replays exactly.
#ifndef VISFORCE_SIM_DEVICES_SEEDING_H_
#define VISFORCE_SIM_DEVICES_SEEDING_H_

#include <cstdint>
#include <random>

namespace visforce::sim::devices {

// Stream ids of the devices (any distinct constants would do).
inline constexpr uint32_t kRobotStream = 0x524f424f;     // "ROBO"
inline constexpr uint32_t kFtSensorStream = 0x46545345;  // "FTSE"
inline constexpr uint32_t kTrackerStream = 0x5452434b;   // "TRCK"
// The twin's truths (sim/twin_errors.h), drawn once per scenario.
inline constexpr uint32_t kRobotTruthStream = 0x52545255;   // "RTRU"
inline constexpr uint32_t kGraspStream = 0x47525350;        // "GRSP"
inline constexpr uint32_t kTrackerBiasStream = 0x54424941;  // "TBIA"

inline std::mt19937 MakeDeviceRng(uint64_t seed, uint32_t stream) {
  std::seed_seq seq{static_cast<uint32_t>(seed & 0xFFFFFFFFu),
                    static_cast<uint32_t>(seed >> 32), stream};
  return std::mt19937(seq);
}

}  // namespace visforce::sim::devices

#endif  // VISFORCE_SIM_DEVICES_SEEDING_H_
