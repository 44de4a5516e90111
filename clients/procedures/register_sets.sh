#!/usr/bin/env bash
# Registration of two measured hole sets (the paper's Table 1, world frame):
# the rigid motion between them and the matching error per hole couple.
set -euo pipefail
source "$(dirname "$0")/common.sh"
step "RegisterPointSets at $PLANNING"
$GRPCURL $GRPCURL_TLS -d @ "$PLANNING" visforce.v1.PlanningService/RegisterPointSets \
  < "$PROCEDURES/paper_table1_register.json"
