#!/usr/bin/env bash
# Step 2: hand-eye calibration (AX = XB): the robot visits COUNT poses
# around where it stands backed off BACKOFF_M (0.1 m) against the
# insertion axis (the tool's z: the poses swing the workpiece by tens of
# centimetres and the mount is in front; on the twin, poses around the
# start itself drove it into the mount); at each the tool pose the robot
# reports and the tracked ee_body pose make one sample; the solve gives
# X_world_base and X_tool_eebody, stored and made active. The robot ends
# where it started.
# The moves are real: on a cell a person keeps the cell clear and holds the
# enabling switch; on the twin nobody needs to do anything.
#   hand_eye.sh [COUNT]   poses, default 12 (at least 3; 12 as the paper)
# SPEED: fraction of the KR210's joint speed limits for the moves (0.2).
# PAYLOAD=identify: also the F/T sensor's mean reading at each pose (sensor
# GetWrench, 0.2 s) with the sensor's orientation, R_base_tool ·
# R_flange_tool^-1 · R_flange_sensor (the base taken as level, z up), then
# IdentifyPayload applied in sensor: the payload model Approach and Insert
# compensate gravity with. Its reply follows SolveHandEye's.
set -euo pipefail
source "$(dirname "$0")/common.sh"
COUNT="${1:-12}"
SPEED="${SPEED:-0.2}"
BACKOFF_M="${BACKOFF_M:-0.1}"
EE_BODY="${EE_BODY:-ee_body}"
# The averaged pose of ee_body at each stop: a second of frames, refused if
# the body moves (the tracker scatters its rotation by ~0.3 deg a frame).
POSE="{\"body\": \"$EE_BODY\", \"window\": \"1s\", \"max_position_stddev_m\": 0.002, \"max_rotation_stddev_rad\": 0.03}"
PAYLOAD="${PAYLOAD:-}"
samples="$(mktemp)"
wrenches="$(mktemp)"
trap 'rm -f "$samples" "$wrenches"' EXIT

step "$EE_BODY in view (tracking at $TRACKING), before anything moves"
rpc "$TRACKING" visforce.v1.TrackingService/GetPose "$POSE" >/dev/null
if [ "$PAYLOAD" = identify ]; then
  step "the F/T sensor reads (sensor at $SENSOR)"
  rpc "$SENSOR" visforce.v1.SensorService/GetWrench '{"window": "0.2s"}' >/dev/null
fi
step "where the robot stands (motion at $MOTION)"
start="$(rpc "$MOTION" visforce.v1.MotionService/GetState)"
step "$COUNT poses about it, $BACKOFF_M m back (calibration at $CALIBRATION)"
poses="$(rpc "$CALIBRATION" visforce.v1.CalibrationService/GenerateHandEyePoses \
  "$(jq -c --argjson n "$COUNT" --argjson b "$BACKOFF_M" "$JQ_QUATERNIONS"'
    .XBaseTool as $X | qzaxis($X.orientation) as $z |
    {X_base_tool_nominal: ($X | .position = {x: ((.position.x // 0) - $b * $z.x),
                                             y: ((.position.y // 0) - $b * $z.y),
                                             z: ((.position.z // 0) - $b * $z.z)}),
     count: $n}' <<<"$start")")"
n="$(jq '.joints | length' <<<"$poses")"
for ((i = 0; i < n; ++i)); do
  step "pose $((i + 1)) of $n"
  rpc "$MOTION" visforce.v1.MotionService/MoveJoints \
    "$(jq -c --argjson i "$i" --argjson s "$SPEED" '{target: .joints[$i], speed_fraction: $s}' <<<"$poses")" >/dev/null
  eebody="$(rpc "$TRACKING" visforce.v1.TrackingService/GetPose "$POSE")"
  here="$(rpc "$MOTION" visforce.v1.MotionService/GetState)"
  jq -c -n --argjson state "$here" --argjson pose "$eebody" \
    '{X_base_tool: $state.XBaseTool, X_world_eebody: $pose.XWorldBody}' >>"$samples"
  if [ "$PAYLOAD" = identify ]; then
    wrench="$(rpc "$SENSOR" visforce.v1.SensorService/GetWrench '{"window": "0.2s"}')"
    if status="$(jq -e '.mean.statusWord // empty' <<<"$wrench")"; then
      step "pose $((i + 1)): the F/T sensor flags its reading (status word $status:" \
        "saturated, in contact?); left out of the payload fit"
      continue
    fi
    jq -c -n --argjson s "$here" --argjson w "$wrench" "$JQ_QUATERNIONS"'
      {R_gravity_sensor: qmul(qmul($s.XBaseTool.orientation; qinv($s.XFlangeTool.orientation));
                              $s.XFlangeSensor.orientation),
       F_sensor: $w.mean.FSensor}' >>"$wrenches"
  fi
done
step "back to the start"
rpc "$MOTION" visforce.v1.MotionService/MoveJoints \
  "$(jq -c --argjson s "$SPEED" '{target: .joints, speed_fraction: $s}' <<<"$start")" >/dev/null
step "SolveHandEye over $n samples: stored and active"
jq -s -c '{samples: ., store: true, activate: true, created_by: "hand_eye.sh"}' "$samples" |
  $GRPCURL $GRPCURL_TLS -d @ "$CALIBRATION" visforce.v1.CalibrationService/SolveHandEye
if [ "$PAYLOAD" = identify ]; then
  step "IdentifyPayload over $(wc -l <"$wrenches") readings, applied (sensor at $SENSOR)"
  jq -s -c '{samples: ., apply: true}' "$wrenches" |
    $GRPCURL $GRPCURL_TLS -d @ "$SENSOR" visforce.v1.SensorService/IdentifyPayload
fi
