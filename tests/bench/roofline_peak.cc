// The double-precision peak of one core at one x86-64 instruction-set level, for roofline_bench:
// compiled once per level (tests/bench/CMakeLists.txt) with GPS_PEAK_LEVEL naming the namespace
// and the -march of the level. Independent multiply-add chains — enough of them to cover the
// latency of both floating-point pipes — on the widest vectors of the level:
//   baseline (SSE2): 12 chains of acc = acc·m + a on 2 lanes, mulpd then addpd (no FMA),
//   x86-64-v3 (AVX2+FMA): 12 chains of vfmadd on 4 lanes,
//   x86-64-v4 (AVX-512): 24 chains of vfmadd on 8 lanes (32 registers).
// Each chain step is 2 flops per lane, so one loop iteration is chains·lanes·2 flops.
#include <immintrin.h>

#ifndef GPS_PEAK_LEVEL
#error "compiled by tests/bench/CMakeLists.txt with GPS_PEAK_LEVEL"
#endif

namespace gps::bench::GPS_PEAK_LEVEL {

#if defined(__AVX512F__)
using Vec = __m512d;
constexpr int kLanes = 8, kChains = 24;
inline Vec Set(double x) { return _mm512_set1_pd(x); }
inline Vec MulAdd(Vec acc, Vec m, Vec a) { return _mm512_fmadd_pd(acc, m, a); }
inline double Sum(Vec v) { return _mm512_reduce_add_pd(v); }
#elif defined(__FMA__)
using Vec = __m256d;
constexpr int kLanes = 4, kChains = 12;
inline Vec Set(double x) { return _mm256_set1_pd(x); }
inline Vec MulAdd(Vec acc, Vec m, Vec a) { return _mm256_fmadd_pd(acc, m, a); }
inline double Sum(Vec v) {
  alignas(32) double lanes[4];
  _mm256_store_pd(lanes, v);
  return lanes[0] + lanes[1] + lanes[2] + lanes[3];
}
#else
using Vec = __m128d;
constexpr int kLanes = 2, kChains = 12;
inline Vec Set(double x) { return _mm_set1_pd(x); }
inline Vec MulAdd(Vec acc, Vec m, Vec a) { return _mm_add_pd(_mm_mul_pd(acc, m), a); }
inline double Sum(Vec v) {
  alignas(16) double lanes[2];
  _mm_store_pd(lanes, v);
  return lanes[0] + lanes[1];
}
#endif

double FlopsPerIteration() { return 2.0 * kLanes * kChains; }

// Runs `iterations` loop iterations; returns a checksum so that nothing is optimised away. The
// chains converge to a / (1 − m) and stay normal numbers.
double MultiplyAddLoop(long iterations, double seed) {
  Vec acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = Set(seed + c);
  const Vec m = Set(0.999999), a = Set(1e-6);
  for (long i = 0; i < iterations; ++i) {
    for (int c = 0; c < kChains; ++c) acc[c] = MulAdd(acc[c], m, a);
  }
  double sum = 0.0;
  for (int c = 0; c < kChains; ++c) sum += Sum(acc[c]);
  return sum;
}

}  // namespace gps::bench::GPS_PEAK_LEVEL
