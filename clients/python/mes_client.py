#!/usr/bin/python3
"""A factory MES's client of visforce-coordinator (coordinator.proto).

Creates an assembly job from a JobSpec file (proto JSON, e.g.
clients/procedures/job_paper.json), starts it, watches its events printing
a line each, answers the operator prompts through a pluggable callback
(default: asked on the terminal) and fetches the job's report.

    /usr/bin/python3 clients/python/mes_client.py \
        --coordinator 127.0.0.1:50050 run clients/procedures/job_paper.json \
        --report-html job.html --report-json job.json

Needs Debian's python3-grpcio and the stubs CMake generates from protos/
into build/clients/python (found there, or where VISFORCE_PYTHON_STUBS
points). Exit codes of `run`: 0 the job succeeded, 1 it failed or was
aborted, 2 bad usage or the coordinator refused.

As a library:

    client = MesClient("127.0.0.1:50050")
    job = client.create_job(spec_dict, request_id="mes-order-4711")
    client.start_job(job.id)
    job = client.watch(job.id, on_prompt=my_operator_callback)
    report = client.report(job.id)          # JobReport: json, html, path
"""

import argparse
import json
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
_STUBS = os.environ.get(
    "VISFORCE_PYTHON_STUBS",
    os.path.join(_HERE, "..", "..", "build", "clients", "python"))
if _STUBS not in sys.path:
    sys.path.insert(0, _STUBS)

import grpc  # noqa: E402  (Debian: python3-grpcio)
from google.protobuf import json_format  # noqa: E402
from visforce.v1 import coordinator_pb2 as pb  # noqa: E402
from visforce.v1 import coordinator_pb2_grpc as pb_grpc  # noqa: E402

MEASURING = (pb.STEP_KIND_MEASURE_WORKPIECE, pb.STEP_KIND_MEASURE_MOUNT)


def step_name(kind):
    """"MEASURE_MOUNT" for STEP_KIND_MEASURE_MOUNT; "JOB" for none."""
    if kind == pb.STEP_KIND_UNSPECIFIED:
        return "JOB"
    return pb.StepKind.Name(kind)[len("STEP_KIND_"):]


def state_name(state):
    return pb.JobState.Name(state)[len("JOB_STATE_"):]


def print_event(event):
    """The default progress line of an event."""
    print("[%4d] %-17s %s" % (event.seq, step_name(event.step), event.message),
          flush=True)


def ask_on_terminal(client, job, event):
    """The default operator: a measurement prompt is shown (metrology takes
    the point once the probe is still: nothing to confirm); any other
    prompt is asked, y confirms, anything else declines."""
    if event.step in MEASURING:
        print("       (place the probe as asked; the point is taken when it "
              "is still)", flush=True)
        return
    answer = input("       confirm %s? [y/N] " % step_name(event.step))
    confirmed = answer.strip().lower().startswith("y")
    client.confirm(job.id, event.step, confirmed,
                   "confirmed on the MES terminal" if confirmed
                   else "declined on the MES terminal")


class MesClient:
    """CoordinatorService calls, each within `timeout_s` (WatchJob: none)."""

    def __init__(self, address, timeout_s=30.0, channel=None):
        self.channel = channel or grpc.insecure_channel(address)
        self.stub = pb_grpc.CoordinatorServiceStub(self.channel)
        self.timeout_s = timeout_s

    def create_job(self, spec, request_id=""):
        """`spec`: a JobSpec, a dict in its proto JSON form, or a file path."""
        if isinstance(spec, str):
            with open(spec, encoding="utf-8") as f:
                spec = json.load(f)
        if isinstance(spec, dict):
            spec = json_format.ParseDict(spec, pb.JobSpec())
        return self.stub.CreateJob(
            pb.CreateJobRequest(spec=spec, request_id=request_id),
            timeout=self.timeout_s)

    def start_job(self, job_id):
        return self.stub.StartJob(pb.StartJobRequest(job_id=job_id),
                                  timeout=self.timeout_s)

    def get_job(self, job_id):
        return self.stub.GetJob(pb.GetJobRequest(job_id=job_id),
                                timeout=self.timeout_s)

    def abort_job(self, job_id, reason=""):
        return self.stub.AbortJob(pb.AbortJobRequest(job_id=job_id,
                                                     reason=reason),
                                  timeout=self.timeout_s)

    def confirm(self, job_id, step, confirmed=True, note=""):
        return self.stub.ConfirmOperatorStep(
            pb.ConfirmOperatorStepRequest(job_id=job_id, step=step,
                                          confirmed=confirmed, note=note),
            timeout=self.timeout_s)

    def report(self, job_id, report_format=pb.REPORT_FORMAT_UNSPECIFIED):
        return self.stub.GetJobReport(
            pb.GetJobReportRequest(job_id=job_id, format=report_format),
            timeout=self.timeout_s)

    def watch(self, job_id, on_event=print_event, on_prompt=ask_on_terminal,
              from_seq=0):
        """Events from `from_seq` until the job ends; `on_event(event)` sees
        each, `on_prompt(client, job, event)` each prompt still open (a
        replayed prompt that was answered already is skipped). Returns the
        job as it ended."""
        for event in self.stub.WatchJob(
                pb.WatchJobRequest(job_id=job_id, from_seq=from_seq)):
            if on_event:
                on_event(event)
            if event.job_state != pb.JOB_STATE_WAITING_FOR_OPERATOR:
                continue
            job = self.get_job(job_id)
            prompt = event.message
            if prompt.startswith("operator: "):
                prompt = prompt[len("operator: "):]
            if (job.state == pb.JOB_STATE_WAITING_FOR_OPERATOR
                    and job.operator_prompt == prompt and on_prompt):
                on_prompt(self, job, event)
        return self.get_job(job_id)

    def run(self, spec, request_id="", on_event=print_event,
            on_prompt=ask_on_terminal):
        """CreateJob, StartJob, watch until it ends; returns the job."""
        job = self.create_job(spec, request_id)
        if on_event:
            print("created %s" % job.id, flush=True)
        self.start_job(job.id)
        return self.watch(job.id, on_event, on_prompt)


def _write(path, text):
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    print("wrote %s" % path, flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--coordinator", default="127.0.0.1:50050",
                        help="HOST:PORT of visforce-coordinator")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="create, start, watch, fetch the report")
    run.add_argument("spec", help="JobSpec as proto JSON")
    run.add_argument("--request-id", default="",
                     help="the MES's id of the order (CreateJob is "
                          "idempotent on it)")
    run.add_argument("--report-html", help="write the HTML report here")
    run.add_argument("--report-json", help="write the JSON report here")
    report = sub.add_parser("report", help="fetch a job's report")
    report.add_argument("job_id")
    report.add_argument("--html", help="write the HTML report here")
    report.add_argument("--json", help="write the JSON report here")
    args = parser.parse_args(argv)
    client = MesClient(args.coordinator)
    try:
        if args.command == "run":
            job = client.run(args.spec, args.request_id)
            print("job %s %s%s" % (job.id, state_name(job.state),
                                   ": " + job.failure if job.failure else ""),
                  flush=True)
            html, js = args.report_html, args.report_json
            job_id = job.id
        else:
            job, html, js, job_id = None, args.html, args.json, args.job_id
        got = client.report(job_id)
        if html:
            _write(html, got.html)
        if js:
            _write(js, got.json)
        if not html and not js:
            sys.stdout.write(got.json)
        if got.path:
            print("the coordinator keeps it at %s" % got.path, flush=True)
    except grpc.RpcError as e:
        print("%s: %s" % (e.code().name, e.details()), file=sys.stderr)
        return 2
    except (OSError, ValueError, json_format.ParseError) as e:
        print(str(e), file=sys.stderr)
        return 2
    if job is not None and job.state != pb.JOB_STATE_SUCCEEDED:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
