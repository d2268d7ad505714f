// The Slurm executor (docs/slurm.md): each run is a batch job of a Slurm cluster, a study's runs
// launched together are one job array. granqd talks to Slurm through its commands (sbatch,
// squeue, scontrol, scancel, with argument vectors) and to the jobs through a directory both
// see (--shared-dir): a job runs `granq-sim --worker DIR --attempt K`, which writes the run's
// journal (wire/journal.h) into DIR/attempt-K/; granqd follows it into the store through the
// same StoreSink as a local run, so the store holds the same rows.
//
// States: a PENDING job is QUEUED, a RUNNING one RUNNING; a job that ends with its journal's end
// record COMPLETED (every file verified by size and SHA-256) is SUCCEEDED. A granq cancel
// signals the job (SIGUSR1: a last sample and a checkpoint, then exit; scancel after a grace
// period) and ends CANCELLED. A job that fails, times out, is preempted, runs out of memory or
// loses its node is submitted again from the run's last stored checkpoint, up to max_requeue
// times, then the run is FAILED with Slurm's state and reason; a job cancelled outside granq
// is FAILED with that reason. Every attempt is recorded in the store (ExecutorJob) before it is
// submitted, so a restarted granqd reattaches to its jobs and submits nothing twice.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "granq/v1/journal.pb.h"
#include "service/command.h"
#include "service/run_executor.h"

namespace granq::wire {
class JournalReader;
}

namespace granq::server {

struct SlurmOptions {
  // A directory at the same path on granqd's host and on every compute node (required).
  std::filesystem::path shared_dir;
  std::string partition;           // sbatch --partition, empty = the cluster's default
  std::string account;             // sbatch --account, empty = the user's default
  std::vector<std::string> extra;  // more sbatch arguments, each one word
  int max_requeue = 3;             // resubmissions of a failed job before the run FAILs
  // granq-sim as the compute nodes see it (default: the one beside granqd).
  std::filesystem::path worker;
  std::chrono::milliseconds journal_interval{250};  // how often journals are read
  std::chrono::milliseconds state_interval{1000};   // how often squeue is asked
  std::chrono::seconds cancel_grace{30};  // SIGUSR1 to scancel, for a job that does not end
  std::chrono::seconds command_timeout{60};
  // The Slurm commands (looked up in PATH).
  std::string sbatch = "sbatch", squeue = "squeue", scontrol = "scontrol", scancel = "scancel";
};

// What squeue or scontrol says of a job.
struct SlurmJobState {
  std::string state;      // PENDING, RUNNING, COMPLETED, TIMEOUT, ...
  std::string reason;     // Slurm's reason (None, Priority, NonZeroExitCode, ...)
  std::string exit_code;  // "0:9" (scontrol only)
};

// Parsers of Slurm's output, exposed for tests.
// `squeue -h -r -o %i|%T|%r` lines by job id ("12", "12_3").
std::map<std::string, SlurmJobState> ParseSqueue(const std::string& out);
// `scontrol show job ID`: JobState, Reason and ExitCode; nullopt if absent.
std::optional<SlurmJobState> ParseScontrolJob(const std::string& out);
// Whether a Slurm state is final (COMPLETED, FAILED, CANCELLED, TIMEOUT, NODE_FAIL, ...).
bool SlurmStateEnded(const std::string& state);
// The job id `sbatch --parsable` printed ("12" of "12;cluster"), or "" if none.
std::string ParseSbatchJobId(const std::string& out);
// A word quoted for sh: 'it'\''s'.
std::string ShellQuoted(const std::string& word);

class SlurmExecutor final : public RunExecutor {
 public:
  explicit SlurmExecutor(SlurmOptions options);
  ~SlurmExecutor() override;

  const char* name() const override { return "slurm"; }
  int max_cores() const override { return 0; }  // the cluster's nodes decide
  int core_budget() const override { return 0; }
  std::vector<std::string> Attach(RunHost& host) override;
  void Launch(const std::vector<std::shared_ptr<ActiveRun>>& runs) override;
  void Cancel(ActiveRun& active) override;
  void Shutdown() override;

  // Checks that the Slurm commands answer and the shared directory is writable; throws
  // std::runtime_error with a message for the operator.
  void CheckCluster() const;

 private:
  struct Tracked;
  void Loop();
  // One round of the loop: new runs, submissions, cancels, journals, states, ends.
  void Round(const std::vector<Tracked*>& fresh,
             std::chrono::steady_clock::time_point& next_states);
  // Stages the runs' inputs and submits their next attempts (one array for runs of one study
  // with equal resources).
  void Submit(const std::vector<Tracked*>& runs);
  // Finds the job of an attempt recorded without a job id (granqd stopped between its record
  // and sbatch's answer, or sbatch timed out); false if Slurm has none, nullopt if squeue
  // cannot tell now.
  std::optional<bool> FindRecordedJob(Tracked& t);
  // Jobs of granqd's user with a job name, by id; nullopt if squeue fails.
  std::optional<std::map<std::string, SlurmJobState>> JobsNamed(const std::string& slurm_name);
  // Every job of granqd's user that slurmctld knows; nullopt if squeue fails.
  std::optional<std::map<std::string, SlurmJobState>> QueryStates();
  void StartFollowing(Tracked& t);
  // Takes what the job's journal holds now; `final`: the job has ended, a bad frame is damage.
  void Follow(Tracked& t, bool final = false);
  // The job has ended: the run succeeds, is cancelled, fails, or is submitted again.
  void Conclude(Tracked& t, const SlurmJobState& job);
  // Says whether a resumed attempt's recomputed samples equal the stored ones.
  void ReportRecomputed(Tracked& t);
  void SignalCancel(Tracked& t);
  void RecordJob(Tracked& t);
  // Gives the run back to the manager; the Tracked is erased by EraseReleased.
  void Release(Tracked& t, RunRelease how);
  void EraseReleased();
  CommandResult Slurm(const std::vector<std::string>& argv) const;
  std::filesystem::path RunShared(const std::string& run_id) const;
  std::filesystem::path AttemptDir(const Tracked& t) const;

  const SlurmOptions options_;
  RunHost* host_ = nullptr;
  std::string user_;  // whose jobs squeue lists: granqd's uid
  std::mutex mutex_;
  std::condition_variable changed_;
  std::map<std::string, std::unique_ptr<Tracked>> tracked_;  // by run id; erased by Loop only
  std::vector<std::string> launched_;  // run ids waiting for Submit (Loop's next round)
  bool stopping_ = false;
  std::atomic<bool> stop_commands_{false};  // Shutdown: no more Slurm commands
  std::thread loop_;
  int arrays_ = 0;  // array jobs submitted by this granqd (their names)
};

}  // namespace granq::server
