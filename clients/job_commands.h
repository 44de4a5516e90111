// `visforce job ...`: the MES's view of an assembly job on the terminal.
//
//   visforce job [--coordinator=HOST:PORT] run SPEC.json [REQUEST_ID]
//       CreateJob (spec as proto JSON, a JobSpec), StartJob, then a line per
//       event; operator prompts that need a confirmation are asked on the
//       terminal (y = confirm, anything else = decline). Exit 0 if the job
//       succeeded, 1 if it failed or was aborted, 2 on bad usage.
//   visforce job watch JOB_ID [FROM_SEQ]   the events, until the job ends
//   visforce job get JOB_ID                the job as proto JSON
//   visforce job list [STATE]              newest first, one line each
//   visforce job abort JOB_ID [REASON]     stops the robot, ends the job
//   visforce job report JOB_ID [--html FILE] [--json FILE]
//       GetJobReport into the files; the JSON on stdout if none is named
// The coordinator defaults to 127.0.0.1:50050.
#ifndef VISFORCE_CLIENTS_JOB_COMMANDS_H_
#define VISFORCE_CLIENTS_JOB_COMMANDS_H_

namespace visforce::clients {

// argv[1] == "job". Returns the exit code.
int JobCommand(int argc, char** argv);

}  // namespace visforce::clients

#endif  // VISFORCE_CLIENTS_JOB_COMMANDS_H_
