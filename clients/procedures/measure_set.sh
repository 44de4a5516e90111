#!/usr/bin/env bash
# Step 4: measure a set of holes with the calibrated probe and store it in
# metrology as one point set (named after SIDE unless SET is given). At
# each prompt the probe goes into the next hole and is held still until
# metrology takes the point; on the twin CellSim's PlaceProbe is that
# hand, on a cell (CELLSIM= empty) a person follows the prompts printed.
# Workpiece holes are measured while the robot holds the workpiece, also in
# the frame of ee_body. Prints the stored set (PointSet JSON, for target.sh).
#   measure_set.sh workpiece|mount HOLE...
# e.g. measure_set.sh mount hole_01 hole_02 hole_03 hole_04 > mount.json
# OVERWRITE=true replaces a stored set of that name.
set -euo pipefail
source "$(dirname "$0")/common.sh"
SIDE="${1:?usage: measure_set.sh workpiece|mount HOLE...}"
shift
[ $# -ge 1 ] || { echo "usage: measure_set.sh workpiece|mount HOLE..." >&2; exit 2; }
case "$SIDE" in
  workpiece) BODY="${EE_BODY:-ee_body}" ;;
  mount) BODY="" ;;
  *) echo "measure_set.sh: SIDE is workpiece or mount, not \"$SIDE\"" >&2; exit 2 ;;
esac
SET="${SET:-$SIDE}"
request="$(jq -c -n --arg set "$SET" --arg body "$BODY" --argjson overwrite "${OVERWRITE:-false}" \
  '{set_name: $set, point_names: $ARGS.positional, relative_to_body: $body, overwrite: $overwrite,
    dwell: {dwell: "1s", radius_m: 0.0002, timeout: "120s"}}' --args "$@")"
step "MeasurePointSet $SET (${#} holes) at $METROLOGY"
holes=("$@")
next=0
$GRPCURL $GRPCURL_TLS -max-time $((${#} * 150)) -d "$request" \
    "$METROLOGY" visforce.v1.MetrologyService/MeasurePointSet |
  jq --unbuffered -c . |
  while read -r event; do
    if prompt="$(jq -er '.prompt' <<<"$event")"; then
      probe_into "${SIDE}_${holes[next]}" "$prompt"
      next=$((next + 1))
    elif jq -e '.point' <<<"$event" >/dev/null; then
      jq -r '.point.pointWorld | "  \(.name): \(.position.x) \(.position.y) \(.position.z) m"' \
        <<<"$event" >&2
    else
      jq '.completed' <<<"$event"
    fi
  done
