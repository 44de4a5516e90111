// The RSI codec's CartesianPose <-> geometry::KukaFrame, the one conversion
// between the wire's pose and the geometry library's (motion reads the
// controller's RIst with it; the twin's controller writes RIst/RSol with it).
// Both are X Y Z in metres and A B C in radians, Z-Y'-X'' (the codec has
// already converted the wire's mm and degrees).
#ifndef VISFORCE_LIBS_DRIVERS_RSI_KUKA_FRAME_H_
#define VISFORCE_LIBS_DRIVERS_RSI_KUKA_FRAME_H_

#include "libs/drivers/rsi/rsi_codec.h"
#include "libs/geometry/kuka.h"

namespace visforce::drivers::rsi {

geometry::KukaFrame ToKukaFrame(const CartesianPose& pose);
CartesianPose ToCartesianPose(const geometry::KukaFrame& frame);

}  // namespace visforce::drivers::rsi

#endif  // VISFORCE_LIBS_DRIVERS_RSI_KUKA_FRAME_H_
