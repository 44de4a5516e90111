#!/usr/bin/env bash
# Step 3: calibrate the probe tip by pivoting it in a divot; stores and
# activates the tip record. On the twin the hand is PlaceProbe + PivotProbe
# (DIVOT, default mount_hole_09); on the cell the operator pivots while
# CalibrateProbe records (CELLSIM= empty).
#   probe_tip.sh [SECONDS]   recording time, default 30
set -euo pipefail
source "$(dirname "$0")/common.sh"
SECONDS_TO_RECORD="${1:-30}"
if [ -n "$CELLSIM" ]; then
  step "twin: the probe into ${DIVOT:-mount_hole_09}, pivoting"
  rpc "$CELLSIM" visforce.v1.CellSimService/PlaceProbe \
    "{\"hole\": \"${DIVOT:-mount_hole_09}\", \"tremor_m\": 0.00002}" >/dev/null
  rpc "$CELLSIM" visforce.v1.CellSimService/PivotProbe >/dev/null
else
  step "pivot the probe about its tip in the divot for ${SECONDS_TO_RECORD} s"
fi
step "CalibrateProbe at $METROLOGY"
$GRPCURL $GRPCURL_TLS -max-time $((SECONDS_TO_RECORD + 30)) \
  -d "{\"probe_body\": \"probe_body\", \"duration\": \"${SECONDS_TO_RECORD}s\", \"solver\": {\"method\": \"PIVOT_METHOD_LEAST_SQUARES\", \"trim_factor\": 5, \"store\": true, \"activate\": true, \"created_by\": \"probe_tip.sh\"}}" \
  "$METROLOGY" visforce.v1.MetrologyService/CalibrateProbe
