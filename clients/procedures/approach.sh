#!/usr/bin/env bash
# Step 6: to the pins. Plans the joint trajectory from where the robot
# stands to the stand-off before the target (planning PlanApproach), runs
# it (motion ExecuteTrajectory), then approaches the target along the
# tool's z under visual guidance until contact (motion Approach, a stream
# of one event per RSI cycle, printed one line per event). Exit 1 unless
# it ends on contact. Needs the payload model in sensor (checked first,
# before anything moves). On a cell a person watches with a hand on the
# enabling switch; nothing else is done by hand.
#   approach.sh TARGET.json   the TargetPose target.sh printed
# STANDOFF_M (0.05), SPEED (0.2 of the joint limits) for the move to the
# stand-off; CONTACT_FORCE_N (30, the paper's switch to insertion);
# HAND_EYE_ID (empty = calibration's active record); EE_BODY (ee_body).
set -euo pipefail
source "$(dirname "$0")/common.sh"
TARGET="${1:?usage: approach.sh TARGET.json}"
STANDOFF_M="${STANDOFF_M:-0.05}"
SPEED="${SPEED:-0.2}"
CONTACT_FORCE_N="${CONTACT_FORCE_N:-30}"
HAND_EYE_ID="${HAND_EYE_ID:-}"
target="$(jq -c '.XBaseToolTarget // .X_base_tool_target' "$TARGET")"
[ "$target" != null ] || { echo "$TARGET holds no XBaseToolTarget (a TargetPose from target.sh)" >&2; exit 2; }
events="$(mktemp)"
trap 'rm -f "$events"' EXIT

step "payload model (sensor at $SENSOR)"
need_payload
step "PlanApproach at $PLANNING"
state="$(rpc "$MOTION" visforce.v1.MotionService/GetState)"
plan="$(rpc "$PLANNING" visforce.v1.PlanningService/PlanApproach \
  "$(jq -c -n --argjson s "$state" --argjson t "$target" --argjson standoff "$STANDOFF_M" \
    --argjson speed "$SPEED" \
    '{X_base_tool_current: $s.XBaseTool, X_base_tool_target: $t,
      insertion_axis_tool: {z: 1}, standoff_m: $standoff, current_joints: $s.joints,
      speed_fraction: $speed}')")"
step "ExecuteTrajectory to the stand-off ($(jq -r '.durationS' <<<"$plan") s)"
jq -c '{trajectory: .trajectory}' <<<"$plan" |
  $GRPCURL $GRPCURL_TLS -max-time 600 -d @ "$MOTION" visforce.v1.MotionService/ExecuteTrajectory >/dev/null
step "Approach to contact (|F| > $CONTACT_FORCE_N N)"
jq -c -n --argjson t "$target" --arg id "$HAND_EYE_ID" --arg body "${EE_BODY:-ee_body}" \
  --argjson force "$CONTACT_FORCE_N" \
  '{X_base_tool_target: $t, guidance_body: $body, hand_eye_calibration_id: $id,
    contact_force_n: $force}' |
  $GRPCURL $GRPCURL_TLS -max-time 120 -d @ "$MOTION" visforce.v1.MotionService/Approach |
  stream_events '{remainingM, lateralErrorM, force: .FTool.force, contact: (.contact // false)}' \
    contact "the approach ended without contact" "$events"
# What is left to the seated pose along its z (as the coordinator's INSERT
# takes it): the seat depth insert.sh needs.
state="$(rpc "$MOTION" visforce.v1.MotionService/GetState)"
depth="$(jq -n --argjson s "$state" --argjson t "$target" "$JQ_QUATERNIONS"'
  qzaxis($t.orientation) as $z | ($s.XBaseTool.position) as $p |
  ((($t.position.x // 0) - ($p.x // 0)) * $z.x + (($t.position.y // 0) - ($p.y // 0)) * $z.y +
   (($t.position.z // 0) - ($p.z // 0)) * $z.z) * 1e6 | round / 1e6')"
step "contact, $depth m before the seated pose: next insert.sh $depth"
