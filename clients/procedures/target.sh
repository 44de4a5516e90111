#!/usr/bin/env bash
# Step 5: the target pose. Registers the measured workpiece holes onto the
# mount holes (the rigid motion and the matching error per hole), then
# carries the tracked ee_body by that motion and maps it through the
# hand-eye into the robot: the tool pose in base where the workpiece sits
# on the mount, as the coordinator's COMPUTE_TARGET does. Prints the
# TargetPose (keep it for approach.sh); exit 1 if it is not reachable.
# The coordinator's go/no-go (will the pins be caught) is not repeated
# here: read the per-hole errors before going on.
#   target.sh WORKPIECE MOUNT   each a point set stored in metrology (by
#                               name, as measure_set.sh stores it) or a
#                               file holding one (PointSet JSON)
# e.g. target.sh workpiece mount > target.json
# HAND_EYE_ID: the hand-eye record (empty = calibration's active one);
# METHOD: RegistrationMethod (REGISTRATION_METHOD_SVD).
set -euo pipefail
source "$(dirname "$0")/common.sh"
WORKPIECE="${1:?usage: target.sh WORKPIECE MOUNT}"
MOUNT="${2:?usage: target.sh WORKPIECE MOUNT}"
HAND_EYE_ID="${HAND_EYE_ID:-}"
METHOD="${METHOD:-REGISTRATION_METHOD_SVD}"
EE_BODY="${EE_BODY:-ee_body}"

point_set() {
  if [ -f "$1" ]; then
    cat "$1"
  else
    rpc "$METROLOGY" visforce.v1.MetrologyService/GetPointSet "{\"name\": \"$1\"}"
  fi
}
workpiece="$(point_set "$WORKPIECE")"
mount="$(point_set "$MOUNT")"
step "RegisterPointSets at $PLANNING"
registration="$(rpc "$PLANNING" visforce.v1.PlanningService/RegisterPointSets \
  "$(jq -c -n --argjson w "$workpiece" --argjson m "$mount" --arg method "$METHOD" \
    '{workpiece_points: ($w.pointsWorld // $w.points_world),
      mount_points: ($m.pointsWorld // $m.points_world), method: $method}')")"
jq -r 'def mm: ((. // 0) * 1e6 | round) / 1e3;
  "registration rms \(.rms3dM | mm) mm, max \(.maxDistanceM | mm) mm",
  (.errors[] | "  \(.name): \(.distanceM | mm) mm\(if .outlier then " (outlier)" else "" end)")' \
  <<<"$registration" >&2
step "$EE_BODY now (tracking) and the robot's joints (motion)"
eebody="$(rpc "$TRACKING" visforce.v1.TrackingService/GetPose \
  "{\"body\": \"$EE_BODY\", \"window\": \"1s\", \"max_position_stddev_m\": 0.002, \"max_rotation_stddev_rad\": 0.03}")"
state="$(rpc "$MOTION" visforce.v1.MotionService/GetState)"
step "ComputeTargetPose at $PLANNING"
target="$(rpc "$PLANNING" visforce.v1.PlanningService/ComputeTargetPose \
  "$(jq -c -n --argjson r "$registration" --argjson p "$eebody" --argjson s "$state" \
    --arg id "$HAND_EYE_ID" \
    '{workpiece_to_mount: $r.workpieceToMount, X_world_eebody: $p.XWorldBody,
      hand_eye_calibration_id: $id, current_joints: $s.joints}')")"
printf '%s\n' "$target"
if ! jq -e '.reachable == true' <<<"$target" >/dev/null; then
  echo "the target pose is not reachable: $(jq -r '.unreachableReason // ""' <<<"$target")" >&2
  exit 1
fi
