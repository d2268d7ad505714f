#include "service/slurm_executor.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cinttypes>
#include <cstdio>
#include <deque>
#include <sstream>

#include "granq/error.h"
#include "granq/formats/files.h"
#include "service/log.h"
#include "spec/convert.h"
#include "wire/journal.h"
#include "wire/records.h"
#include "wire/spec_json.h"

namespace granq::server {

namespace fs = std::filesystem;
using granq::v1::Run;

namespace {

int64_t UnixNanosNow() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string Trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

// Slurm's --time in whole minutes, at least 1.
std::string TimeLimitMinutes(const granq::v1::RunSpec& spec) {
  const int64_t seconds = spec.resources().time_limit().seconds();
  if (seconds <= 0) return "";
  return std::to_string(std::max<int64_t>(1, (seconds + 59) / 60));
}

// The array task index of a recorded job name "NAME#K", or -1.
int TaskOfName(const std::string& job_name, std::string* slurm_name) {
  const auto hash = job_name.find('#');
  *slurm_name = job_name.substr(0, hash);
  if (hash == std::string::npos) return -1;
  return std::atoi(job_name.c_str() + hash + 1);
}

}  // namespace

// ---- Parsers ----

std::map<std::string, SlurmJobState> ParseSqueue(const std::string& out) {
  std::map<std::string, SlurmJobState> jobs;
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line)) {
    line = Trim(line);
    if (line.empty()) continue;
    const auto a = line.find('|');
    if (a == std::string::npos) continue;
    const auto b = line.find('|', a + 1);
    SlurmJobState state;
    state.state = line.substr(a + 1, b == std::string::npos ? std::string::npos : b - a - 1);
    if (b != std::string::npos) state.reason = line.substr(b + 1);
    jobs[line.substr(0, a)] = state;
  }
  return jobs;
}

std::optional<SlurmJobState> ParseScontrolJob(const std::string& out) {
  SlurmJobState job;
  std::istringstream words(out);
  std::string word;
  while (words >> word) {
    const auto eq = word.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = word.substr(0, eq), value = word.substr(eq + 1);
    if (key == "JobState") job.state = value;
    if (key == "Reason") job.reason = value;
    if (key == "ExitCode") job.exit_code = value;
  }
  if (job.state.empty()) return std::nullopt;
  return job;
}

bool SlurmStateEnded(const std::string& state) {
  static const std::set<std::string> kEnded = {
      "COMPLETED", "FAILED",   "CANCELLED",     "TIMEOUT", "NODE_FAIL",   "PREEMPTED",
      "BOOT_FAIL", "DEADLINE", "OUT_OF_MEMORY", "REVOKED", "SPECIAL_EXIT"};
  return kEnded.count(state) > 0;
}

std::string ParseSbatchJobId(const std::string& out) {
  const std::string line = Trim(out.substr(0, out.find('\n')));
  size_t n = 0;
  while (n < line.size() && std::isdigit(static_cast<unsigned char>(line[n]))) ++n;
  return n > 0 && (n == line.size() || line[n] == ';') ? line.substr(0, n) : "";
}

std::string ShellQuoted(const std::string& word) {
  std::string quoted = "'";
  for (char c : word) {
    if (c == '\'') {
      quoted += "'\\''";
    } else {
      quoted += c;
    }
  }
  return quoted + "'";
}

// ---- One run handed to Slurm ----

struct SlurmExecutor::Tracked {
  std::shared_ptr<ActiveRun> active;
  bool released = false;    // given back to the manager; erased at the end of the round
  Run run;                  // without its spec; the sink keeps its progress fields
  granq::v1::RunSpec spec;  // basic (no inline arrays): resources, study, output periods
  std::unique_ptr<granq::SimulationConfig> config;  // what the sink's progress needs
  ExecutorJob job;                                  // the current attempt
  bool needs_submit = false;
  bool needs_lookup = false;  // an attempt recorded without its job id, to be found by name
  int submit_failures = 0;
  std::chrono::steady_clock::time_point next_submit{}, submitted_at{};
  bool seen = false;  // squeue has listed the job
  std::string state;  // its last Slurm state
  bool cancel_signalled = false, cancel_killed = false;
  std::chrono::steady_clock::time_point cancel_at{};
  // Following the attempt's journal.
  std::unique_ptr<granq::wire::JournalReader> reader;
  std::unique_ptr<StoreSink> sink;
  RetryPolicy policy;
  bool running_recorded = false;
  std::optional<granq::v1::JournalEnd> end;
  std::deque<granq::v1::JournalRecord> pending;  // read, not yet taken
  int corrupt_polls = 0;                         // polls in a row that met a bad frame
  std::string damaged;  // why the attempt's outputs cannot be taken (then it is a failure)
  int64_t stored_rdf_step = -1, stored_checkpoint_step = -1;
  std::set<int64_t> stored_snapshot_steps;
  // A resumed attempt recomputes the samples from its checkpoint to where the store ends; they
  // are compared with the stored ones (bit identity across nodes; see docs/slurm.md).
  int64_t stored_samples = 0;
  int64_t recomputed = 0, recomputed_differ = 0;
  std::string cpu, previous_cpu;  // of this attempt's node and of the previous attempt's
};

SlurmExecutor::SlurmExecutor(SlurmOptions options) : options_(std::move(options)) {
  user_ = std::to_string(::geteuid());  // squeue -u takes ids too, and an id always exists
}

SlurmExecutor::~SlurmExecutor() { Shutdown(); }

CommandResult SlurmExecutor::Slurm(const std::vector<std::string>& argv) const {
  if (stop_commands_) {  // shutting down: what is left is done by the next granqd
    CommandResult skipped;
    skipped.err = "granqd is shutting down";
    return skipped;
  }
  return RunCommand(argv, options_.command_timeout);
}

fs::path SlurmExecutor::RunShared(const std::string& run_id) const {
  return options_.shared_dir / "runs" / run_id;
}

fs::path SlurmExecutor::AttemptDir(const Tracked& t) const {
  return RunShared(t.run.id()) / ("attempt-" + std::to_string(t.job.attempt));
}

void SlurmExecutor::CheckCluster() const {
  const auto ping = Slurm({options_.squeue, "-h", "-o", "%i", "-u", user_});
  if (!ping.ok()) {
    throw std::runtime_error("cannot reach the Slurm cluster: " + ping.Describe("squeue") +
                             " (is SLURM_CONF set, munge running, slurmctld up?)");
  }
  std::error_code error;
  fs::create_directories(options_.shared_dir / "runs", error);
  const fs::path probe = options_.shared_dir / ".granqd-probe";
  try {
    granq::WriteFileAtomically(probe, "granqd\n");
    fs::remove(probe, error);
  } catch (const std::exception& e) {
    throw std::runtime_error("--shared-dir " + options_.shared_dir.string() +
                             " is not writable: " + e.what());
  }
  if (!fs::exists(options_.worker)) {
    throw std::runtime_error("the worker " + options_.worker.string() +
                             " does not exist (--slurm-worker: granq-sim as the compute nodes "
                             "see it)");
  }
}

std::vector<std::string> SlurmExecutor::Attach(RunHost& host) {
  host_ = &host;
  std::set<std::string> ids;
  for (const auto& job : host.store().OpenExecutorJobs(name())) ids.insert(job.run_id);
  std::lock_guard lock(mutex_);
  stopping_ = false;
  stop_commands_ = false;
  if (!loop_.joinable()) loop_ = std::thread([this] { Loop(); });
  return {ids.begin(), ids.end()};
}

void SlurmExecutor::Launch(const std::vector<std::shared_ptr<ActiveRun>>& runs) {
  {
    std::lock_guard lock(mutex_);
    if (!loop_.joinable()) {
      stopping_ = false;
      stop_commands_ = false;
      loop_ = std::thread([this] { Loop(); });
    }
    for (const auto& active : runs) {
      auto t = std::make_unique<Tracked>();
      t->active = active;
      launched_.push_back(active->id);
      tracked_[active->id] = std::move(t);
    }
  }
  changed_.notify_all();
}

void SlurmExecutor::Cancel(ActiveRun& active) {
  active.control.cancel = true;  // the loop signals the job at its next round
  changed_.notify_all();
}

void SlurmExecutor::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    if (!loop_.joinable()) return;
    stopping_ = true;
    stop_commands_ = true;
    // A loop waiting out a storage failure gives up (WritesAbandoned): what the store holds is
    // consistent, and the next granqd goes on from it.
    for (auto& [id, t] : tracked_) t->active->abandon_writes = true;
  }
  changed_.notify_all();
  loop_.join();
  // The jobs go on; the next granqd reattaches to them. What was read is stored first.
  std::map<std::string, std::unique_ptr<Tracked>> tracked;
  {
    std::lock_guard lock(mutex_);
    tracked.swap(tracked_);
    launched_.clear();
  }
  for (auto& [id, t] : tracked) {
    if (t->released) continue;
    if (t->sink) {
      try {
        t->sink->Flush();
      } catch (const std::exception& e) {
        Log(LogLevel::kWarning, "run %s: outputs not all stored before the shutdown: %s",
            id.c_str(), e.what());
      }
      t->sink.reset();
    }
    host_->hub().Close(id);
    host_->Released(t->active, RunRelease::kDetached);
  }
}

void SlurmExecutor::Release(Tracked& t, RunRelease how) {
  if (t.released) return;
  t.released = true;  // erased at the end of the round: the round may still hold a pointer
  host_->Released(t.active, how);
}

void SlurmExecutor::EraseReleased() {
  std::lock_guard lock(mutex_);
  for (auto it = tracked_.begin(); it != tracked_.end();) {
    it = it->second->released ? tracked_.erase(it) : std::next(it);
  }
}

void SlurmExecutor::RecordJob(Tracked& t) {
  t.job.cancel_requested = t.job.cancel_requested || t.active->control.cancel.load();
  RunWithRetry([&] { host_->store().PutExecutorJob(t.job); }, t.policy);
}

// ---- The loop ----

void SlurmExecutor::Loop() {
  auto next_states = std::chrono::steady_clock::now();
  while (true) {
    std::vector<Tracked*> fresh, all;
    {
      std::unique_lock lock(mutex_);
      changed_.wait_for(lock, options_.journal_interval,
                        [this] { return stopping_ || !launched_.empty(); });
      if (stopping_) return;
      for (const auto& id : launched_) {
        if (auto it = tracked_.find(id); it != tracked_.end()) fresh.push_back(it->second.get());
      }
      launched_.clear();
      for (auto& [id, t] : tracked_) all.push_back(t.get());
    }
    try {
      Round(fresh, next_states);
    } catch (const WritesAbandoned&) {
      EraseReleased();
      return;  // shutting down while the store cannot write: the next granqd goes on
    } catch (const std::exception& e) {
      // A bug, or a failure no step above expects: the runs stay tracked, the next round
      // tries again.
      Log(LogLevel::kError, "Slurm executor: %s", e.what());
    }
    EraseReleased();
  }
}

void SlurmExecutor::Round(const std::vector<Tracked*>& fresh,
                          std::chrono::steady_clock::time_point& next_states) {
  {
    std::vector<Tracked*> all;
    // Newly launched runs: their store rows, and their attempt (recorded, or a new one).
    std::vector<Tracked*> to_submit;
    for (Tracked* t : fresh) {
      try {
        auto run = host_->store().GetRun(t->active->id, RunView::kBasic);
        if (!run) {
          Release(*t, RunRelease::kEnded);
          continue;
        }
        t->spec = run->spec();
        run->clear_spec();
        t->run = std::move(*run);
        t->config =
            std::make_unique<granq::SimulationConfig>(granq::spec::ToSimulationConfig(t->spec));
        t->policy = host_->PolicyFor(*t->active);
        const auto attempts = host_->store().ExecutorJobsOf(t->run.id());
        if (!attempts.empty() && attempts.back().ended_ns == 0) {
          t->job = attempts.back();  // reattach
          // A cancel granq asked for before the restart is sent again.
          if (t->job.cancel_requested) t->active->control.cancel = true;
          t->needs_lookup = t->job.job_id.empty();
          if (!t->needs_lookup) {
            Log(LogLevel::kInfo, "run %s: reattached to Slurm job %s (attempt %d)",
                t->run.id().c_str(), t->job.job_id.c_str(), t->job.attempt);
            t->submitted_at = std::chrono::steady_clock::now();
          }
        } else {
          t->job = ExecutorJob{};
          t->job.run_id = t->run.id();
          t->job.attempt = attempts.empty() ? 0 : attempts.back().attempt + 1;
          t->job.executor = name();
          t->needs_submit = true;
        }
      } catch (const std::exception& e) {
        Log(LogLevel::kError, "run %s: cannot hand it to Slurm: %s", t->active->id.c_str(),
            e.what());
        t->needs_submit = false;
        Release(*t, RunRelease::kRequeued);
        continue;
      }
    }
    {
      std::lock_guard lock(mutex_);
      all.clear();
      for (auto& [id, t] : tracked_) all.push_back(t.get());
    }
    // Attempts recorded without a job id (granqd stopped between the record and sbatch's
    // answer): found by their job name, or submitted if Slurm has none.
    for (Tracked* t : all) {
      if (t->released || !t->config || !t->needs_lookup) continue;
      const auto found = FindRecordedJob(*t);
      if (!found) continue;  // squeue failed: again at the next round
      t->needs_lookup = false;
      if (*found) {
        Log(LogLevel::kInfo, "run %s: found its Slurm job %s (attempt %d) by name",
            t->run.id().c_str(), t->job.job_id.c_str(), t->job.attempt);
        t->submitted_at = std::chrono::steady_clock::now();
      } else {
        t->needs_submit = true;
      }
    }
    const auto now = std::chrono::steady_clock::now();
    for (Tracked* t : all) {
      if (t->released || !t->config || !t->needs_submit) continue;
      if (t->active->control.cancel) {
        // Cancelled before its job was submitted: nothing to tell Slurm.
        if (!t->job.job_name.empty()) {  // an attempt recorded by an earlier try
          t->job.ended_ns = UnixNanosNow();
          t->job.scheduler_state = "NOT_SUBMITTED";
          t->job.cancel_requested = true;
          RecordJob(*t);
        }
        host_->hub().Close(t->run.id());
        host_->Finish(t->run, granq::v1::CANCELLED, "", t->policy);
        Release(*t, RunRelease::kEnded);
        continue;
      }
      if (now >= t->next_submit) to_submit.push_back(t);
    }
    if (!to_submit.empty()) Submit(to_submit);
    // Cancels.
    for (Tracked* t : all) {
      if (!t->released && t->config && t->active->control.cancel && !t->needs_submit) {
        SignalCancel(*t);
      }
    }
    // Journals, then states, then the ends.
    for (Tracked* t : all) {
      if (!t->released && t->config && t->running_recorded) Follow(*t);
    }
    std::map<std::string, SlurmJobState> states;
    // A job whose journal has ended is asked about at every round: its end shows in Slurm tens
    // of milliseconds after its last write.
    const bool ending = std::any_of(all.begin(), all.end(), [](const Tracked* t) {
      return !t->released && (t->end.has_value() || !t->damaged.empty());
    });
    const bool submitted = std::any_of(all.begin(), all.end(), [](const Tracked* t) {
      return !t->released && t->config && !t->needs_submit && !t->job.job_id.empty();
    });
    bool ask = submitted && (ending || std::chrono::steady_clock::now() >= next_states);
    if (ask) {
      auto listed = QueryStates();
      next_states = std::chrono::steady_clock::now() + options_.state_interval;
      // squeue failing (the controller restarting, say) tells nothing: no job is judged on it.
      ask = listed.has_value();
      if (listed) states = std::move(*listed);
    }
    std::vector<std::pair<Tracked*, SlurmJobState>> ended;
    for (Tracked* t : all) {
      if (t->released || !t->config || t->needs_submit || t->job.job_id.empty()) continue;
      if (ask) {
        auto it = states.find(t->job.job_id);
        SlurmJobState job;
        if (it != states.end()) {
          job = it->second;
          t->seen = true;
        } else if (t->seen || now - t->submitted_at > std::chrono::seconds(30)) {
          // Not listed: ended longer than MinJobAge ago, or a pending array task cancelled
          // (which leaves no trace). scontrol may still know it.
          const auto shown = Slurm({options_.scontrol, "show", "job", t->job.job_id});
          if (auto parsed = shown.ok() ? ParseScontrolJob(shown.out) : std::nullopt) {
            job = *parsed;
          } else if (shown.err.find("Invalid job id") != std::string::npos ||
                     t->job.job_id == "unknown") {
            job.state = "GONE";
            job.reason = "the job is no longer known to Slurm";
          }  // else scontrol failed for another reason: asked again at the next round
        }
        if (!job.state.empty() && job.state != t->state) {
          t->state = job.state;
          t->job.scheduler_state = job.state;
          t->job.reason = job.reason;
          try {
            RecordJob(*t);
          } catch (const WritesAbandoned&) {
          }
        }
        if (SlurmStateEnded(job.state) || job.state == "GONE") ended.emplace_back(t, job);
      }
      if (!t->running_recorded &&
          (t->state == "RUNNING" || t->state == "COMPLETING" || SlurmStateEnded(t->state) ||
           fs::exists(AttemptDir(*t) / granq::wire::kJournalFileName))) {
        StartFollowing(*t);
        Follow(*t);
      }
    }
    for (auto& [t, job] : ended) {
      if (!t->released) Conclude(*t, job);
    }
  }
}

std::optional<std::map<std::string, SlurmJobState>> SlurmExecutor::QueryStates() {
  const auto listed =
      Slurm({options_.squeue, "-h", "-r", "--states=all", "-u", user_, "-o", "%i|%T|%r"});
  if (!listed.ok()) {
    Log(LogLevel::kWarning, "cannot read job states: %s", listed.Describe("squeue").c_str());
    return std::nullopt;
  }
  return ParseSqueue(listed.out);
}

std::optional<std::map<std::string, SlurmJobState>> SlurmExecutor::JobsNamed(
    const std::string& slurm_name) {
  const auto listed = Slurm({options_.squeue, "-h", "-r", "--states=all", "-u", user_,
                             "--name=" + slurm_name, "-o", "%i|%T|%r"});
  if (!listed.ok()) return std::nullopt;
  return ParseSqueue(listed.out);
}

std::optional<bool> SlurmExecutor::FindRecordedJob(Tracked& t) {
  std::string slurm_name;
  const int task = TaskOfName(t.job.job_name, &slurm_name);
  const auto jobs = JobsNamed(slurm_name);
  if (!jobs) return std::nullopt;  // squeue failed: ask again later, never guess
  for (const auto& [id, state] : *jobs) {
    const auto underscore = id.find('_');
    const bool matches = task < 0 ? underscore == std::string::npos
                                  : underscore != std::string::npos &&
                                        std::atoi(id.c_str() + underscore + 1) == task;
    if (!matches) continue;
    t.job.job_id = id;
    t.job.submitted_ns = UnixNanosNow();
    RecordJob(t);
    return true;
  }
  if (fs::exists(AttemptDir(t) / granq::wire::kJournalFileName)) {
    // It ran, and Slurm has forgotten it (MinJobAge): its journal tells how it ended.
    t.job.job_id = "unknown";
    return true;
  }
  return false;
}

void SlurmExecutor::Submit(const std::vector<Tracked*>& runs) {
  // Stage each run's inputs: spec.json (in full, with its inline arrays), initial.xyz (an
  // initial state taken from another run) and resume.bin (the latest checkpoint the store
  // holds, which the new attempt continues from).
  std::vector<Tracked*> staged;
  for (Tracked* t : runs) {
    try {
      const fs::path dir = RunShared(t->run.id());
      fs::create_directories(dir);
      std::error_code ignored;
      fs::remove_all(AttemptDir(*t), ignored);  // a staged attempt that never ran
      const auto spec = host_->store().GetRunSpec(t->run.id());
      if (!spec) throw StoreError("the spec of run " + t->run.id() + " is missing");
      granq::WriteFileAtomically(dir / "spec.json", granq::wire::RunSpecToJson(*spec) + "\n");
      if (const auto initial = host_->store().LatestArtifact(t->run.id(), "initial")) {
        fs::copy_file(host_->data_dir() / initial->path, dir / "initial.xyz",
                      fs::copy_options::overwrite_existing);
      }
      if (const auto checkpoint = host_->store().LatestArtifact(t->run.id(), "checkpoint")) {
        const std::string bytes = granq::ReadFile(host_->data_dir() / checkpoint->path);
        if (Sha256Hex(bytes) != checkpoint->sha256) {
          throw std::runtime_error("its checkpoint at step " + std::to_string(checkpoint->step) +
                                   " is damaged (SHA-256 mismatch)");
        }
        granq::WriteFileAtomically(dir / "resume.bin", bytes);
      } else {
        fs::remove(dir / "resume.bin", ignored);
      }
      staged.push_back(t);
    } catch (const std::exception& e) {
      if (auto reason = host_->StorageFailure(e)) {
        Log(LogLevel::kWarning, "run %s waits to be staged: %s", t->run.id().c_str(),
            reason->c_str());
        t->next_submit = std::chrono::steady_clock::now() + std::chrono::seconds(5);
        continue;
      }
      host_->hub().Close(t->run.id());
      host_->Finish(t->run, granq::v1::FAILED,
                    std::string("cannot stage the run for Slurm: ") + e.what(), t->policy);
      Release(*t, RunRelease::kEnded);
    }
  }
  // Groups: runs of one study with the same resources become one array.
  std::map<std::string, std::vector<Tracked*>> groups;
  int singles = 0;
  for (Tracked* t : staged) {
    const auto& r = t->spec.resources();
    std::string key = t->run.study_id().empty() || t->job.attempt > 0
                          ? "single-" + std::to_string(singles++)
                          : "study-" + t->run.study_id();
    key += "|" + std::to_string(r.cores()) + "|" + std::to_string(r.memory_mb()) + "|" +
           std::to_string(r.time_limit().seconds());
    groups[key].push_back(t);
  }
  for (auto& [key, group] : groups) {
    const bool array = group.size() > 1;
    const Tracked& first = *group.front();
    std::string slurm_name;
    fs::path script;
    std::string body = "#!/bin/sh\n";
    const auto exec_line = [this](const Tracked& t) {
      return "exec " + ShellQuoted(options_.worker.string()) + " --worker " +
             ShellQuoted(RunShared(t.run.id()).string()) + " --attempt " +
             std::to_string(t.job.attempt) + " --threads " +
             std::to_string(std::max(1, t.spec.resources().cores())) + "\n";
    };
    fs::path output;
    if (array) {
      slurm_name = "granq-" + first.run.study_id() + "-" + std::to_string(UnixNanosNow() / 1000);
      const fs::path dir = options_.shared_dir / "arrays" / slurm_name;
      script = dir / "job.sh";
      output = dir / "task-%a.out";
      body += "# granq study " + first.run.study_id() + ": one run per array task\n";
      body += "case \"$SLURM_ARRAY_TASK_ID\" in\n";
      for (size_t k = 0; k < group.size(); ++k) {
        body += std::to_string(k) + ") " + exec_line(*group[k]);
        body += "  ;;\n";
      }
      body += "esac\necho \"granq: no run for array task $SLURM_ARRAY_TASK_ID\" >&2\nexit 2\n";
    } else {
      slurm_name = "granq-" + first.run.id() + "-" + std::to_string(first.job.attempt);
      script = RunShared(first.run.id()) / ("attempt-" + std::to_string(first.job.attempt) + ".sh");
      output =
          RunShared(first.run.id()) / ("attempt-" + std::to_string(first.job.attempt) + ".out");
      body += "# granq run " + first.run.id() + ", attempt " + std::to_string(first.job.attempt) +
              "\n" + exec_line(first);
    }
    try {
      if (array) fs::create_directories(script.parent_path());
      granq::WriteFileAtomically(script, body);
      fs::permissions(script,
                      fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read);
    } catch (const std::exception& e) {
      Log(LogLevel::kWarning, "cannot write the job script %s: %s; trying again in 10 s",
          script.c_str(), e.what());
      for (Tracked* t : group)
        t->next_submit = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      continue;
    }
    // Recorded before sbatch: a granqd killed in between finds the job by its name.
    for (size_t k = 0; k < group.size(); ++k) {
      Tracked& t = *group[k];
      t.job.job_name = array ? slurm_name + "#" + std::to_string(k) : slurm_name;
      t.job.job_id.clear();
      t.job.ended_ns = 0;
      t.job.scheduler_state = "SUBMITTING";
      RecordJob(t);
    }
    const auto& r = first.spec.resources();
    std::vector<std::string> argv = {
        options_.sbatch, "--parsable", "--job-name=" + slurm_name, "--output=" + output.string(),
        "--cpus-per-task=" + std::to_string(std::max(1, r.cores())), "--export=NONE",
        // granqd resubmits itself, from the checkpoint it holds
        "--no-requeue"};
    if (r.memory_mb() > 0) argv.push_back("--mem=" + std::to_string(r.memory_mb()));
    if (const auto minutes = TimeLimitMinutes(first.spec); !minutes.empty()) {
      argv.push_back("--time=" + minutes);
    }
    if (!options_.partition.empty()) argv.push_back("--partition=" + options_.partition);
    if (!options_.account.empty()) argv.push_back("--account=" + options_.account);
    if (array) argv.push_back("--array=0-" + std::to_string(group.size() - 1));
    argv.insert(argv.end(), options_.extra.begin(), options_.extra.end());
    argv.push_back(script.string());
    const auto submitted = Slurm(argv);
    std::string job_id = submitted.ok() ? ParseSbatchJobId(submitted.out) : "";
    const auto now = std::chrono::steady_clock::now();
    if (job_id.empty() && (submitted.timed_out || submitted.ok())) {
      // sbatch may have reached the controller before it was killed (or printed nothing we
      // read): a job of this name is that submission, never to be made twice.
      const auto jobs = JobsNamed(slurm_name);
      if (!jobs) {
        for (Tracked* t : group) t->needs_submit = false, t->needs_lookup = true;
        continue;  // cannot tell now: looked up by name at the next round
      }
      if (!jobs->empty()) job_id = jobs->begin()->first.substr(0, jobs->begin()->first.find('_'));
    }
    if (job_id.empty()) {
      const std::string why = submitted.ok() ? "sbatch printed no job id: " + submitted.out
                                             : submitted.Describe("sbatch");
      for (Tracked* t : group) {
        // Nothing was submitted: the same attempt is tried again a few times (the controller
        // may be restarting) before the run fails with sbatch's message. Failed submissions
        // do not count against --max-requeue.
        if (++t->submit_failures >= 5) {
          t->job.ended_ns = UnixNanosNow();
          t->job.scheduler_state = "NOT_SUBMITTED";
          t->job.reason = why;
          RecordJob(*t);
          host_->Finish(t->run, granq::v1::FAILED, "cannot submit to Slurm: " + why, t->policy);
          Release(*t, RunRelease::kEnded);
          continue;
        }
        Log(LogLevel::kWarning, "run %s: %s; trying again in 10 s", t->run.id().c_str(),
            why.c_str());
        t->next_submit = now + std::chrono::seconds(10);
      }
      continue;
    }
    for (size_t k = 0; k < group.size(); ++k) {
      Tracked& t = *group[k];
      t.job.job_id = array ? job_id + "_" + std::to_string(k) : job_id;
      t.job.submitted_ns = UnixNanosNow();
      t.job.scheduler_state = "PENDING";
      RecordJob(t);
      t.run.set_executor(name());
      t.run.set_job_id(t.job.job_id);
      t.run.set_attempt(t.job.attempt);
      RunWithRetry([&] { host_->store().UpdateRun(t.run); }, t.policy);
      t.needs_submit = false;
      t.submit_failures = 0;
      t.seen = false;
      t.state.clear();
      t.submitted_at = now;
      Log(LogLevel::kInfo, "run %s: submitted to Slurm as job %s (attempt %d, %d core(s))",
          t.run.id().c_str(), t.job.job_id.c_str(), t.job.attempt,
          std::max(1, t.spec.resources().cores()));
    }
  }
}

void SlurmExecutor::StartFollowing(Tracked& t) {
  try {
    t.run.set_state(granq::v1::RUNNING);
    if (!t.run.has_start_time()) *t.run.mutable_start_time() = WallClockNow();
    RunWithRetry([&] { host_->store().UpdateRun(t.run); }, t.policy);
    t.reader =
        std::make_unique<granq::wire::JournalReader>(AttemptDir(t) / granq::wire::kJournalFileName);
    t.running_recorded = true;
    JobStore& store = host_->store();
    if (auto rdf = store.GetRdf(t.run.id())) t.stored_rdf_step = rdf->step();
    if (auto checkpoint = store.LatestArtifact(t.run.id(), "checkpoint")) {
      t.stored_checkpoint_step = checkpoint->step;
    }
    t.stored_snapshot_steps.clear();
    for (const auto& a : store.ListArtifacts(t.run.id(), "snapshot")) {
      t.stored_snapshot_steps.insert(a.step);
    }
  } catch (const WritesAbandoned&) {
  }
}

void SlurmExecutor::Follow(Tracked& t, bool final) {
  if (!t.reader || !t.damaged.empty()) return;
  const fs::path dir = AttemptDir(t);
  try {
    // Records read but not yet taken stay queued: a read of the store that fails for a storage
    // reason is retried at the next round from the same record, so none is lost.
    for (auto& record : t.reader->Poll(4096)) t.pending.push_back(std::move(record));
    t.corrupt_polls = 0;
    for (; !t.pending.empty(); t.pending.pop_front()) {
      const granq::v1::JournalRecord& record = t.pending.front();
      switch (record.record_case()) {
        case granq::v1::JournalRecord::kStart: {
          const auto& start = record.start();
          *t.run.mutable_coulomb() = start.coulomb();
          RunWithRetry([&] { host_->store().UpdateRun(t.run); }, t.policy);
          host_->hub().Open(t.run.id(), start.next_seq());
          t.cpu = start.cpu();
          t.stored_samples = host_->store().TelemetryCount(t.run.id());
          t.recomputed = t.recomputed_differ = 0;
          t.sink = std::make_unique<StoreSink>(host_->store(), host_->hub(), t.run, *t.config,
                                               host_->data_dir(), host_->RunDir(t.run.id()),
                                               t.active->control, t.active->rates,
                                               std::chrono::hours(24 * 365), t.policy);
          Log(LogLevel::kInfo, "run %s: Slurm job %s runs on %s (%s, %d thread(s)) from step %lld",
              t.run.id().c_str(), t.job.job_id.c_str(), start.host().c_str(), start.cpu().c_str(),
              start.threads(), static_cast<long long>(start.first_step()));
          break;
        }
        case granq::v1::JournalRecord::kTelemetry: {
          if (!t.sink) break;
          const auto& sample = record.telemetry();
          if (sample.seq() < t.stored_samples) {
            const auto stored = host_->store().ReadTelemetry(t.run.id(), sample.seq(), 1);
            if (!stored.empty()) {
              granq::v1::TelemetrySample kept = stored.front();
              kept.clear_progress();
              ++t.recomputed;
              if (kept.SerializeAsString() != sample.SerializeAsString()) ++t.recomputed_differ;
            }
            if (sample.seq() + 1 == t.stored_samples) ReportRecomputed(t);
          }
          t.sink->OnTelemetry(granq::wire::FromProto(sample));
          break;
        }
        case granq::v1::JournalRecord::kRdf:
          if (t.sink && record.rdf().step() > t.stored_rdf_step) {
            t.sink->OnRadialDistribution(granq::wire::FromProto(record.rdf()));
          }
          break;
        case granq::v1::JournalRecord::kSnapshot: {
          const auto& file = record.snapshot();
          if (!t.sink || t.stored_snapshot_steps.count(file.step())) break;
          t.sink->OnSnapshotFile(file.step(), file.time(), file.particles(),
                                 granq::wire::ReadJournalFile(dir, file));
          break;
        }
        case granq::v1::JournalRecord::kCheckpoint: {
          const auto& file = record.checkpoint();
          if (!t.sink || file.step() <= t.stored_checkpoint_step) break;
          std::string bytes;
          try {
            bytes = granq::wire::ReadJournalFile(dir, file);
          } catch (const granq::wire::JournalCorruption&) {
            throw;
          } catch (const granq::IoError& e) {
            // The job keeps its newest two: one read late may be gone, a newer one follows.
            if (!fs::exists(dir / file.path())) break;
            throw;
          }
          t.sink->OnCheckpoint(file.step(), bytes);
          break;
        }
        case granq::v1::JournalRecord::kWarning:
          if (t.sink) t.sink->OnWarning(record.warning());
          break;
        case granq::v1::JournalRecord::kEnd:
          t.end = record.end();
          break;
        default:
          break;
      }
    }
  } catch (const WritesAbandoned&) {
  } catch (const granq::wire::JournalCorruption& e) {
    // On a shared filesystem a reader may see a frame's bytes before all of them arrived (NFS
    // shows what was written before the writer's last close or fsync): while the job runs, a
    // bad frame is looked at again for a few seconds before it counts as damage.
    if (!final && ++t.corrupt_polls < 20) return;
    t.damaged = e.what();
    Log(LogLevel::kWarning, "run %s: the outputs of Slurm job %s are damaged: %s",
        t.run.id().c_str(), t.job.job_id.c_str(), e.what());
  } catch (const std::exception& e) {
    if (host_->StorageFailure(e)) return;  // read again at the next round
    t.damaged = e.what();
    Log(LogLevel::kWarning, "run %s: cannot take the outputs of Slurm job %s: %s",
        t.run.id().c_str(), t.job.job_id.c_str(), e.what());
  }
  if (!t.damaged.empty() && !final && !t.job.job_id.empty() && t.job.job_id != "unknown") {
    // Its outputs cannot be taken: the job ends now, and is submitted again from the last
    // checkpoint the store holds.
    const auto r = Slurm({options_.scancel, t.job.job_id});
    if (!r.ok()) Log(LogLevel::kWarning, "%s", r.Describe("scancel").c_str());
  }
}

void SlurmExecutor::ReportRecomputed(Tracked& t) {
  if (t.recomputed == 0) return;
  const std::string where = t.cpu + (t.previous_cpu.empty() || t.previous_cpu == t.cpu
                                         ? std::string()
                                         : ", the attempt before on " + t.previous_cpu);
  if (t.recomputed_differ == 0) {
    Log(LogLevel::kInfo,
        "run %s: attempt %d (%s): the %lld samples it repeats of the stored ones agree bit for bit",
        t.run.id().c_str(), t.job.attempt + 1, where.c_str(), static_cast<long long>(t.recomputed));
  } else {
    t.run.add_warnings("attempt " + std::to_string(t.job.attempt + 1) + " (" + where +
                       ") recomputed " + std::to_string(t.recomputed) +
                       " samples the store held, " + std::to_string(t.recomputed_differ) +
                       " of them not bit for bit (force kernels of another CPU kind); the "
                       "samples stored first are kept, and the run continues the recomputed "
                       "trajectory");
    Log(LogLevel::kWarning, "run %s: %s", t.run.id().c_str(), t.run.warnings().rbegin()->c_str());
  }
  t.recomputed = t.recomputed_differ = 0;
}

void SlurmExecutor::SignalCancel(Tracked& t) {
  if (!t.job.cancel_requested) {
    t.job.cancel_requested = true;
    try {
      RecordJob(t);
    } catch (const WritesAbandoned&) {
    }
  }
  if (t.job.job_id.empty() || t.job.job_id == "unknown") return;
  const auto now = std::chrono::steady_clock::now();
  if (!t.cancel_signalled) {
    t.cancel_signalled = true;
    t.cancel_at = now;
    if (!t.running_recorded) {
      const auto r = Slurm({options_.scancel, t.job.job_id});
      t.cancel_killed = true;
      if (!r.ok()) Log(LogLevel::kWarning, "%s", r.Describe("scancel").c_str());
    } else {
      // The batch step is granq-sim itself (exec): it writes a last sample and a checkpoint.
      const auto r = Slurm({options_.scancel, "--batch", "--signal=USR1", t.job.job_id});
      if (!r.ok()) Log(LogLevel::kWarning, "%s", r.Describe("scancel").c_str());
    }
  } else if (!t.cancel_killed && now - t.cancel_at > options_.cancel_grace) {
    t.cancel_killed = true;
    const auto r = Slurm({options_.scancel, t.job.job_id});
    if (!r.ok()) Log(LogLevel::kWarning, "%s", r.Describe("scancel").c_str());
  }
}

void SlurmExecutor::Conclude(Tracked& t, const SlurmJobState& job) {
  if (!t.running_recorded && fs::exists(AttemptDir(t) / granq::wire::kJournalFileName)) {
    StartFollowing(t);
  }
  Follow(t, /*final=*/true);  // everything the job wrote
  std::string sink_error;
  if (t.sink) {
    try {
      t.sink->Flush();
    } catch (const WritesAbandoned&) {
      return;  // shutting down: the next granqd concludes
    } catch (const std::exception& e) {
      sink_error = RunErrorMessage(e);
    }
    t.sink.reset();
  }
  t.job.ended_ns = UnixNanosNow();
  t.job.scheduler_state = job.state;
  t.job.reason = job.reason;
  std::string detail;
  if (!job.exit_code.empty()) detail = ", exit code " + job.exit_code;
  const std::string what =
      "Slurm job " + t.job.job_id + " ended " + job.state +
      (job.reason.empty() || job.reason == "None" ? std::string()
                                                  : " (reason " + job.reason + ")") +
      detail;
  try {
    RecordJob(t);
    const bool cancelled = t.active->control.cancel || t.job.cancel_requested;
    const bool completed = t.end && t.end->outcome() == granq::v1::JournalEnd::COMPLETED &&
                           t.damaged.empty() && sink_error.empty();
    if (completed) {
      t.run.set_progress(1.0);
      host_->Finish(t.run, granq::v1::SUCCEEDED, "", t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    if (cancelled) {
      host_->Finish(t.run, granq::v1::CANCELLED, "", t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    if (!sink_error.empty()) {
      host_->Finish(t.run, granq::v1::FAILED, sink_error, t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    if (t.end && t.end->outcome() == granq::v1::JournalEnd::FAILED) {
      // The engine's own error (a bad checkpoint, say): another attempt would fail alike.
      host_->Finish(t.run, granq::v1::FAILED, t.end->error(), t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    if (job.state == "CANCELLED" && t.damaged.empty()) {
      host_->Finish(t.run, granq::v1::FAILED,
                    what + ": cancelled outside granq (scancel, or an administrator)", t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    const std::string failure =
        t.damaged.empty() ? what : what + "; its outputs are damaged: " + t.damaged;
    if (t.job.attempt >= options_.max_requeue) {
      host_->Finish(t.run, granq::v1::FAILED,
                    failure + "; given up after " + std::to_string(t.job.attempt + 1) +
                        " attempts (--max-requeue " + std::to_string(options_.max_requeue) + ")",
                    t.policy);
      Release(t, RunRelease::kEnded);
      return;
    }
    // Again, from the last checkpoint the store holds.
    const auto checkpoint = host_->store().LatestArtifact(t.run.id(), "checkpoint");
    t.run.add_warnings(failure + "; submitted again (attempt " + std::to_string(t.job.attempt + 2) +
                       ") from " +
                       (checkpoint ? "its checkpoint at step " + std::to_string(checkpoint->step)
                                   : std::string("the start")));
    t.run.set_state(granq::v1::QUEUED);
    RunWithRetry([&] { host_->store().UpdateRun(t.run); }, t.policy);
    Log(LogLevel::kWarning, "run %s: %s; submitting attempt %d", t.run.id().c_str(),
        failure.c_str(), t.job.attempt + 2);
    host_->hub().Close(t.run.id());
    ExecutorJob next;
    next.run_id = t.run.id();
    next.attempt = t.job.attempt + 1;
    next.executor = name();
    t.job = next;
    if (!t.cpu.empty()) t.previous_cpu = t.cpu;
    t.needs_submit = true;
    t.next_submit = {};
    t.reader.reset();
    t.pending.clear();
    t.corrupt_polls = 0;
    t.running_recorded = false;
    t.end.reset();
    t.damaged.clear();
    t.seen = false;
    t.state.clear();
    t.cancel_signalled = t.cancel_killed = false;
  } catch (const WritesAbandoned&) {
    // Shutting down while the store cannot write: the next granqd concludes.
  }
}

}  // namespace granq::server
