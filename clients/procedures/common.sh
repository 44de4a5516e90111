# Shared by the procedure scripts: the grpcurl to use and the cell's
# addresses (the services' default ports on this host unless set).
#   GRPCURL="grpcurl"                 real grpcurl (its release page), or
#   GRPCURL="build/bin/visforce grpcurl"   the CLI's grpcurl-compatible mode
# Every call uses server reflection only: no .proto files are needed.
GRPCURL="${GRPCURL:-grpcurl}"
# How grpcurl reaches the services: -plaintext (the loopback configs), or
# on a cell with TLS the CA and an identity allowed to do the step, e.g.
#   GRPCURL_TLS="-cacert deploy/certs/ca.crt -cert deploy/certs/coordinator.crt
#                -key deploy/certs/coordinator.key"
GRPCURL_TLS="${GRPCURL_TLS:--plaintext}"
HOST="${HOST:-127.0.0.1}"
TRACKING="${TRACKING:-$HOST:50051}"
SENSOR="${SENSOR:-$HOST:50052}"
CALIBRATION="${CALIBRATION:-$HOST:50053}"
METROLOGY="${METROLOGY:-$HOST:50054}"
PLANNING="${PLANNING:-$HOST:50055}"
MOTION="${MOTION:-$HOST:50056}"
COORDINATOR="${COORDINATOR:-$HOST:50050}"
# The cell twin; empty on a real cell (the operator does what it does).
CELLSIM="${CELLSIM-$HOST:50059}"
PROCEDURES="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

# rpc ADDRESS pkg.Service/Method [JSON]
rpc() {
  local address="$1" method="$2" data="${3:-}"
  if [ -n "$data" ]; then
    $GRPCURL $GRPCURL_TLS -d "$data" "$address" "$method"
  else
    $GRPCURL $GRPCURL_TLS "$address" "$method"
  fi
}

step() { printf '== %s\n' "$*" >&2; }

# jq functions for quaternions as grpcurl prints them (parts that are zero
# left out): the product and the inverse of unit quaternions, and the z
# axis of the frame a unit quaternion turns to.
JQ_QUATERNIONS='def q: {w: (.w // 0), x: (.x // 0), y: (.y // 0), z: (.z // 0)};
def qmul($a; $b): ($a | q) as $a | ($b | q) as $b |
  {w: ($a.w * $b.w - $a.x * $b.x - $a.y * $b.y - $a.z * $b.z),
   x: ($a.w * $b.x + $a.x * $b.w + $a.y * $b.z - $a.z * $b.y),
   y: ($a.w * $b.y - $a.x * $b.z + $a.y * $b.w + $a.z * $b.x),
   z: ($a.w * $b.z + $a.x * $b.y - $a.y * $b.x + $a.z * $b.w)};
def qinv($a): $a | q | {w, x: -.x, y: -.y, z: -.z};
def qzaxis($a): $a | q |
  {x: (2 * (.x * .z + .w * .y)), y: (2 * (.y * .z - .w * .x)), z: (1 - 2 * (.x * .x + .y * .y))};'


# probe_into HOLE [PROMPT]: the probe tip into HOLE (e.g. mount_hole_03).
# On the twin CellSim's hand puts it there (0.02 mm of tremor); on a cell
# (CELLSIM= empty) the person is asked to (PROMPT, or the usual words).
probe_into() {
  if [ -n "$CELLSIM" ]; then
    step "twin: the probe into $1"
    rpc "$CELLSIM" visforce.v1.CellSimService/PlaceProbe \
      "{\"hole\": \"$1\", \"tremor_m\": 0.00002}" >/dev/null
  else
    step "${2:-put the probe tip into $1 and hold it still}"
  fi
}

# stream_events FILTER FIELD WHY FILE: a server stream's replies (stdin)
# one line each as the jq FILTER makes them, also kept in FILE; fails with
# "WHY: <last event>" unless the last one has FIELD true (silently if there
# was none: grpcurl said why).
stream_events() {
  jq --unbuffered -c "$1" | tee "$4"
  [ -s "$4" ] || return 1
  if ! tail -n 1 "$4" | jq -e ".$2" >/dev/null; then
    echo "$3: $(tail -n 1 "$4")" >&2
    return 1
  fi
}

# Approach and Insert compensate gravity with sensor's payload model; check
# it is there before anything moves (motion would refuse later, after the
# move to the stand-off).
need_payload() {
  local err
  if ! err="$($GRPCURL $GRPCURL_TLS "$SENSOR" visforce.v1.SensorService/GetPayload 2>&1 >/dev/null)"; then
    if grep -q 'Code: NotFound' <<<"$err"; then
      echo "sensor at $SENSOR has no payload model: identify the payload first" \
        "(SensorService/IdentifyPayload, or SetPayload with a known one);" \
        "Approach and Insert need it to compensate gravity" >&2
    else
      echo "$err" >&2
    fi
    return 1
  fi
}
