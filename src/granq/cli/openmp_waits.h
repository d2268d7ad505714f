// How long an idle OpenMP thread of granq's programs spins before it sleeps
// (README.md, "Shared cores"). libgomp spins 300,000 times, about 3 ms, at every
// barrier by default. On a node where another process holds a core, the spinning thread burns
// the time slice its descheduled partner needs: a 2-thread run went 3x slower than alone.
// 300 spins keep the quiet speed within 10 % even at 0.1 ms per step and sleep soon under
// contention.
//
// libgomp reads GOMP_SPINCOUNT once, when it is loaded, before main(); and the C library
// restores the environment it was started with after any earlier hook. So a program started
// without OMP_WAIT_POLICY and GOMP_SPINCOUNT sets the default and executes itself again, once
// (the variable is then set). A user's OMP_WAIT_POLICY or GOMP_SPINCOUNT is left alone.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <cstring>

namespace granq {

inline constexpr char kOpenMpSpinCount[] = "300";

// First thing in main(): returns only when the spin count is in effect (or cannot be set).
inline void EnsureOpenMpWaits(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr || std::getenv("GOMP_SPINCOUNT") != nullptr) return;
  // Only when /proc/self/exe is this program: not when it was started through the dynamic
  // loader or under a tool such as valgrind (the tool would drop out).
  char self[4096];
  const ssize_t length = readlink("/proc/self/exe", self, sizeof self - 1);
  if (length <= 0 || argv == nullptr || argv[0] == nullptr) return;
  self[length] = '\0';
  const char* self_name = std::strrchr(self, '/');
  const char* arg_name = std::strrchr(argv[0], '/');
  if (std::strcmp(self_name != nullptr ? self_name + 1 : self,
                  arg_name != nullptr ? arg_name + 1 : argv[0]) != 0) {
    return;
  }
  if (setenv("GOMP_SPINCOUNT", kOpenMpSpinCount, 0) != 0) return;
  execv(self, argv);
  // Still here: no /proc. Run on with libgomp's default spin (the variable reaches children).
}

}  // namespace granq
