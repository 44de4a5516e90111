#!/usr/bin/env bash
# Step 7: the insertion from pin contact (after approach.sh): force control
# along the tool's z pushing with PUSH_FORCE_N, compliant across it, the
# advance stopping as the side load reaches the paper's thresholds (30 N,
# 3 N·m), until the mounting faces meet. One line per event (every RSI
# cycle); exit 1 unless it ends seated. Needs the payload model in sensor.
# On a cell a person watches with a hand on the enabling switch.
#   insert.sh SEAT_DEPTH_M   travel from contact to the seat, metres (the
#                            distance approach.sh reported at contact)
# FORCE_THRESHOLD_N (30), TORQUE_THRESHOLD_NM (3), PUSH_FORCE_N (10);
# GUIDE_PINS: the two guide pins in the tool frame as JSON, e.g.
#   '[{"x": 0.1, "y": -0.2, "z": 0.05}, {"x": -0.1, "y": 0.2, "z": 0.05}]'
# (none by default: the whole face complies as one).
set -euo pipefail
source "$(dirname "$0")/common.sh"
SEAT_DEPTH_M="${1:?usage: insert.sh SEAT_DEPTH_M}"
request="$(jq -c -n --argjson depth "$SEAT_DEPTH_M" \
  --argjson force "${FORCE_THRESHOLD_N:-30}" --argjson torque "${TORQUE_THRESHOLD_NM:-3}" \
  --argjson push "${PUSH_FORCE_N:-10}" --argjson pins "${GUIDE_PINS:-[]}" \
  '{insertion_axis_tool: {z: 1}, seat_depth_m: $depth, force_threshold_n: $force,
    torque_threshold_nm: $torque, insertion_force_n: $push, guide_pins_tool: $pins}')"
events="$(mktemp)"
trap 'rm -f "$events"' EXIT

step "payload model (sensor at $SENSOR)"
need_payload
step "Insert at $MOTION"
$GRPCURL $GRPCURL_TLS -max-time 300 -d "$request" "$MOTION" visforce.v1.MotionService/Insert |
  stream_events '{phase, depthM, force: .FTool.force, torque: .FTool.torque, seated: (.seated // false)}' \
    seated "not seated" "$events"
step "seated at depth $(tail -n 1 "$events" | jq -r '(.depthM // 0) * 1e3') mm"
