#!/usr/bin/env bash
# Step 4: measure one hole with the calibrated probe (the active tip
# record): the point in world with its standard deviation.
#   measure_point.sh HOLE [RELATIVE_TO_BODY]
# e.g. measure_point.sh mount_hole_03; measure_point.sh workpiece_hole_03 ee_body
set -euo pipefail
source "$(dirname "$0")/common.sh"
HOLE="${1:?usage: measure_point.sh HOLE [RELATIVE_TO_BODY]}"
probe_into "$HOLE"
rpc "$METROLOGY" visforce.v1.MetrologyService/MeasurePoint \
  "{\"name\": \"$HOLE\", \"relative_to_body\": \"${2:-}\", \"dwell\": {\"dwell\": \"1s\", \"radius_m\": 0.0002, \"timeout\": \"30s\"}}"
