// The instruction-set levels of the kernels compiled more than once (the PPPM particle-mesh
// kernels, the own FFTs, the Ewald reciprocal sums), and the choice among them at run time: the
// CPU's best level, or at most AVX2 for SimulationConfig::kernels = kPortable (what a node
// without AVX-512 runs). Each kernel computes the same IEEE operations in the same order at
// every level (no FMA contraction in the engine, fixed lane counts), so the level changes the
// speed, not the bits of a kernel; kPortable lets a test check that on an AVX-512 machine. (The
// level also picks the tuners' cost model, pppm_tuning.h, and with it possibly the parameters.)
//
// GRANQ_ISA_VARIANTS replaces GCC's target_clones, which picks the clone once at load time:
// the body (an always_inline function, so that each variant compiles it for its own level)
// becomes NAME##V4, NAME##V3 and NAME##Baseline, and NAME(PARAMS..., IsaLevel) calls one.
#pragma once

#include "granq/config.h"

namespace granq {

// x86-64 micro-architecture levels: baseline (SSE2), v3 (AVX2, FMA, BMI2, ...), v4 (v3 and
// AVX-512 F, BW, CD, DQ, VL).
enum class IsaLevel { kBaseline, kV3, kV4 };

// The highest level this CPU runs: what target_clones("arch=x86-64-v4", "arch=x86-64-v3",
// "default") dispatches to.
inline IsaLevel CpuIsaLevel() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("x86-64-v4")) return IsaLevel::kV4;
  if (__builtin_cpu_supports("x86-64-v3")) return IsaLevel::kV3;
  return IsaLevel::kBaseline;
}

// The level the kernels run at: the CPU's, below AVX-512 for Kernels::kPortable.
inline IsaLevel KernelIsaLevel(Kernels kernels) {
  const IsaLevel cpu = CpuIsaLevel();
  return kernels == Kernels::kPortable && cpu == IsaLevel::kV4 ? IsaLevel::kV3 : cpu;
}

}  // namespace granq

#define GRANQ_ISA_EXPAND(...) __VA_ARGS__
// RET NAME(PARAMS..., IsaLevel) calling NAME##V4, NAME##V3 or NAME##Baseline.
#define GRANQ_ISA_DISPATCH(RET, NAME, PARAMS, ARGS)          \
  RET NAME(GRANQ_ISA_EXPAND PARAMS, ::granq::IsaLevel isa) { \
    switch (isa) {                                           \
      case ::granq::IsaLevel::kV4:                           \
        return NAME##V4 ARGS;                                \
      case ::granq::IsaLevel::kV3:                           \
        return NAME##V3 ARGS;                                \
      default:                                               \
        return NAME##Baseline ARGS;                          \
    }                                                        \
  }
// RET NAME(PARAMS..., IsaLevel) calling BODY ARGS compiled for that level; PARAMS and ARGS in
// parentheses, e.g. GRANQ_ISA_VARIANTS(void, Spread, SpreadBody, (const Args& a, int n), (a, n)).
#define GRANQ_ISA_VARIANTS(RET, NAME, BODY, PARAMS, ARGS)                             \
  __attribute__((target("arch=x86-64-v4"))) RET NAME##V4 PARAMS { return BODY ARGS; } \
  __attribute__((target("arch=x86-64-v3"))) RET NAME##V3 PARAMS { return BODY ARGS; } \
  RET NAME##Baseline PARAMS { return BODY ARGS; }                                     \
  GRANQ_ISA_DISPATCH(RET, NAME, PARAMS, ARGS)
// The same with BODY a template on the vector width in doubles, BODY<W> ARGS at each level with
// W the width of one of its registers: 8 (AVX-512), 4 (AVX2), 2 (SSE2).
#define GRANQ_ISA_WIDTH_VARIANTS(RET, NAME, BODY, PARAMS, ARGS)                          \
  __attribute__((target("arch=x86-64-v4"))) RET NAME##V4 PARAMS { return BODY<8> ARGS; } \
  __attribute__((target("arch=x86-64-v3"))) RET NAME##V3 PARAMS { return BODY<4> ARGS; } \
  RET NAME##Baseline PARAMS { return BODY<2> ARGS; }                                     \
  GRANQ_ISA_DISPATCH(RET, NAME, PARAMS, ARGS)
