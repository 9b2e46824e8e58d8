#pragma once
// A binary built for x86-64-v3 (see CMakeLists.txt, SONOMAP_ARCH) dies with
// SIGILL on an older CPU; this turns that into one clear line at start-up.

#include <string>

namespace sonomap {

// Empty when this CPU runs what the build was compiled for, else the reason.
inline std::string CpuMismatch() {
#if defined(__x86_64__) && defined(__AVX2__)
  __builtin_cpu_init();
  if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma"))
    return "this build needs a CPU with AVX2 and FMA (x86-64-v3); rebuild with -DSONOMAP_ARCH=x86-64";
#endif
  return "";
}

}  // namespace sonomap
