// KUKA RobotSensorInterface (RSI) "Ethernet" XML telegrams.
//
// The controller sends one <Rob> telegram per interpolation cycle (4 ms or
// 12 ms) over UDP; the PC must answer with a <Sen> telegram that echoes the
// cycle's IPOC before the cycle ends. Which elements appear is set by the
// RSI_Ethernet.xml config on the controller; we read the usual ones:
//
//   <Rob TYPE="KUKA">
//     <RIst X=".." Y=".." Z=".." A=".." B=".." C=".."/>   actual TCP pose
//     <RSol X=".." .. C=".."/>                            setpoint TCP pose
//     <AIPos A1=".." .. A6=".."/>                         actual axes
//     <ASPos A1=".." .. A6=".."/>                         setpoint axes
//     <Delay D=".."/>                                     late telegrams
//     <IPOC>4208050208</IPOC>                             cycle timestamp
//   </Rob>
//
// and we write
//
//   <Sen Type="ImFree">
//     <EStr>..</EStr>                      optional message text
//     <RKorr X=".." .. C=".."/>            optional Cartesian correction
//     <AK A1=".." .. A6=".."/>             axis correction
//     <Stop>0</Stop>                       stop flag (element name
//     configurable) <IPOC>4208050208</IPOC>              echo of the
//     controller's IPOC
//   </Sen>
//
// Units: the wire carries mm and degrees (X Y Z in mm, A B C and A1..A6 in
// deg). Every struct here holds SI: metres and radians; the codec converts.
// A, B, C are KUKA's Z-Y'-X'' angles (see libs/geometry/kuka.h). The axis
// correction in AK is relative to the axis position at RSI start (the usual
// "absolute correction" RSI object setup); RKorr likewise.
#ifndef VISFORCE_LIBS_DRIVERS_RSI_RSI_CODEC_H_
#define VISFORCE_LIBS_DRIVERS_RSI_RSI_CODEC_H_

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace visforce::drivers::rsi {

// Datagrams larger than this are rejected unparsed (RSI telegrams are well
// under 1 KiB; the controller's own limit is a few KiB).
inline constexpr size_t kMaxPacketBytes = 4096;

// A TCP pose as KUKA reports it, converted to SI.
struct CartesianPose {
  double x = 0, y = 0, z = 0;  // m
  double a = 0, b = 0, c = 0;  // rad, Z-Y'-X''
};

using AxisVector = std::array<double, 6>;  // A1..A6, rad

// One decoded <Rob> telegram. Elements the controller's config does not send
// stay empty; IPOC is always present (a telegram without it is rejected).
struct RobotState {
  std::string type;                            // TYPE attribute of <Rob>
  std::optional<CartesianPose> actual_pose;    // RIst
  std::optional<CartesianPose> setpoint_pose;  // RSol
  std::optional<AxisVector> actual_axes;       // AIPos
  std::optional<AxisVector> setpoint_axes;     // ASPos
  // <Delay D>: telegrams the controller counted as answered late.
  std::optional<int64_t> late_telegrams;
  uint64_t ipoc = 0;
};

// Decodes a <Rob> telegram. Errors: oversize, malformed XML, root not <Rob>,
// missing/duplicate/empty IPOC, a known element given twice, a missing
// attribute in a known element, or a non-numeric / non-finite value.
// Unknown elements and attributes are ignored.
absl::StatusOr<RobotState> DecodeRobotState(absl::string_view xml);

// The PC's answer for one cycle.
struct SensorReply {
  std::optional<AxisVector> axis_correction;          // AK, rad
  std::optional<CartesianPose> cartesian_correction;  // RKorr, m / rad
  bool stop = false;
  std::string message;  // EStr; omitted when empty
  uint64_t ipoc = 0;    // must echo the telegram being answered
};

struct SensorReplyOptions {
  std::string type = "ImFree";        // <Sen Type="...">
  std::string stop_element = "Stop";  // <Stop>0|1</Stop>
  int decimals = 6;                   // digits after the point on the wire
};

// Encodes the <Sen> answer. Errors: a non-finite correction (named), an
// option that is not a plain XML name, or decimals outside [0, 12].
absl::StatusOr<std::string> EncodeSensorReply(
    const SensorReply& reply, const SensorReplyOptions& options = {});

// The other direction, used by the cell twin to play the controller.
absl::StatusOr<std::string> EncodeRobotState(const RobotState& state,
                                             int decimals = 6);
absl::StatusOr<SensorReply> DecodeSensorReply(
    absl::string_view xml, const SensorReplyOptions& options = {});

}  // namespace visforce::drivers::rsi

#endif  // VISFORCE_LIBS_DRIVERS_RSI_RSI_CODEC_H_
