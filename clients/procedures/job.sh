#!/usr/bin/env bash
# The whole procedure as one coordinator job: create it from a JobSpec,
# start it, and watch it from its first event, a line per event. When a
# step waits for the operator the prompt is printed: the probe's
# measurements need no answer (metrology takes each point when the probe
# is held still), any other prompt is asked on the terminal and answered
# with ConfirmOperatorStep. OPERATOR=twin: the twin's hand instead, the
# CellSim calls probe_tip.sh and measure_set.sh make, every other prompt
# confirmed. Ends with the job (GetJob) and its report written to
# JOB_ID.html (GetJobReport); exit 0 only if the job succeeded.
#   job.sh SPEC.json [REQUEST_ID]
# e.g. OPERATOR=twin job.sh clients/procedures/job_paper.json mes-2026-0042
# REQUEST_ID: the MES's id for the job (the same id again returns the job
# created the first time); REPORT_DIR: where the report goes (.).
set -euo pipefail
source "$(dirname "$0")/common.sh"
SPEC="${1:?usage: job.sh SPEC.json [REQUEST_ID]}"
REQUEST_ID="${2:-}"
OPERATOR="${OPERATOR:-person}"
DIVOT="${DIVOT:-mount_hole_09}"
COORD=visforce.v1.CoordinatorService

step "CreateJob and StartJob at $COORDINATOR"
job="$(rpc "$COORDINATOR" $COORD/CreateJob \
  "$(jq -c --arg id "$REQUEST_ID" '{spec: ., request_id: $id}' "$SPEC")")"
id="$(jq -r '.id' <<<"$job")"
rpc "$COORDINATOR" $COORD/StartJob "{\"job_id\": \"$id\"}" >/dev/null

# The operator's part of one prompt.
operate() {
  local step="$1" prompt="$2" answer=y
  case "$step" in
    STEP_KIND_MEASURE_WORKPIECE | STEP_KIND_MEASURE_MOUNT)
      if [ "$OPERATOR" = twin ]; then
        probe_into "$(sed -n 's/.*the \(workpiece\|mount\) hole "\([^"]*\)".*/\1_\2/p' <<<"$prompt")"
      fi
      return ;;
    STEP_KIND_PROBE_CALIBRATION)
      if [ "$OPERATOR" = twin ]; then
        probe_into "$DIVOT"
        rpc "$CELLSIM" visforce.v1.CellSimService/PivotProbe >/dev/null
      fi ;;
  esac
  if [ "$OPERATOR" != twin ]; then
    if ! { true </dev/tty; } 2>/dev/null; then
      echo "no terminal to answer the prompt on (on the twin: OPERATOR=twin)" >&2
      return 1
    fi
    read -r -p "done? [y/n] " answer </dev/tty
  fi
  rpc "$COORDINATOR" $COORD/ConfirmOperatorStep \
    "$(jq -c -n --arg id "$id" --arg step "$step" --argjson ok "$([ "$answer" = y ] && echo true || echo false)" \
      --arg note "job.sh ($OPERATOR)" '{job_id: $id, step: $step, confirmed: $ok, note: $note}')" >/dev/null
}

step "WatchJob $id from its first event"
$GRPCURL $GRPCURL_TLS -max-time 3600 -d "{\"job_id\": \"$id\", \"from_seq\": 0}" \
    "$COORDINATOR" $COORD/WatchJob |
  jq --unbuffered -r '[.seq, (.step // "-"), (.jobState // "-"), (.message // "")] | @tsv' |
  while IFS=$'\t' read -r seq step state message; do
    printf '%4s %-28s %-26s %s\n' "$seq" "${step#STEP_KIND_}" "${state#JOB_STATE_}" "$message"
    [ "$state" = JOB_STATE_WAITING_FOR_OPERATOR ] || continue
    # Act only on the prompt the job still shows (not on one replayed).
    now="$(rpc "$COORDINATOR" $COORD/GetJob "{\"job_id\": \"$id\"}")"
    prompt="$(jq -r 'select(.state == "JOB_STATE_WAITING_FOR_OPERATOR") | .operatorPrompt' <<<"$now")"
    [ -n "$prompt" ] && [ "operator: $prompt" = "$message" ] || continue
    operate "$step" "$prompt"
  done

job="$(rpc "$COORDINATOR" $COORD/GetJob "{\"job_id\": \"$id\"}")"
printf '%s\n' "$job"
report="${REPORT_DIR:-.}/$id.html"
rpc "$COORDINATOR" $COORD/GetJobReport "{\"job_id\": \"$id\", \"format\": \"REPORT_FORMAT_HTML\"}" |
  jq -r '.html' >"$report"
step "report: $report"
jq -e '.state == "JOB_STATE_SUCCEEDED"' <<<"$job" >/dev/null
