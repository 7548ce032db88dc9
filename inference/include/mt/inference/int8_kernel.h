// Which integer kernel the native int8 steps run (docs/runtime.md, "Native steps"): the
// matrix-vector products of every int8 layer (inference/src/int8_matrix.h) have one kernel
// per instruction set, each exact (the same int32 sums), chosen when the process starts.
#pragma once

#include <vector>

namespace mt::inference {

// The process starts on the best one the CPU reports (cpuid on x86, the auxiliary vector's
// HWCAP bits on arm64), or on the one the environment variable MT_INT8_KERNEL names
// ("portable", "avx2", "avx-vnni", "avx512-vnni", "dotprod", "i8mm") when the CPU has it
// (else the best: int8_kernel() says which runs).
enum class Int8Kernel {
  kPortable,    // a 16-bit loop the compiler vectorises for the build's target (SSE2, NEON)
  kAvx2,        // the same loop on AVX2: vpmaddwd, 16 multiply-adds per instruction
  kAvxVnni,     // vpdpbusd on 256 bits (AVX-VNNI): 32 multiply-adds per instruction
  kAvx512Vnni,  // vpdpbusd on 512 bits (AVX-512 VNNI): 64 multiply-adds per instruction
  kDotprod,     // arm64 sdot (ARMv8.2 dot product), u shifted to signed: 16 per instruction
  kI8mm,        // arm64 usdot (ARMv8.6 i8mm), unsigned by signed: 16 per instruction
};
const char* int8_kernel_name(Int8Kernel kernel);
std::vector<Int8Kernel> int8_kernels();  // the ones this CPU can run, the best last
Int8Kernel int8_kernel();                // the one apply_quantized uses now
// Process-wide, for the tests that compare them and for benchmarks; false (nothing changed)
// when the CPU cannot run `kernel`.
bool use_int8_kernel(Int8Kernel kernel);
void use_best_int8_kernel();

}  // namespace mt::inference
