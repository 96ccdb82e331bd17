// SPEECHMESH_CPU_CLONES before a function builds it twice, for AVX2 and for the baseline x86-64, and picks
// one at load time by the CPU (GCC's target_clones). Both builds must do the same operations in the same
// order, so that they give the same bits: no -mfma contraction, no reassociation. No clones under
// ThreadSanitizer, whose runtime is not up yet when the loader runs the clones' resolver.
#pragma once

#if defined(__SANITIZE_THREAD__)
#define SPEECHMESH_CPU_CLONES
#else
#define SPEECHMESH_CPU_CLONES __attribute__((target_clones("avx2", "default")))
#endif
