#!/usr/bin/env bash
# Step 1: the tracker sees the cell — tracking serves, Motive's rigid bodies
# are defined and tracked, and ee_body holds still within 2 mm / 0.03 rad.
set -euo pipefail
source "$(dirname "$0")/common.sh"
step "tracking at $TRACKING"
$GRPCURL $GRPCURL_TLS "$TRACKING" list >/dev/null
rpc "$TRACKING" grpc.health.v1.Health/Check
rpc "$TRACKING" visforce.v1.TrackingService/GetStatus
rpc "$TRACKING" visforce.v1.TrackingService/ListRigidBodies
rpc "$TRACKING" visforce.v1.TrackingService/GetPose \
  '{"body": "ee_body", "window": "0.5s", "max_position_stddev_m": 0.002, "max_rotation_stddev_rad": 0.03}'
