// Runs a program with an argument vector (no shell: nothing in an argument is interpreted),
// collecting its standard output and error, and killing it past a timeout. How granqd talks to
// a Slurm cluster (sbatch, squeue, scontrol, scancel). Thread-safe (posix_spawn).
#pragma once

#include <chrono>
#include <string>
#include <vector>

namespace granq::server {

struct CommandResult {
  int exit_code = -1;  // the program's exit status; 128 + N if killed by signal N; -1 not run
  std::string out;     // standard output
  std::string err;     // standard error, or why the program could not be run
  bool timed_out = false;
  bool ok() const { return exit_code == 0 && !timed_out; }
  // "sbatch exited 1: <first line of stderr>", for logs and run errors.
  std::string Describe(const std::string& program) const;
};

// argv[0] is looked up in PATH. At most 16 MiB of each output stream are kept.
CommandResult RunCommand(const std::vector<std::string>& argv, std::chrono::milliseconds timeout);

}  // namespace granq::server
