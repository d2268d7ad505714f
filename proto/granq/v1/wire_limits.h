// Message size limits of the granq.v1 wire, shared by granqd and every client so that the two
// sides agree. A request may carry up to 64 MiB (a SubmitRun with about 2.7 x 10^6 particles of
// inline positions and velocities); a reply may carry that spec back (GetRun with view
// RUN_VIEW_FULL) plus the run's own fields, so the reply limit is one MiB larger.
#pragma once

namespace granq::v1 {

inline constexpr int kMaxRequestBytes = 64 << 20;
inline constexpr int kMaxReplyBytes = kMaxRequestBytes + (1 << 20);

}  // namespace granq::v1
