#include "libs/drivers/rsi/kuka_frame.h"

namespace visforce::drivers::rsi {

geometry::KukaFrame ToKukaFrame(const CartesianPose& pose) {
  return geometry::KukaFrame{pose.x, pose.y, pose.z, pose.a, pose.b, pose.c};
}

CartesianPose ToCartesianPose(const geometry::KukaFrame& frame) {
  return CartesianPose{frame.x, frame.y, frame.z, frame.a, frame.b, frame.c};
}

}  // namespace visforce::drivers::rsi
