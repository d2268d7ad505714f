#include "service/job_manager.h"

#include <google/protobuf/util/time_util.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <system_error>

#include "granq/error.h"
#include "granq/io/output_directory.h"
#include "granq/simulation.h"
#include "report/study_results.h"
#include "service/from_run.h"
#include "service/local_executor.h"
#include "service/log.h"
#include "spec/convert.h"
#include "spec/proto_convert.h"
#include "spec/resources.h"
#include "spec/study.h"
#include "spec/validate.h"
#include "wire/records.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;
using google::protobuf::util::TimeUtil;
using granq::v1::Run;
using granq::v1::RunState;

google::protobuf::Timestamp Now() { return WallClockNow(); }

bool Terminal(RunState state) {
  return state == granq::v1::SUCCEEDED || state == granq::v1::FAILED ||
         state == granq::v1::CANCELLED;
}

// "r" (a run) or "s" (a study) and 12 random hex digits.
std::string NewId(char kind = 'r') {
  static std::mutex mutex;
  static std::mt19937_64 rng(std::random_device{}());
  std::lock_guard lock(mutex);
  char id[32];
  std::snprintf(id, sizeof id, "%c%012" PRIx64, kind,
                static_cast<uint64_t>(rng() & 0xffffffffffffULL));
  return id;
}

std::string NewRunId() { return NewId('r'); }

// A run's cores (resources.cores, filled at submit; 1 for runs stored before resources).
int RunCores(const granq::v1::RunSpec& spec) {
  return spec.resources().has_cores() ? std::max(1, spec.resources().cores()) : 1;
}

// Fills the unset resources of a run with their estimates (spec/resources.h), its cores at most
// what the executor gives one run; a run asking for more cores than that is refused.
Status AdmitResources(granq::v1::RunSpec* spec, const RunExecutor& executor,
                      const std::string& where) {
  const int max_cores = executor.max_cores();
  if (max_cores > 0 && spec->resources().has_cores() && spec->resources().cores() > max_cores) {
    return Status{StatusCode::kResourceExhausted,
                  where + "resources.cores = " + std::to_string(spec->resources().cores()) +
                      ": a run on this node may use at most " + std::to_string(max_cores) +
                      " cores (its core budget, granqd --workers, with the " + executor.name() +
                      " executor)"};
  }
  granq::spec::FillResources(spec, max_cores);
  return Status{};
}

Status NotFound(const std::string& run_id) {
  return {StatusCode::kNotFound, "no run with id '" + run_id + "'"};
}

// request_id: 1..64 characters of [A-Za-z0-9._:-] (a UUID fits).
bool ValidRequestId(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (unsigned char c : id) {
    if (!std::isalnum(c) && c != '.' && c != '_' && c != ':' && c != '-') return false;
  }
  return true;
}

std::string RunError(const std::exception& e) { return RunErrorMessage(e); }

}  // namespace

JobManager::JobManager(ManagerOptions options)
    : options_(std::move(options)),
      lock_(options_.data_dir),
      streams_(options_.max_streams_per_user, options_.max_streams) {
  if (options_.min_free_bytes > 0) {
    const int64_t free = FreeBytes(options_.data_dir);
    if (free >= 0 && free < options_.min_free_bytes) {
      throw std::runtime_error("cannot start: " + DescribeFreeSpace(options_.data_dir) +
                               ", below the floor of " +
                               std::to_string(options_.min_free_bytes / 1'000'000) +
                               " MB (--min-free-mb); free some space, or lower the floor");
    }
  }
  try {
    fs::create_directories(options_.data_dir / "runs");
    store_ = JobStore::Open(options_.data_dir / "granq.sqlite3");
    const auto removed = RemoveUnrecordedFiles(options_.data_dir, *store_);
    if (!removed.empty()) {
      std::string list;
      for (size_t k = 0; k < removed.size() && k < 20; ++k) list += (k ? ", " : "") + removed[k];
      if (removed.size() > 20) list += ", ... (" + std::to_string(removed.size() - 20) + " more)";
      Log(LogLevel::kWarning,
          "removed %zu file(s) under runs/ that the job database does not name "
          "(left by a crash): %s",
          removed.size(), list.c_str());
    }
    executor_ =
        options_.executor ? options_.executor() : std::make_unique<LocalExecutor>(options_.workers);
    Recover();
  } catch (const std::exception& e) {
    if (auto reason = StorageFailure(e)) throw std::runtime_error("cannot start: " + *reason);
    throw;
  }
}

JobManager::~JobManager() { Shutdown(); }

fs::path JobManager::RunDir(const std::string& run_id) const {
  return options_.data_dir / "runs" / run_id;
}

std::optional<std::string> JobManager::StorageFailure(const std::exception& e) const {
  std::string what;
  if (const auto* store = dynamic_cast<const StoreError*>(&e)) {
    if (!store->storage_failure()) return std::nullopt;
    what = "cannot write the job database " + (options_.data_dir / "granq.sqlite3").string() +
           ": " + store->reason();
  } else if (const auto* io = dynamic_cast<const granq::IoError*>(&e)) {
    const int code = io->error_number();  // 0: the file's content is wrong, not the storage
    if (code != ENOSPC && code != EDQUOT && code != EIO && code != EROFS) return std::nullopt;
    what = e.what();  // "cannot write PATH: No space left on device"
  } else if (const auto* file = dynamic_cast<const fs::filesystem_error*>(&e)) {
    const int code = file->code().value();
    if (file->code().category() != std::generic_category() &&
        file->code().category() != std::system_category()) {
      return std::nullopt;
    }
    if (code != ENOSPC && code != EDQUOT && code != EIO && code != EROFS && code != ENOMEM) {
      return std::nullopt;
    }
    what = std::string("cannot write ") + file->path1().string() + ": " + file->code().message();
  } else {
    return std::nullopt;
  }
  return what + "; " + DescribeFreeSpace(options_.data_dir);
}

RetryPolicy JobManager::PolicyFor(ActiveRun& active) {
  const std::string run_id = active.id;
  RetryPolicy policy;
  policy.classify = [this](const std::exception& e) { return StorageFailure(e); };
  policy.on_pause = [this, run_id](const std::string& reason) {
    Log(LogLevel::kWarning, "run %s paused: %s; it resumes once writes succeed", run_id.c_str(),
        reason.c_str());
    std::lock_guard lock(mutex_);
    paused_[run_id] = reason;
  };
  policy.on_resume = [this, run_id] {
    Log(LogLevel::kInfo, "run %s resumed: its writes succeed again", run_id.c_str());
    {
      std::lock_guard lock(mutex_);
      paused_.erase(run_id);
      starts_blocked_until_ = {};  // the store writes again: queued runs may start
      starts_blocked_ = false;
    }
    queue_changed_.notify_all();
  };
  policy.abandoned = [&active] { return active.abandon_writes.load(); };
  return policy;
}

void JobManager::Recover() {
  // Runs a crash left RUNNING resume first (from their checkpoint), then the queue, each in
  // submission order, each once; runs the executor still executes elsewhere (Slurm jobs) are
  // handed back to it at Start.
  const auto executing = executor_->Attach(*this);
  const std::set<std::string> elsewhere(executing.begin(), executing.end());
  if (std::string(executor_->name()) != "slurm") {
    if (const auto jobs = store_->OpenExecutorJobs("slurm"); !jobs.empty()) {
      Log(LogLevel::kWarning,
          "%zu run(s) have Slurm jobs that may still run (the previous granqd ran --executor "
          "slurm, first %s job %s); they run with the %s executor now, and the jobs' outputs "
          "are not read: scancel them, or start granqd with --executor slurm again",
          jobs.size(), jobs.front().run_id.c_str(), jobs.front().job_id.c_str(), executor_->name());
    }
  }
  const auto interrupted = store_->RunsInState(granq::v1::RUNNING);
  const auto queued = store_->RunsInState(granq::v1::QUEUED);
  std::lock_guard lock(mutex_);
  const auto cores_of = [this](const Run& run) {
    const auto spec = store_->GetRunSpec(run.id());
    return spec ? RunCores(*spec) : 1;
  };
  size_t reattached = 0;
  for (const auto* runs : {&interrupted, &queued}) {
    for (const auto& run : *runs) {
      if (!elsewhere.count(run.id())) continue;
      auto active = std::make_shared<ActiveRun>();
      active->id = run.id();
      active->owner = run.owner();
      active->cores = cores_of(run);
      ++running_per_user_[active->owner];
      cores_in_use_ += active->cores;
      active_[run.id()] = active;
      ++reattached;
    }
  }
  for (auto run : interrupted) {
    if (elsewhere.count(run.id())) continue;
    run.clear_spec();
    run.set_state(granq::v1::QUEUED);
    run.add_warnings(
        "granqd restarted while this run was running; resumed from its last "
        "checkpoint");
    store_->UpdateRun(run);
    Enqueue(run.owner(), run.id(), cores_of(run), false);
    Log(LogLevel::kInfo, "run %s (owner %s) was running when granqd stopped: queued to resume",
        run.id().c_str(), run.owner().c_str());
  }
  for (const auto& run : queued) {
    if (!elsewhere.count(run.id())) Enqueue(run.owner(), run.id(), cores_of(run), false);
  }
  if (!interrupted.empty() || !queued.empty()) {
    Log(LogLevel::kInfo,
        "recovered %zu interrupted and %zu queued run(s), %zu still with the %s executor",
        interrupted.size(), queued.size(), reattached, executor_->name());
  }
}

void JobManager::Enqueue(const std::string& owner, const std::string& run_id, int cores,
                         bool front) {
  if (front ? queue_.PushFront(owner, run_id) : queue_.Push(owner, run_id)) {
    queued_cores_[run_id] = std::max(1, cores);
  }
}

void JobManager::Start() {
  std::vector<std::shared_ptr<ActiveRun>> reattach;
  {
    std::lock_guard lock(mutex_);
    if (started_) return;
    started_ = true;
    stopping_ = false;
    for (const auto& [id, active] : active_) reattach.push_back(active);
  }
  if (!reattach.empty()) executor_->Launch(reattach);
  dispatcher_ = std::thread([this] { DispatchLoop(); });
}

void JobManager::Shutdown() {
  {
    std::lock_guard lock(mutex_);
    if (!started_) return;
    stopping_ = true;
  }
  queue_changed_.notify_all();
  dispatcher_.join();
  executor_->Shutdown();  // releases every launched run
  std::lock_guard lock(mutex_);
  started_ = false;
}

JobManager::QueuePlaces::QueuePlaces(JobManager& manager, std::string owner, int places)
    : manager_(manager), owner_(std::move(owner)), places_(places) {}

void JobManager::QueuePlaces::Release(bool locked) {
  if (!held_) return;
  held_ = false;
  std::unique_lock lock(manager_.mutex_, std::defer_lock);
  if (!locked) lock.lock();
  if ((manager_.submitting_per_user_[owner_] -= places_) <= 0) {
    manager_.submitting_per_user_.erase(owner_);
  }
}

std::optional<Status> JobManager::StorageRefusal(const std::string& suffix) const {
  if (options_.min_free_bytes > 0) {
    const int64_t free = FreeBytes(options_.data_dir);
    if (free >= 0 && free < options_.min_free_bytes) {
      return Status{StatusCode::kResourceExhausted,
                    "new runs are refused: " + DescribeFreeSpace(options_.data_dir) +
                        ", below this node's floor of " +
                        std::to_string(options_.min_free_bytes / 1'000'000) +
                        " MB (--min-free-mb)" + suffix};
    }
  }
  // While writes fail (a run is paused, or could not start), a new run could only wait too.
  std::lock_guard lock(mutex_);
  if (!paused_.empty() || starts_blocked_) {
    return Status{StatusCode::kResourceExhausted,
                  "new runs are refused while granqd cannot write its outputs: " +
                      (paused_.empty() ? blocked_reason_ : paused_.begin()->second)};
  }
  return std::nullopt;
}

Result<std::optional<std::string>> JobManager::EarlierSubmit(
    const SubmitKey& key, const char* what,
    const std::function<std::optional<InsertOutcome>()>& find) const {
  std::optional<InsertOutcome> earlier;
  try {
    earlier = find();
  } catch (const std::exception& e) {
    const auto reason = StorageFailure(e);
    return Status{
        reason ? StatusCode::kResourceExhausted : StatusCode::kInternal,
        "cannot look up request_id '" + key.request_id + "': " + (reason ? *reason : RunError(e))};
  }
  if (!earlier) return std::optional<std::string>{};
  if (earlier->request_sha256 != key.request_sha256) {
    return Status{StatusCode::kInvalidArgument,
                  std::string("request_id: '")
                      .append(key.request_id)
                      .append("' was used for ")
                      .append(what)
                      .append(" ")
                      .append(earlier->run_id)
                      .append(" with a different spec; use a new request_id for a new ")
                      .append(what)};
  }
  return std::optional<std::string>{earlier->run_id};
}

Result<Run> JobManager::Submit(const granq::v1::RunSpec& submitted, const std::string& owner,
                               const std::string& request_id,
                               const std::function<bool(const std::string&)>& may_read) {
  if (!request_id.empty() && !ValidRequestId(request_id)) {
    return Status{StatusCode::kInvalidArgument,
                  "request_id: 1 to 64 characters of letters, digits, '.', '_', ':', '-' (a "
                  "UUID, say), or empty"};
  }
  if (const auto errors = granq::spec::ValidateRunSpec(submitted); !errors.empty()) {
    return Status{StatusCode::kInvalidArgument, granq::JoinMessages(errors)};
  }
  // The idempotency key: a retry of a submit that was stored returns that run.
  std::optional<SubmitKey> key;
  if (!request_id.empty()) {
    key = SubmitKey{request_id, Sha256Hex(submitted.SerializeAsString())};
    const auto earlier =
        EarlierSubmit(*key, "run", [&] { return store_->FindSubmit(owner, request_id); });
    if (!earlier.ok()) return earlier.status;
    if (earlier.value) return Get(*earlier.value);
  }
  // Quotas of this node.
  if (options_.max_particles > 0 && submitted.particles() > options_.max_particles) {
    return Status{StatusCode::kResourceExhausted,
                  "particles = " + std::to_string(submitted.particles()) +
                      ": this node allows at most " + std::to_string(options_.max_particles) +
                      " per run"};
  }
  if (options_.max_steps > 0 &&
      (!submitted.stop().has_steps() || submitted.stop().steps() > options_.max_steps)) {
    return Status{
        StatusCode::kResourceExhausted,
        "stop.steps" +
            (submitted.stop().has_steps() ? " = " + std::to_string(submitted.stop().steps())
                                          : std::string(" (unset)")) +
            ": this node allows at most " + std::to_string(options_.max_steps) + " steps per run"};
  }
  // A place in the owner's queue, held from the quota check until the run is queued or the
  // submit fails.
  {
    std::lock_guard lock(mutex_);
    const size_t queued = queue_.Count(owner) + static_cast<size_t>(submitting_per_user_[owner]);
    if (options_.max_queued_per_user > 0 &&
        queued >= static_cast<size_t>(options_.max_queued_per_user)) {
      if (submitting_per_user_[owner] == 0) submitting_per_user_.erase(owner);
      return Status{StatusCode::kResourceExhausted,
                    "user " + owner + " has " + std::to_string(queued) +
                        " queued runs, the limit of this node (max queued runs per user " +
                        std::to_string(options_.max_queued_per_user) + ")"};
    }
    ++submitting_per_user_[owner];
  }
  QueuePlaces reservation{*this, owner, 1};
  if (auto refused = StorageRefusal("")) return *refused;
  // The defaults are applied to the spec without its inline arrays (moved aside, not copied).
  granq::v1::RunSpec spec;
  granq::v1::InitialState arrays;
  {
    granq::v1::RunSpec basic = submitted;  // the one copy of the request
    if (basic.has_initial()) SwapInlineArrays(basic.mutable_initial(), &arrays);
    spec = granq::spec::ApplyDefaults(basic);
  }
  if (Status s = AdmitResources(&spec, *executor_, ""); !s.ok()) return s;
  // Continuing another run: its snapshot becomes this run's initial state, kept as a file of
  // this run (the stored spec keeps the fromRun reference, not 10^6 positions).
  std::string initial_xyz;
  if (spec.initial().has_from_run()) {
    const auto source = store_->GetRun(spec.initial().from_run().run_id());
    if (source && !may_read(source->owner())) {
      return Status{StatusCode::kPermissionDenied,
                    "initial.fromRun: run " + source->id() + " belongs to another user"};
    }
    if (Status s = ResolveFromRun(*this, &spec, &initial_xyz); !s.ok()) return s;
  }
  Run run;
  run.set_id(NewRunId());
  run.set_owner(owner);
  run.set_state(granq::v1::QUEUED);
  *run.mutable_submit_time() = Now();
  // The reply, as committed (view BASIC), made before the insert takes the spec apart.
  Run reply = run;
  *reply.mutable_spec() = spec;
  reply.set_inline_initial_omitted(HasInlineArrays(arrays));
  if (HasInlineArrays(arrays)) SwapInlineArrays(&arrays, spec.mutable_initial());
  const std::string name = spec.name();
  const int64_t particles = spec.particles();
  const auto method = spec.coulomb().method();
  const int cores = RunCores(spec);
  run.mutable_spec()->Swap(&spec);
  // The initial file goes first, so that the run never exists without it; a crash before the
  // insert leaves a file the next start removes.
  std::optional<Artifact> initial;
  const auto storage_error = [&](const std::exception& e) {
    if (auto reason = StorageFailure(e)) {
      Log(LogLevel::kWarning, "submit by %s refused: %s", owner.c_str(), reason->c_str());
      return Status{StatusCode::kResourceExhausted, "cannot store the run: " + *reason};
    }
    Log(LogLevel::kError, "submit by %s failed: %s", owner.c_str(), e.what());
    return Status{StatusCode::kInternal, "cannot store the run: " + RunError(e)};
  };
  if (!initial_xyz.empty()) {
    try {
      fs::create_directories(RunDir(run.id()));
      const fs::path file = RunDir(run.id()) / "initial.xyz";
      granq::WriteFileAtomically(file, initial_xyz);
      initial = Artifact{run.id(),
                         "initial",
                         0,
                         0,
                         0.0,
                         particles,
                         fs::relative(file, options_.data_dir),
                         static_cast<int64_t>(initial_xyz.size()),
                         Sha256Hex(initial_xyz)};
    } catch (const std::exception& e) {
      return storage_error(e);
    }
  }
  const std::string run_id = run.id();
  InsertOutcome outcome;
  try {
    outcome = store_->InsertRun(std::move(run), key ? &*key : nullptr,
                                initial ? &*initial : nullptr);  // durable before we answer
  } catch (const std::exception& e) {
    std::error_code ignored;
    if (initial) fs::remove_all(RunDir(run_id), ignored);
    return storage_error(e);
  }
  if (!outcome.inserted) {
    // The same key was stored by a concurrent submit since we looked.
    std::error_code ignored;
    if (initial) fs::remove_all(RunDir(run_id), ignored);
    if (outcome.request_sha256 != key->request_sha256) {
      return Status{StatusCode::kInvalidArgument,
                    "request_id: '" + request_id + "' was used for run " + outcome.run_id +
                        " with a different spec; use a new request_id for a new run"};
    }
    return Get(outcome.run_id);
  }
  {
    std::lock_guard lock(mutex_);
    Enqueue(owner, run_id, cores, false);
    reservation.Release(true);
  }
  queue_changed_.notify_one();
  Log(LogLevel::kInfo, "run %s submitted by %s: \"%s\", N = %lld, %s%s", run_id.c_str(),
      owner.c_str(), name.c_str(), static_cast<long long>(particles), CoulombMethodName(method),
      request_id.empty() ? "" : (", request " + request_id).c_str());
  return reply;
}

Run JobManager::WithOverlay(Run run) const {
  std::lock_guard lock(mutex_);
  if (auto it = paused_.find(run.id()); it != paused_.end()) {
    run.set_pause_reason(it->second + "; the run resumes by itself once writes succeed");
  }
  return run;
}

Result<Run> JobManager::Get(const std::string& run_id, RunView view) const {
  auto run = store_->GetRun(run_id, view);
  if (!run) return NotFound(run_id);
  return WithOverlay(std::move(*run));
}

Result<granq::v1::ListRunsResponse> JobManager::List(
    const granq::v1::ListRunsRequest& request, const std::optional<std::string>& owner) const {
  if (request.page_size() < 0 || request.page_size() > 1000) {
    return Status{StatusCode::kInvalidArgument,
                  "page_size = " + std::to_string(request.page_size()) + ": must be in [0, 1000]"};
  }
  if (!granq::v1::RunState_IsValid(request.state())) {
    return Status{StatusCode::kInvalidArgument,
                  "state = " + std::to_string(request.state()) + ": unknown run state"};
  }
  if (request.page_token().size() > 32) {
    return Status{StatusCode::kInvalidArgument,
                  "page_token: at most 32 characters (pass the next_page_token of the previous "
                  "page)"};
  }
  if (request.study_id().size() > 64) {
    return Status{StatusCode::kInvalidArgument, "study_id: at most 64 characters"};
  }
  ListQuery query;
  query.owner = owner;
  query.state = request.state();
  if (!request.study_id().empty()) query.study_id = request.study_id();
  query.page_size = request.page_size() == 0 ? 50 : request.page_size();
  query.page_token = request.page_token();
  granq::v1::ListRunsResponse response;
  try {
    std::string next;
    for (auto& run : store_->ListRuns(query, &next)) {
      *response.add_runs() = WithOverlay(std::move(run));
    }
    response.set_next_page_token(next);
  } catch (const StoreError& e) {
    if (e.sqlite_code() != 0) return Status{StatusCode::kInternal, RunError(e)};
    return Status{StatusCode::kInvalidArgument, e.what()};
  }
  return response;
}

Result<Run> JobManager::Cancel(const std::string& run_id, const std::string& by) {
  std::unique_lock lock(mutex_);
  auto run = store_->GetRun(run_id);
  if (!run) return NotFound(run_id);
  if (Terminal(run->state())) {
    return Status{
        StatusCode::kFailedPrecondition,
        "run " + run_id + " has already ended (" + granq::v1::RunState_Name(run->state()) + ")"};
  }
  if (auto it = active_.find(run_id); it != active_.end()) {
    const std::shared_ptr<ActiveRun> active = it->second;
    active->cancelled_by = by;
    // Set under the lock: a run released (requeued, suspended) meanwhile keeps its cancel.
    active->control.cancel = true;
    lock.unlock();
    executor_->Cancel(*active);  // the run ends CANCELLED soon (locally within one step)
    Log(LogLevel::kInfo, "run %s: cancel requested by %s (with the %s executor)", run_id.c_str(),
        by.c_str(), executor_->name());
    return *run;
  }
  // Recorded first: a store that cannot write leaves the run queued, in its place.
  Run cancelled = *run;
  cancelled.set_state(granq::v1::CANCELLED);
  *cancelled.mutable_finish_time() = Now();
  try {
    store_->UpdateRun(cancelled);
  } catch (const std::exception& e) {
    if (auto reason = StorageFailure(e)) {
      return Status{StatusCode::kUnavailable, "cannot record the cancellation: " + *reason};
    }
    throw;
  }
  queue_.Remove(run->owner(), run_id);
  queued_cores_.erase(run_id);
  starts_blocked_ = false;  // that write succeeded
  lock.unlock();
  hub_.Close(run_id);
  Log(LogLevel::kInfo, "run %s finished CANCELLED (cancelled by %s while queued)", run_id.c_str(),
      by.c_str());
  return WithOverlay(std::move(cancelled));
}

Result<granq::v1::RadialDistribution> JobManager::GetRdf(const std::string& run_id,
                                                         std::optional<int> frame) const {
  auto run = store_->GetRun(run_id);
  if (!run) return NotFound(run_id);
  // Runs of schema version 2 and before have their latest frame only, counted as one.
  const int64_t history = store_->CountRdfFrames(run_id);
  auto rdf = frame && history > 0 ? store_->GetRdfFrame(run_id, *frame) : store_->GetRdf(run_id);
  const int64_t frames = history > 0 ? history : (rdf ? 1 : 0);
  if (frames > 0 && frame && (*frame < 0 || *frame >= frames)) {
    return Status{StatusCode::kInvalidArgument,
                  "frame = " + std::to_string(*frame) + ": run " + run_id + " has " +
                      std::to_string(frames) + " g(r) frames (indices 0 .. " +
                      std::to_string(frames - 1) + "; unset for the latest)"};
  }
  if (!rdf) {
    return Status{StatusCode::kFailedPrecondition,
                  run->spec().output().rdf_every() == 0
                      ? "run " + run_id + " does not sample g(r) (output.rdfEvery = 0)"
                      : "run " + run_id + " has no g(r) sample yet (first at step " +
                            std::to_string(run->spec().output().rdf_every()) + ")"};
  }
  rdf->set_frames(static_cast<int32_t>(frames));
  rdf->set_frame(frame ? *frame : static_cast<int32_t>(frames - 1));
  return *rdf;
}

Result<granq::v1::ListSnapshotsResponse> JobManager::ListSnapshots(
    const std::string& run_id) const {
  if (!store_->GetRunState(run_id)) return NotFound(run_id);
  granq::v1::ListSnapshotsResponse response;
  for (const auto& a : store_->ListArtifacts(run_id, "snapshot")) {
    auto* info = response.add_snapshots();
    info->set_index(a.index);
    info->set_step(a.step);
    info->set_time(a.time);
    info->set_particles(a.particles);
  }
  return response;
}

Result<JobManager::StoredSnapshot> JobManager::ReadSnapshot(const std::string& run_id,
                                                            int index) const {
  const auto run = store_->GetRun(run_id);
  if (!run) return NotFound(run_id);
  const auto all = store_->ListArtifacts(run_id, "snapshot");
  if (all.empty()) {
    return Status{StatusCode::kFailedPrecondition, "run " + run_id + " has no snapshot yet"};
  }
  const Artifact* chosen = index < 0 ? &all.back() : nullptr;
  for (const auto& a : all) {
    if (a.index == index) chosen = &a;
  }
  if (chosen == nullptr) {
    return Status{StatusCode::kNotFound, "run " + run_id + " has no snapshot " +
                                             std::to_string(index) + " (indices 0.." +
                                             std::to_string(all.back().index) + ")"};
  }
  StoredSnapshot out;
  try {
    out.xyz = granq::ReadFile(options_.data_dir / chosen->path);
    if (Sha256Hex(out.xyz) != chosen->sha256) {
      return Status{StatusCode::kInternal, "snapshot file of run " + run_id + " is damaged"};
    }
    out.snapshot = granq::FromExtendedXyz(out.xyz);
  } catch (const granq::IoError& e) {
    return Status{StatusCode::kInternal, e.what()};
  }
  const auto& spec = run->spec();
  if (std::isnan(out.snapshot.mass)) {
    out.snapshot.mass = spec.has_mass() ? spec.mass() : granq::kDefaultMass;
  }
  if (out.snapshot.charge.size() != out.snapshot.position.rows()) {
    out.snapshot.charge = Eigen::ArrayXd::Constant(
        out.snapshot.position.rows(), spec.has_charge() ? spec.charge() : granq::kDefaultCharge);
  }
  out.info.set_index(chosen->index);
  out.info.set_step(chosen->step);
  out.info.set_time(chosen->time);
  out.info.set_particles(chosen->particles);
  return out;
}

Result<std::vector<granq::v1::TelemetrySample>> JobManager::ReadTelemetry(
    const std::string& run_id, int64_t from_seq, int limit, std::chrono::milliseconds wait,
    TelemetryEnd* end) {
  *end = {};
  if (from_seq < 0) {
    return Status{StatusCode::kInvalidArgument,
                  "from_seq = " + std::to_string(from_seq) + ": must be >= 0"};
  }
  // The state is read before the samples: a run seen ended has stored every sample by then.
  const auto state = store_->GetRunState(run_id);
  if (!state) return NotFound(run_id);
  auto live =
      hub_.ReadFrom(run_id, from_seq, static_cast<size_t>(limit), std::chrono::milliseconds(0));
  if (from_seq < live.tail_begin || live.samples.empty()) {
    auto stored = store_->ReadTelemetry(run_id, from_seq, limit);
    if (!stored.empty()) return stored;
  }
  if (!live.samples.empty()) return live.samples;
  if (Terminal(*state) && from_seq >= store_->TelemetryCount(run_id)) {
    *end = {true, *state};
    return std::vector<granq::v1::TelemetrySample>{};
  }
  live = hub_.ReadFrom(run_id, from_seq, static_cast<size_t>(limit), wait);
  return live.samples;
}

NodeState JobManager::Node() const {
  NodeState node;
  const auto counts = store_->CountRunsByState();
  for (int state = granq::v1::QUEUED; state <= granq::v1::CANCELLED; ++state) {
    const auto s = static_cast<granq::v1::RunState>(state);
    if (!granq::v1::RunState_IsValid(state)) continue;
    const auto it = counts.find(s);
    node.runs_by_state[granq::v1::RunState_Name(s)] = it == counts.end() ? 0 : it->second;
  }
  node.telemetry_subscribers = streams_.open();
  node.data_dir_free_bytes = FreeBytes(options_.data_dir);
  std::lock_guard lock(mutex_);
  node.queued_by_user = queue_.CountsByOwner();
  node.paused_runs = static_cast<int64_t>(paused_.size());
  for (const auto& [id, active] : active_) {
    node.running.push_back({id, active->owner, active->rates.steps_per_second.load(),
                            active->rates.collisions_per_second.load(), active->rates.step.load()});
  }
  return node;
}

void JobManager::DispatchLoop() {
  std::unique_lock lock(mutex_);
  const int budget = executor_->core_budget();
  const auto admit = [this, budget](const std::string& owner, const std::string& run_id) {
    if (options_.max_running_per_user > 0 &&
        running_per_user_[owner] >= options_.max_running_per_user) {
      return FairQueue::Admit::kPass;
    }
    const auto it = queued_cores_.find(run_id);
    const int cores = it == queued_cores_.end() ? 1 : it->second;
    // The run first in turn waits for its cores: later runs do not overtake it, so a large run
    // starts once enough small ones have ended.
    if (budget > 0 && cores_in_use_ > 0 && cores_in_use_ + cores > budget) {
      return FairQueue::Admit::kWait;
    }
    return FairQueue::Admit::kStart;
  };
  while (!stopping_) {
    const auto now = std::chrono::steady_clock::now();
    if (now < starts_blocked_until_) {
      queue_changed_.wait_until(lock, starts_blocked_until_);
      continue;
    }
    std::vector<std::shared_ptr<ActiveRun>> launch;
    std::string owner;
    while (auto next = queue_.Pop(admit, &owner)) {
      auto active = std::make_shared<ActiveRun>();
      active->id = *next;
      active->owner = owner;
      const auto it = queued_cores_.find(*next);
      active->cores = it == queued_cores_.end() ? 1 : it->second;
      if (it != queued_cores_.end()) queued_cores_.erase(it);
      // Counted at once, under the lock that popped it: the limits hold exactly.
      ++running_per_user_[owner];
      cores_in_use_ += active->cores;
      // A cancel that came while the run could not start, which it does now only to end.
      if (auto c = cancel_on_start_.find(*next); c != cancel_on_start_.end()) {
        active->cancelled_by = c->second;
        active->control.cancel = true;
        cancel_on_start_.erase(c);
      }
      active_[*next] = active;
      launch.push_back(std::move(active));
    }
    if (launch.empty()) {
      queue_changed_.wait(lock);
      continue;
    }
    lock.unlock();
    executor_->Launch(launch);
    lock.lock();
  }
}

void JobManager::StartRecorded(const std::optional<std::string>& failure) {
  std::lock_guard lock(mutex_);
  if (!failure) {
    starts_blocked_ = false;  // the store writes again
    return;
  }
  if (!starts_blocked_) {
    Log(LogLevel::kWarning, "runs stay queued until the store writes again: %s", failure->c_str());
  }
  starts_blocked_ = true;
  blocked_reason_ = *failure;
}

void JobManager::Released(const std::shared_ptr<ActiveRun>& active, RunRelease how) {
  {
    std::lock_guard lock(mutex_);
    if (--running_per_user_[active->owner] <= 0) running_per_user_.erase(active->owner);
    cores_in_use_ -= active->cores;
    active_.erase(active->id);
    paused_.erase(active->id);
    if (how == RunRelease::kRequeued) {
      // The store cannot write: the run waits in its place; starts pause for a second.
      Enqueue(active->owner, active->id, active->cores, true);
      starts_blocked_until_ = std::chrono::steady_clock::now() + std::chrono::seconds(1);
      if (active->control.cancel) cancel_on_start_[active->id] = active->cancelled_by;
    } else if (how == RunRelease::kSuspended) {
      // Checkpointed for a Shutdown: first of its owner's runs when this manager starts
      // again (a new manager finds it QUEUED in the store).
      Enqueue(active->owner, active->id, active->cores, true);
      if (active->control.cancel) cancel_on_start_[active->id] = active->cancelled_by;
    }
  }
  // A user below the running limit, or cores freed, may let a waiting run start.
  queue_changed_.notify_all();
}

void JobManager::Finish(Run& run, RunState state, const std::string& error,
                        const RetryPolicy& policy) {
  run.set_state(state);
  if (!error.empty()) run.set_error(error);
  *run.mutable_finish_time() = Now();
  RunWithRetry([&] { store_->UpdateRun(run); }, policy);
  hub_.Close(run.id());
  if (!run.study_id().empty() && state == granq::v1::SUCCEEDED) {
    // The point's results as of this run's end (only succeeded runs enter them, so a failed or
    // cancelled one changes nothing); a crash before they are stored leaves them stale, and
    // GetStudyResults recomputes them.
    try {
      if (const auto point = store_->GetStudyPoint(run.study_id(), run.point())) {
        RefreshPointResults(run.study_id(), point->where, point->replicas);
      }
    } catch (const std::exception& e) {
      Log(LogLevel::kWarning, "study %s: the results of point %d wait for GetStudyResults: %s",
          run.study_id().c_str(), run.point(), e.what());
    }
  }
  std::string by;
  if (state == granq::v1::CANCELLED) {
    std::lock_guard lock(mutex_);
    if (auto it = active_.find(run.id()); it != active_.end()) by = it->second->cancelled_by;
  }
  Log(state == granq::v1::FAILED ? LogLevel::kWarning : LogLevel::kInfo,
      "run %s finished %s at step %lld (t = %.6g, %lld samples)%s%s", run.id().c_str(),
      granq::v1::RunState_Name(state).c_str(), static_cast<long long>(run.step()), run.time(),
      static_cast<long long>(run.telemetry_samples()), error.empty() ? "" : ": ",
      error.empty() ? (by.empty() ? "" : (" (cancelled by " + by + ")").c_str()) : error.c_str());
}

// ---- Studies (docs/studies.md) ----

namespace {

Status StudyNotFound(const std::string& study_id) {
  return {StatusCode::kNotFound, "no study with id '" + study_id + "'"};
}

int Ended(const granq::v1::StudyRunCounts& c) { return c.succeeded() + c.failed() + c.cancelled(); }

// docs/studies.md, In granqd: QUEUED until a run starts or ends, RUNNING while any has not
// ended, then CANCELLED if any was cancelled, FAILED if any failed, else SUCCEEDED.
RunState StudyState(const granq::v1::StudyRunCounts& c, int64_t runs) {
  if (Ended(c) >= runs) {
    if (c.cancelled() > 0) return granq::v1::CANCELLED;
    if (c.failed() > 0) return granq::v1::FAILED;
    return granq::v1::SUCCEEDED;
  }
  if (c.running() > 0 || Ended(c) > 0) return granq::v1::RUNNING;
  return granq::v1::QUEUED;
}

std::vector<std::pair<std::string, std::string>> CoordinatesOf(
    const granq::v1::StudyPointStatus& point) {
  std::vector<std::pair<std::string, std::string>> coordinates;
  for (const auto& c : point.coordinates()) coordinates.emplace_back(c.field(), c.value());
  return coordinates;
}

}  // namespace

granq::v1::Study JobManager::WithProgress(granq::v1::Study study, bool per_point) const {
  const StudyProgress progress = store_->CountStudyRuns(study.id());
  *study.mutable_counts() = progress.total;
  study.set_state(StudyState(progress.total, study.runs()));
  if (Terminal(study.state()) && progress.last_end_unix_ns > 0) {
    *study.mutable_finish_time() = TimeUtil::NanosecondsToTimestamp(progress.last_end_unix_ns);
  }
  if (!per_point) {
    study.clear_point_status();
    return study;
  }
  for (auto& point : *study.mutable_point_status()) {
    const auto it = progress.per_point.find(point.point());
    if (it != progress.per_point.end()) *point.mutable_counts() = it->second;
  }
  return study;
}

Result<granq::v1::Study> JobManager::SubmitStudy(
    const granq::v1::StudySpec& submitted, const std::string& owner, const std::string& request_id,
    const std::function<bool(const std::string&)>& may_read) {
  if (!request_id.empty() && !ValidRequestId(request_id)) {
    return Status{StatusCode::kInvalidArgument,
                  "request_id: 1 to 64 characters of letters, digits, '.', '_', ':', '-' (a "
                  "UUID, say), or empty"};
  }
  std::vector<granq::FieldError> errors;
  granq::spec::StudyExpansion expansion = granq::spec::ExpandStudy(submitted, &errors);
  if (!errors.empty()) return Status{StatusCode::kInvalidArgument, granq::JoinMessages(errors)};
  const int64_t total_runs = expansion.runs();
  const int replicas = expansion.replicas;
  // The idempotency key: a retry of a submit that was stored returns that study.
  std::optional<SubmitKey> key;
  if (!request_id.empty()) {
    key = SubmitKey{request_id, Sha256Hex(submitted.SerializeAsString())};
    const auto earlier =
        EarlierSubmit(*key, "study", [&] { return store_->FindStudySubmit(owner, request_id); });
    if (!earlier.ok()) return earlier.status;
    if (earlier.value) return GetStudy(*earlier.value);
  }
  // The node's per-run quotas, point by point (a point's replicas differ only in their seed).
  {
    std::vector<std::string> over;
    for (const auto& point : expansion.points) {
      const auto& spec = point.spec;
      std::string where = "point " + std::to_string(point.index);
      if (!point.coordinates.empty()) where += " (" + point.Label() + ")";
      if (options_.max_particles > 0 && spec.particles() > options_.max_particles) {
        over.push_back(where + ": particles = " + std::to_string(spec.particles()) +
                       ": this node allows at most " + std::to_string(options_.max_particles) +
                       " per run");
      }
      if (options_.max_steps > 0 &&
          (!spec.stop().has_steps() || spec.stop().steps() > options_.max_steps)) {
        over.push_back(where + ": stop.steps" +
                       (spec.stop().has_steps() ? " = " + std::to_string(spec.stop().steps())
                                                : std::string(" (unset)")) +
                       ": this node allows at most " + std::to_string(options_.max_steps) +
                       " steps per run");
      }
    }
    if (!over.empty()) {
      std::string message;
      for (size_t k = 0; k < over.size() && k < 20; ++k)
        message.append(k ? "; " : "").append(over[k]);
      if (over.size() > 20) message.append("; ... (" + std::to_string(over.size() - 20) + " more)");
      return Status{StatusCode::kResourceExhausted, message};
    }
  }
  // Places in the owner's queue for every run of the study, held from the check until the runs
  // are queued or the submit fails: the study is admitted whole or not at all.
  {
    std::lock_guard lock(mutex_);
    const int64_t queued = static_cast<int64_t>(queue_.Count(owner)) + submitting_per_user_[owner];
    if (options_.max_queued_per_user > 0 && queued + total_runs > options_.max_queued_per_user) {
      if (submitting_per_user_[owner] == 0) submitting_per_user_.erase(owner);
      return Status{StatusCode::kResourceExhausted,
                    "user " + owner + " has " + std::to_string(queued) +
                        " queued runs and this study " + std::to_string(total_runs) + " more (" +
                        std::to_string(expansion.points.size()) + " points x " +
                        std::to_string(replicas) +
                        " replicas): " + std::to_string(queued + total_runs) +
                        " would be above the limit of this node (max queued runs per user " +
                        std::to_string(options_.max_queued_per_user) + "); no run was created"};
    }
    submitting_per_user_[owner] += static_cast<int>(total_runs);
  }
  QueuePlaces reservation{*this, owner, static_cast<int>(total_runs)};
  if (auto refused = StorageRefusal("; no run of the study was created")) return *refused;
  granq::v1::Study study;
  study.set_id(NewId('s'));
  study.set_owner(owner);
  *study.mutable_spec() = submitted;
  study.mutable_spec()->set_replicas(replicas);
  // Inline arrays of the base (up to 10^7 particles) are stored with each run, not again with
  // the study, which every GetStudy and listing parses.
  if (study.spec().base().has_initial()) {
    granq::v1::InitialState dropped;
    SwapInlineArrays(study.mutable_spec()->mutable_base()->mutable_initial(), &dropped);
  }
  *study.mutable_submit_time() = Now();
  study.set_points(static_cast<int32_t>(expansion.points.size()));
  study.set_replicas(replicas);
  study.set_runs(total_runs);
  std::vector<Run> runs;
  runs.reserve(static_cast<size_t>(total_runs));
  std::vector<Artifact> initials;
  std::vector<fs::path> written;  // initial files of fromRun runs, removed if the insert fails
  const auto remove_written = [&] {
    std::error_code ignored;
    for (const auto& dir : written) fs::remove_all(dir, ignored);
  };
  const auto storage_error = [&](const std::exception& e) {
    remove_written();
    if (auto reason = StorageFailure(e)) {
      Log(LogLevel::kWarning, "study submit by %s refused: %s", owner.c_str(), reason->c_str());
      return Status{StatusCode::kResourceExhausted, "cannot store the study: " + *reason};
    }
    Log(LogLevel::kError, "study submit by %s failed: %s", owner.c_str(), e.what());
    return Status{StatusCode::kInternal, "cannot store the study: " + RunError(e)};
  };
  for (auto& point : expansion.points) {
    auto* status = study.add_point_status();
    status->set_point(static_cast<int32_t>(point.index));
    for (const auto& [field, value] : point.coordinates) {
      auto* c = status->add_coordinates();
      c->set_field(field);
      c->set_value(value);
    }
    granq::v1::Resources point_resources;  // replicas differ in their seeds only
    for (int k = 0; k < replicas; ++k) {
      granq::v1::RunSpec basic = granq::spec::ReplicaSpec(point, k);
      granq::v1::InitialState arrays;
      if (basic.has_initial()) SwapInlineArrays(basic.mutable_initial(), &arrays);
      granq::v1::RunSpec spec = granq::spec::ApplyDefaults(basic);
      if (k == 0) {
        if (Status s =
                AdmitResources(&spec, *executor_, "point " + std::to_string(point.index) + ": ");
            !s.ok()) {
          remove_written();
          return s;
        }
        point_resources = spec.resources();
      } else {
        *spec.mutable_resources() = point_resources;
      }
      Run run;
      run.set_id(NewRunId());
      std::string initial_xyz;
      if (spec.initial().has_from_run()) {
        const auto source = store_->GetRun(spec.initial().from_run().run_id());
        if (source && !may_read(source->owner())) {
          remove_written();
          return Status{StatusCode::kPermissionDenied,
                        "point " + std::to_string(point.index) + ": initial.fromRun: run " +
                            source->id() + " belongs to another user"};
        }
        if (Status s = ResolveFromRun(*this, &spec, &initial_xyz); !s.ok()) {
          remove_written();
          s.message = "point " + std::to_string(point.index) + ": " + s.message;
          return s;
        }
        try {
          fs::create_directories(RunDir(run.id()));
          written.push_back(RunDir(run.id()));
          const fs::path file = RunDir(run.id()) / "initial.xyz";
          granq::WriteFileAtomically(file, initial_xyz);
          initials.push_back(Artifact{run.id(), "initial", 0, 0, 0.0, spec.particles(),
                                      fs::relative(file, options_.data_dir),
                                      static_cast<int64_t>(initial_xyz.size()),
                                      Sha256Hex(initial_xyz)});
        } catch (const std::exception& e) {
          return storage_error(e);
        }
      }
      if (HasInlineArrays(arrays)) SwapInlineArrays(&arrays, spec.mutable_initial());
      run.set_owner(owner);
      run.set_state(granq::v1::QUEUED);
      *run.mutable_submit_time() = study.submit_time();
      run.set_study_id(study.id());
      run.set_point(static_cast<int32_t>(point.index));
      run.set_replica(k);
      run.mutable_spec()->Swap(&spec);
      runs.push_back(std::move(run));
    }
  }
  expansion.points.clear();                          // every spec is in its runs now
  std::vector<std::pair<std::string, int>> run_ids;  // and their cores
  run_ids.reserve(runs.size());
  for (const auto& run : runs) run_ids.emplace_back(run.id(), RunCores(run.spec()));
  InsertOutcome outcome;
  try {
    outcome = store_->InsertStudy(study, std::move(runs), key ? &*key : nullptr, initials);
  } catch (const std::exception& e) {
    return storage_error(e);
  }
  if (!outcome.inserted) {
    // The same key was stored by a concurrent submit since we looked.
    remove_written();
    if (outcome.request_sha256 != key->request_sha256) {
      return Status{StatusCode::kInvalidArgument,
                    "request_id: '" + request_id + "' was used for study " + outcome.run_id +
                        " with a different study spec; use a new request_id for a new study"};
    }
    return GetStudy(outcome.run_id);
  }
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, cores] : run_ids) Enqueue(owner, id, cores, false);
    reservation.Release(true);
  }
  queue_changed_.notify_all();
  Log(LogLevel::kInfo, "study %s submitted by %s: \"%s\", %d points x %d replicas = %lld runs%s",
      study.id().c_str(), owner.c_str(), study.spec().name().c_str(), study.points(), replicas,
      static_cast<long long>(total_runs),
      request_id.empty() ? "" : (", request " + request_id).c_str());
  return WithProgress(std::move(study), true);
}

Result<granq::v1::Study> JobManager::GetStudy(const std::string& study_id) const {
  auto study = store_->GetStudy(study_id);
  if (!study) return StudyNotFound(study_id);
  return WithProgress(std::move(*study), true);
}

Result<std::string> JobManager::StudyOwner(const std::string& study_id) const {
  auto owner = store_->GetStudyOwner(study_id);
  if (!owner) return StudyNotFound(study_id);
  return *owner;
}

Result<granq::v1::ListStudiesResponse> JobManager::ListStudies(
    const granq::v1::ListStudiesRequest& request, const std::optional<std::string>& owner) const {
  if (request.page_size() < 0 || request.page_size() > 1000) {
    return Status{StatusCode::kInvalidArgument,
                  "page_size = " + std::to_string(request.page_size()) + ": must be in [0, 1000]"};
  }
  if (request.page_token().size() > 32) {
    return Status{StatusCode::kInvalidArgument,
                  "page_token: at most 32 characters (pass the next_page_token of the previous "
                  "page)"};
  }
  ListQuery query;
  query.owner = owner;
  query.page_size = request.page_size() == 0 ? 50 : request.page_size();
  query.page_token = request.page_token();
  granq::v1::ListStudiesResponse response;
  try {
    std::string next;
    for (auto& study : store_->ListStudies(query, &next)) {
      *response.add_studies() = WithProgress(std::move(study), false);
    }
    response.set_next_page_token(next);
  } catch (const StoreError& e) {
    if (e.sqlite_code() != 0) return Status{StatusCode::kInternal, RunError(e)};
    return Status{StatusCode::kInvalidArgument, e.what()};
  }
  return response;
}

Result<granq::v1::Study> JobManager::CancelStudy(const std::string& study_id,
                                                 const std::string& by) {
  if (!store_->GetStudyOwner(study_id)) return StudyNotFound(study_id);
  // Queued runs first, in the order the workers take them, so that a worker freed meanwhile
  // finds the runs it would start next already cancelled; then the running ones.
  auto runs = store_->StudyRuns(study_id);
  std::stable_partition(runs.begin(), runs.end(),
                        [](const Run& r) { return r.state() == granq::v1::QUEUED; });
  int cancelled = 0;
  for (auto it = runs.begin(); it != runs.end(); ++it) {
    if (Terminal(it->state())) continue;
    auto result = Cancel(it->id(), by);
    if (result.ok()) {
      ++cancelled;
    } else if (result.status.code != StatusCode::kFailedPrecondition) {
      return result.status;  // a store that cannot write: the rest stay as they are
    }
  }
  Log(LogLevel::kInfo, "study %s: %d unfinished run(s) cancelled by %s", study_id.c_str(),
      cancelled, by.c_str());
  return GetStudy(study_id);
}

granq::v1::StudyPointResults JobManager::RefreshPointResults(
    const std::string& study_id, const granq::v1::StudyPointStatus& point, int replicas_planned) {
  const auto runs = store_->StudyRuns(study_id, point.point());
  granq::v1::RunSpec spec;  // replica 0's, as stored: every default spelled out at submit
  std::vector<granq::report::ReplicaRun> succeeded;
  for (const auto& run : runs) {
    if (run.replica() == 0) spec = run.spec();
    if (run.state() != granq::v1::SUCCEEDED) continue;
    granq::report::ReplicaRun replica;
    replica.run_id = run.id();
    replica.replica = run.replica();
    for (const auto& sample : store_->ReadTelemetry(run.id(), 0, 0)) {
      replica.telemetry.push_back(granq::wire::FromProto(sample));
    }
    if (auto rdf = store_->GetRdf(run.id())) replica.rdf = granq::wire::FromProto(*rdf);
    succeeded.push_back(std::move(replica));
  }
  auto results = granq::report::PointResultsOf(point.point(), CoordinatesOf(point), spec,
                                               replicas_planned, succeeded);
  store_->PutStudyPointResults(study_id, static_cast<int>(succeeded.size()), results);
  return results;
}

Result<granq::v1::StudyResults> JobManager::GetStudyResults(const std::string& study_id) {
  auto stored_study = store_->GetStudy(study_id);
  if (!stored_study) return StudyNotFound(study_id);
  const granq::v1::Study study = WithProgress(std::move(*stored_study), true);
  std::map<int, StoredPointResults> stored;
  for (auto& results : store_->GetStudyPointResults(study_id)) {
    stored[results.point] = std::move(results);
  }
  granq::v1::StudyResults reply;
  reply.set_study_id(study_id);
  reply.set_state(study.state());
  for (const auto& point : study.point_status()) {
    const auto it = stored.find(point.point());
    if (it != stored.end() && it->second.succeeded == point.counts().succeeded()) {
      *reply.add_points() = std::move(it->second.results);
      continue;
    }
    try {
      *reply.add_points() = RefreshPointResults(study_id, point, study.replicas());
    } catch (const std::exception& e) {
      Log(LogLevel::kError, "study %s: results of point %d: %s", study_id.c_str(), point.point(),
          e.what());
      return Status{StatusCode::kInternal, "cannot compute the results of point " +
                                               std::to_string(point.point()) + ": " + RunError(e)};
    }
  }
  return reply;
}

}  // namespace granq::server
