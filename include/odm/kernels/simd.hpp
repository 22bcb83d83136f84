// The few SIMD operations odm's hand-written kernels need, for the widest instruction set the
// translation unit is compiled for. Compile with -march=native (the presets do) to get AVX-512 or
// AVX2; without them the scalar fallback is correct but slow.
#pragma once

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

namespace odm::kernels {

template <class S>
struct Simd;  // Packet, lanes, zero, load, store, set1, fma, add

#if defined(__AVX512F__)
inline constexpr const char* kSimdName = "avx512";
inline constexpr int kSimdRegisters = 32;
template <>
struct Simd<float> {
  using Packet = __m512;
  static constexpr int lanes = 16;
  static Packet zero() { return _mm512_setzero_ps(); }
  static Packet load(const float* p) { return _mm512_loadu_ps(p); }
  static void store(float* p, Packet v) { _mm512_storeu_ps(p, v); }
  static Packet set1(float s) { return _mm512_set1_ps(s); }
  static Packet fma(Packet a, Packet b, Packet c) { return _mm512_fmadd_ps(a, b, c); }
  static Packet add(Packet a, Packet b) { return _mm512_add_ps(a, b); }
};
template <>
struct Simd<double> {
  using Packet = __m512d;
  static constexpr int lanes = 8;
  static Packet zero() { return _mm512_setzero_pd(); }
  static Packet load(const double* p) { return _mm512_loadu_pd(p); }
  static void store(double* p, Packet v) { _mm512_storeu_pd(p, v); }
  static Packet set1(double s) { return _mm512_set1_pd(s); }
  static Packet fma(Packet a, Packet b, Packet c) { return _mm512_fmadd_pd(a, b, c); }
  static Packet add(Packet a, Packet b) { return _mm512_add_pd(a, b); }
};
#elif defined(__AVX2__) && defined(__FMA__)
inline constexpr const char* kSimdName = "avx2";
inline constexpr int kSimdRegisters = 16;
template <>
struct Simd<float> {
  using Packet = __m256;
  static constexpr int lanes = 8;
  static Packet zero() { return _mm256_setzero_ps(); }
  static Packet load(const float* p) { return _mm256_loadu_ps(p); }
  static void store(float* p, Packet v) { _mm256_storeu_ps(p, v); }
  static Packet set1(float s) { return _mm256_set1_ps(s); }
  static Packet fma(Packet a, Packet b, Packet c) { return _mm256_fmadd_ps(a, b, c); }
  static Packet add(Packet a, Packet b) { return _mm256_add_ps(a, b); }
};
template <>
struct Simd<double> {
  using Packet = __m256d;
  static constexpr int lanes = 4;
  static Packet zero() { return _mm256_setzero_pd(); }
  static Packet load(const double* p) { return _mm256_loadu_pd(p); }
  static void store(double* p, Packet v) { _mm256_storeu_pd(p, v); }
  static Packet set1(double s) { return _mm256_set1_pd(s); }
  static Packet fma(Packet a, Packet b, Packet c) { return _mm256_fmadd_pd(a, b, c); }
  static Packet add(Packet a, Packet b) { return _mm256_add_pd(a, b); }
};
#else
inline constexpr const char* kSimdName = "scalar";
inline constexpr int kSimdRegisters = 16;
#endif

// Scalar fallback: used for every type when no vector ISA is enabled, and for types without a
// specialisation above.
template <class S>
struct Simd {
  using Packet = S;
  static constexpr int lanes = 1;
  static Packet zero() { return S(0); }
  static Packet load(const S* p) { return *p; }
  static void store(S* p, Packet v) { *p = v; }
  static Packet set1(S s) { return s; }
  static Packet fma(Packet a, Packet b, Packet c) { return a * b + c; }
  static Packet add(Packet a, Packet b) { return a + b; }
};

}  // namespace odm::kernels
