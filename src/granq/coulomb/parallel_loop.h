// One loop of independent iterations, run either by a team of its own (an OpenMP parallel
// region of `team` threads) or as OpenMP tasks of an enclosing region (`tasks`: the caller is
// one thread of that region, e.g. inside `single`; the loop returns when every iteration is
// done, and while it waits its thread runs other queued tasks). Either way each iteration runs
// exactly once, on one thread, so a loop whose iterations write disjoint data gives the same
// result for any thread count or schedule. PppmCoulomb runs its real-space and mesh phases as
// tasks of one region so that the two share the threads without a fixed split.
#pragma once

#include <algorithm>

namespace granq {

enum class Schedule { kStatic, kDynamic };

// `min_per_task`: iterations worth at least a task (~10 us of work): fewer make the loop run
// inline in the calling task (tasks only), since task creation costs ~microseconds.
template <typename F>
void ParallelFor(bool tasks, int team, int count, Schedule schedule, F&& body,
                 int min_per_task = 1) {
  if (count <= 0) return;
  auto* f = &body;
  if (tasks) {
    // About four tasks per thread of the enclosing region: enough to balance, few enough that
    // task overhead stays small.
    const int task_count = std::clamp(count / std::max(min_per_task, 1), 1, 4 * team);
    if (task_count == 1) {
      for (int i = 0; i < count; ++i) (*f)(i);
      return;
    }
#pragma omp taskloop num_tasks(task_count) firstprivate(f)
    for (int i = 0; i < count; ++i) (*f)(i);
  } else if (schedule == Schedule::kDynamic) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(team) firstprivate(f)
    for (int i = 0; i < count; ++i) (*f)(i);
  } else {
#pragma omp parallel for schedule(static) num_threads(team) firstprivate(f)
    for (int i = 0; i < count; ++i) (*f)(i);
  }
}

}  // namespace granq
