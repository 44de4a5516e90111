"""The MES client (clients/python/mes_client.py) run against the suite on
the cell twin, driven by tests/mes_client_twin_test.cc: a job from the
paper's spec, its prompts answered by the twin's operator (the Python
version of clients/twin_operator.h: the probe placed and pivoted through
CellSimService), and the job aborted by the MES once its insertion starts
(AbortJob, as on a line stop: the whole job to seated is
CoordinatorTwin.RunsTheWholeJobFromHandEyeToTheInsertion's part), the
report fetched and written to the given files.

    mes_client_twin_test.py CLIENT_DIR STUBS_DIR COORDINATOR CELLSIM SPEC \
        HTML JSON

Prints "job JOB_ID STATE" and exits 0 once the job ended and the report
was fetched; 1 with the reason otherwise. Judging the job is the C++
test's part (from the coordinator's record).
"""

import os
import re
import sys

(client_dir, stubs_dir, coordinator, cellsim, spec, html_path,
 json_path) = sys.argv[1:8]
os.environ["VISFORCE_PYTHON_STUBS"] = stubs_dir
sys.path.insert(0, client_dir)

import grpc  # noqa: E402
import mes_client  # noqa: E402
from mes_client import pb  # noqa: E402
from visforce.v1 import cellsim_pb2, cellsim_pb2_grpc  # noqa: E402

PROMPT_HOLE = re.compile(r'the (workpiece|mount) hole "([^"]+)"')
DIVOT = "mount_hole_09"
ABORT_REASON = "line stop from the MES (test)"
TREMOR_M = 0.00002


class TwinOperator:
    """Acts on the prompts as a person at the cell would, on the twin."""

    def __init__(self, address, client):
        self.twin = cellsim_pb2_grpc.CellSimServiceStub(
            grpc.insecure_channel(address))
        self.client = client
        self.probe_out = False
        self.prompts = 0
        self.aborted = False

    def on_event(self, event):
        mes_client.print_event(event)
        # The MES stops the line as the insertion starts.
        if event.step == pb.STEP_KIND_INSERT and not self.aborted:
            self.aborted = True
            self.client.abort_job(event.job_id, ABORT_REASON)
        # The measurements are over: the hand takes the probe away.
        if (self.probe_out
                and event.job_state != pb.JOB_STATE_WAITING_FOR_OPERATOR
                and event.step not in mes_client.MEASURING
                and event.step != pb.STEP_KIND_PROBE_CALIBRATION):
            self.twin.RemoveProbe(cellsim_pb2.RemoveProbeRequest(), timeout=10)
            self.probe_out = False

    def on_prompt(self, client, job, event):
        self.prompts += 1
        if event.step in mes_client.MEASURING:
            m = PROMPT_HOLE.search(event.message)
            if not m:
                raise RuntimeError("not a measurement prompt: " + event.message)
            self.twin.PlaceProbe(cellsim_pb2.PlaceProbeRequest(
                hole="%s_%s" % m.groups(), tremor_m=TREMOR_M), timeout=10)
            self.probe_out = True
            return  # metrology takes the point once the probe is still
        if event.step == pb.STEP_KIND_PROBE_CALIBRATION:
            self.twin.PlaceProbe(cellsim_pb2.PlaceProbeRequest(
                hole=DIVOT, tremor_m=TREMOR_M), timeout=10)
            self.twin.PivotProbe(cellsim_pb2.PivotProbeRequest(), timeout=10)
            self.probe_out = True
        client.confirm(job.id, event.step, True, "twin operator (Python)")


def main():
    client = mes_client.MesClient(coordinator)
    hand = TwinOperator(cellsim, client)
    job = client.run(spec, request_id="mes-twin-test",
                     on_event=hand.on_event, on_prompt=hand.on_prompt)
    if job.state not in (pb.JOB_STATE_SUCCEEDED, pb.JOB_STATE_FAILED,
                         pb.JOB_STATE_ABORTED):
        print("the watch ended with the job %s" % mes_client.state_name(
            job.state))
        return 1
    report = client.report(job.id)
    if "<svg id=\"timeline\"" not in report.html or not report.json:
        print("the report has no timeline")
        return 1
    with open(html_path, "w", encoding="utf-8") as f:
        f.write(report.html)
    with open(json_path, "w", encoding="utf-8") as f:
        f.write(report.json)
    print("job %s %s prompts %d report %s" % (
        job.id, mes_client.state_name(job.state), hand.prompts, report.path))
    return 0


if __name__ == "__main__":
    sys.exit(main())
