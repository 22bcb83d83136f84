// Row-major GEMM: C = op(A) op(B), or C += op(A) op(B).
//
// Why odm has its own: at ODM's shapes (1280x128 times 128x128) Eigen 3.4's product reaches about
// 150 GFLOP/s here and allocates its packing buffers on the heap on every call (a 512 KiB block,
// paid in fresh pages on this VM); OpenBLAS with AVX-512 reaches about 200. This kernel follows
// the GotoBLAS/BLIS scheme (pack a KC x NC block of B into NR-wide panels; a register-blocked
// MR x NR micro-kernel) but reads A in place instead of packing it: A's MR rows stream through L1
// and the pack costs more than it saves at these sizes. The pack buffer is one per thread and
// fixed in size, so a steady-state call allocates nothing. See docs/design/0003-own-gemm.md.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstring>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>

#include "odm/core/eigen.hpp"

#include "odm/core/error.hpp"
#include "odm/kernels/simd.hpp"
#include "odm/kernels/threads.hpp"

namespace odm::kernels {

enum class Trans : bool { no = false, yes = true };

template <class S>
struct GemmTile {
  static constexpr int lanes = Simd<S>::lanes;
  // 12 x 2 accumulators of 32 registers (AVX-512), 6 x 2 of 16 (AVX2); measured best in
  // benchmarks/bench_gemm.cpp among 6x64, 8x48, 12x32 and 14x32 for float on Zen 5.
  static constexpr int mr = kSimdRegisters >= 32 ? 12 : (lanes > 1 ? 6 : 4);
  static constexpr int nr = lanes > 1 ? 2 * lanes : 4;
  static constexpr Index kc = 256;
  static constexpr Index nc = 512;
};

namespace detail {

// One MR x NR tile: c = (accumulate ? c : 0) + sum_k a(:,k) b(k,:). a(i,k) = a[i*ras + k*cas];
// b holds kc rows of NR contiguous values, bs apart (NR for a packed panel, or B's own row stride
// when B is read in place). MR is a template argument so that the
// last rows of a matrix (M not a multiple of the tile) get a kernel of exactly their height.
template <class S, int MR>
inline void micro_kernel(Index kc, const S* __restrict a, Index ras, Index cas,
                         const S* __restrict b, Index bs, S* c, Index ldc, bool accumulate) {
  using V = Simd<S>;
  constexpr int NR = GemmTile<S>::nr, NV = NR / V::lanes;
  // The tile must live in registers: unroll the register loops fully, at any -O level.
  typename V::Packet acc[MR][NV];
#pragma GCC unroll 16
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int j = 0; j < NV; ++j) acc[i][j] = V::zero();
  for (Index k = 0; k < kc; ++k) {
    typename V::Packet bv[NV];
#pragma GCC unroll 4
    for (int j = 0; j < NV; ++j) bv[j] = V::load(b + k * bs + j * V::lanes);
#pragma GCC unroll 16
    for (int i = 0; i < MR; ++i) {
      const auto av = V::set1(a[i * ras + k * cas]);
#pragma GCC unroll 4
      for (int j = 0; j < NV; ++j) acc[i][j] = V::fma(av, bv[j], acc[i][j]);
    }
  }
#pragma GCC unroll 16
  for (int i = 0; i < MR; ++i)
#pragma GCC unroll 4
    for (int j = 0; j < NV; ++j) {
      S* p = c + i * ldc + j * V::lanes;
      V::store(p, accumulate ? V::add(V::load(p), acc[i][j]) : acc[i][j]);
    }
}

// The kernel for a tile of `rows` rows (1 .. MR).
template <class S>
using MicroKernel = void (*)(Index, const S*, Index, Index, const S*, Index, S*, Index, bool);
template <class S, int... R>
inline MicroKernel<S> kernel_for_rows(int rows, std::integer_sequence<int, R...>) {
  static constexpr MicroKernel<S> table[] = {&micro_kernel<S, R + 1>...};
  return table[rows - 1];
}
template <class S>
inline MicroKernel<S> kernel_for_rows(int rows) {
  return kernel_for_rows<S>(rows, std::make_integer_sequence<int, GemmTile<S>::mr>{});
}

#if defined(__AVX512F__)
// out[k * ldo + j] = in[j * ldi + k] for a 16 x 16 block of floats, in registers: three rounds
// of shuffles (pairs, quads, 128-bit lanes) instead of 256 scalar moves with strided stores.
inline void transpose_16x16(const float* in, Index ldi, float* out, Index ldo) {
  __m512 r[16], t[16];
  for (int j = 0; j < 16; ++j) r[j] = _mm512_loadu_ps(in + j * ldi);
  for (int j = 0; j < 16; j += 2) {
    t[j] = _mm512_unpacklo_ps(r[j], r[j + 1]);
    t[j + 1] = _mm512_unpackhi_ps(r[j], r[j + 1]);
  }
  for (int j = 0; j < 16; j += 4) {
    r[j] = _mm512_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(1, 0, 1, 0));
    r[j + 1] = _mm512_shuffle_ps(t[j], t[j + 2], _MM_SHUFFLE(3, 2, 3, 2));
    r[j + 2] = _mm512_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(1, 0, 1, 0));
    r[j + 3] = _mm512_shuffle_ps(t[j + 1], t[j + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int h = 0; h < 16; h += 8)
    for (int j = 0; j < 4; ++j) {
      t[h + j] = _mm512_shuffle_f32x4(r[h + j], r[h + j + 4], 0x88);
      t[h + j + 4] = _mm512_shuffle_f32x4(r[h + j], r[h + j + 4], 0xdd);
    }
  for (int j = 0; j < 8; ++j) {
    r[j] = _mm512_shuffle_f32x4(t[j], t[j + 8], 0x88);
    r[j + 8] = _mm512_shuffle_f32x4(t[j], t[j + 8], 0xdd);
  }
  for (int k = 0; k < 16; ++k) _mm512_storeu_ps(out + k * ldo, r[k]);
}
#endif

// Pack B(pc:pc+kc, jc:jc+nc) into panels of NR columns, zero-padded: panel p holds kc rows of NR.
template <class S>
inline void pack_b(Index kc, Index nc, const S* B, Index rbs, Index cbs, S* dst) {
  constexpr int NR = GemmTile<S>::nr;
  for (Index jr = 0; jr < nc; jr += NR) {
    const Index nr = std::min<Index>(NR, nc - jr);
    S* panel = dst + jr * kc;
    if (cbs == 1) {  // rows of B are contiguous: copy them (memcpy is vectorized at any -O)
      for (Index k = 0; k < kc; ++k) {
        std::memcpy(panel + k * NR, B + k * rbs + jr, sizeof(S) * std::size_t(nr));
        std::fill(panel + k * NR + nr, panel + (k + 1) * NR, S(0));
      }
    } else {  // columns of B are rows in memory: read each sequentially
      Index k0 = 0;
#if defined(__AVX512F__)
      if constexpr (std::is_same_v<S, float> && NR % 16 == 0) {
        if (rbs == 1 && nr == NR)  // whole 16 x 16 blocks through registers
          for (; k0 + 16 <= kc; k0 += 16)
            for (Index j = 0; j < NR; j += 16)
              transpose_16x16(B + (jr + j) * cbs + k0, cbs, panel + k0 * NR + j, NR);
      }
#endif
      for (Index j = 0; j < NR; ++j) {
        if (j < nr) {
          const S* src = B + (jr + j) * cbs;
          for (Index k = k0; k < kc; ++k) panel[k * NR + j] = src[k * rbs];
        } else {
          for (Index k = k0; k < kc; ++k) panel[k * NR + j] = S(0);
        }
      }
    }
  }
}

template <class S>
struct AlignedFree {
  void operator()(S* p) const { ::operator delete(p, std::align_val_t{64}); }
};

// The pack buffer of the calling thread: KC x NC scalars, allocated on the thread's first call.
template <class S>
inline S* pack_buffer() {
  constexpr Index size = GemmTile<S>::kc * (GemmTile<S>::nc + GemmTile<S>::nr);
  thread_local std::unique_ptr<S, AlignedFree<S>> buffer(
      static_cast<S*>(::operator new(sizeof(S) * size, std::align_val_t{64})));
  return buffer.get();
}

// C(i,j) (+)= sum_k A(i,k) B(k,j) as dot products: A(i,:) and B(:,j) contiguous in k.
template <class S>
inline void gemm_dots(Index M, Index N, Index K, const S* A, Index lda, const S* Bt, Index ldbt,
                      S* C, Index ldc, bool accumulate) {
  using Vec = Eigen::Map<const Eigen::Matrix<S, Eigen::Dynamic, 1>>;
  for (Index i = 0; i < M; ++i) {
    const Vec a(A + i * lda, K);
    for (Index j = 0; j < N; ++j) {
      const S d = a.dot(Vec(Bt + j * ldbt, K));
      C[i * ldc + j] = accumulate ? C[i * ldc + j] + d : d;
    }
  }
}

}  // namespace detail

// One thread's product; gemm() below splits large ones across the thread pool.
template <class S>
void gemm_serial(Index M, Index N, Index K, const S* A, Index lda, Trans ta, const S* B, Index ldb,
                 Trans tb, S* C, Index ldc, bool accumulate) {
  using Tile = GemmTile<S>;
  constexpr int MR = Tile::mr, NR = Tile::nr;
  if (M <= 0 || N <= 0) return;
  if (K <= 0) {
    if (!accumulate)
      for (Index i = 0; i < M; ++i) std::fill(C + i * ldc, C + i * ldc + N, S(0));
    return;
  }
  // Element strides: A(i,k) = A[i*ras + k*cas], B(k,j) = B[k*rbs + j*cbs].
  const Index ras = ta == Trans::no ? lda : 1, cas = ta == Trans::no ? 1 : lda;
  const Index rbs = tb == Trans::no ? ldb : 1, cbs = tb == Trans::no ? 1 : ldb;

  // Few rows or few columns: a padded register tile would mostly compute zeros, and packing B
  // would cost more than the product. Use dot products or row updates instead.
  const bool few_rows = M < MR / 2, few_cols = N < NR / 2;
  if (few_rows && tb == Trans::no) {  // C(i,:) += A(i,k) B(k,:), rows of B contiguous
    using Row = Eigen::Map<Eigen::Array<S, 1, Eigen::Dynamic>>;
    using ConstRow = Eigen::Map<const Eigen::Array<S, 1, Eigen::Dynamic>>;
    for (Index i = 0; i < M; ++i) {
      Row c(C + i * ldc, N);
      if (!accumulate) c.setZero();
      for (Index k = 0; k < K; ++k) c += A[i * ras + k * cas] * ConstRow(B + k * rbs, N);
    }
    return;
  }
  if (few_rows || few_cols) {  // dot products of rows of A with columns of B, copied if strided
    S* work = detail::pack_buffer<S>();
    constexpr Index work_size = Tile::kc * Tile::nc;
    const Index copy_b = tb == Trans::yes ? 0 : N * K, copy_a = ta == Trans::no ? 0 : K;
    if (copy_b + copy_a <= work_size) {
      const S* bt = B;
      Index ldbt = ldb;
      if (copy_b > 0) {
        for (Index j = 0; j < N; ++j)
          for (Index k = 0; k < K; ++k) work[j * K + k] = B[k * rbs + j * cbs];
        bt = work;
        ldbt = K;
      }
      S* arow = work + copy_b;
      for (Index i = 0; i < M; ++i) {
        const S* a = A + i * ras;
        if (copy_a > 0) {
          for (Index k = 0; k < K; ++k) arow[k] = A[i * ras + k * cas];
          a = arow;
        }
        detail::gemm_dots<S>(1, N, K, a, K, bt, ldbt, C + i * ldc, ldc, accumulate);
      }
      return;
    }
    // too large to copy: the blocked path below handles it
  }

  S* packed_b = detail::pack_buffer<S>();
  alignas(64) S tile[MR * NR];
  // With few rows and B's rows contiguous, packing B costs more than reading it in place: each
  // panel is read at most twice (M <= 2 MR). Only a last, narrower panel is packed (zero-padded).
  const bool direct_b = tb == Trans::no && M <= 2 * MR;
  for (Index jc = 0; jc < N; jc += Tile::nc) {
    const Index nc = std::min(Tile::nc, N - jc);
    for (Index pc = 0; pc < K; pc += Tile::kc) {
      const Index kc = std::min(Tile::kc, K - pc);
      const bool add = accumulate || pc > 0;
      const S* b_block = B + pc * rbs + jc * cbs;
      if (!direct_b) {
        detail::pack_b(kc, nc, b_block, rbs, cbs, packed_b);
      } else if (nc % NR != 0) {
        const Index last = nc - nc % NR;
        detail::pack_b(kc, nc - last, b_block + last * cbs, rbs, cbs, packed_b + last * kc);
      }
      for (Index ir = 0; ir < M; ir += MR) {
        const Index mr = std::min<Index>(MR, M - ir);
        const S* a = A + ir * ras + pc * cas;
        const detail::MicroKernel<S> tail = mr == MR ? nullptr : detail::kernel_for_rows<S>(int(mr));
        for (Index jr = 0; jr < nc; jr += NR) {
          const Index nr = std::min<Index>(NR, nc - jr);
          S* c = C + ir * ldc + jc + jr;
          S* out = nr == NR ? c : tile;  // last columns: compute a whole tile aside, keep nr
          const Index ldo = nr == NR ? ldc : NR;
          const bool add_out = nr == NR && add;
          const bool in_place = direct_b && nr == NR;
          const S* b = in_place ? b_block + jr : packed_b + jr * kc;
          const Index bs = in_place ? rbs : NR;
          if (!tail)
            detail::micro_kernel<S, MR>(kc, a, ras, cas, b, bs, out, ldo, add_out);
          else
            tail(kc, a, ras, cas, b, bs, out, ldo, add_out);
          if (nr < NR) {
            for (Index i = 0; i < mr; ++i)
              for (Index j = 0; j < nr; ++j)
                c[i * ldc + j] = add ? c[i * ldc + j] + tile[i * NR + j] : tile[i * NR + j];
          }
        }
      }
    }
  }
}

// C (M x N, leading dimension ldc) = op(A) op(B)   when accumulate is false (C is not read), or
// C += op(A) op(B) when accumulate is true. op(A) is M x K: A itself (M x K, lda) or, with
// Trans::yes, the transpose of a K x M matrix. Likewise op(B) is K x N. All storage row-major.
//
// With more than one thread (ODM_NUM_THREADS, set_num_threads) a product of at least
// kParallelFlops is cut into one block of rows (or of columns, when N > M) per thread. Every
// element is still summed over K in the same order, so the result does not depend on the count.
inline constexpr double kParallelFlops = 1e6;  // ~5 us on one core; a hand-off to a spinning worker costs well under 1 us

template <class S>
void gemm(Index M, Index N, Index K, const S* A, Index lda, Trans ta, const S* B, Index ldb,
          Trans tb, S* C, Index ldc, bool accumulate) {
  const int threads = num_threads();
  if (threads == 1 || 2.0 * double(M) * double(N) * double(K) < kParallelFlops) {
    gemm_serial(M, N, K, A, lda, ta, B, ldb, tb, C, ldc, accumulate);
    return;
  }
  const bool by_rows = M >= N;
  const Index extent = by_rows ? M : N;
  const Index quantum = by_rows ? GemmTile<S>::mr : GemmTile<S>::nr;  // whole register tiles
  const Index blocks = (extent + quantum - 1) / quantum;
  const int parts = int(std::min<Index>(threads, blocks));
  const Index ras = ta == Trans::no ? lda : 1, cbs = tb == Trans::no ? 1 : ldb;
  ThreadPool::global().run_strided(parts, parts, [&](Index p) {
    const Index lo = std::min(extent, blocks * p / parts * quantum);
    const Index hi = std::min(extent, blocks * (p + 1) / parts * quantum);
    if (hi <= lo) return;
    if (by_rows)
      gemm_serial(hi - lo, N, K, A + lo * ras, lda, ta, B, ldb, tb, C + lo * ldc, ldc, accumulate);
    else
      gemm_serial(M, hi - lo, K, A, lda, ta, B + lo * cbs, ldb, tb, C + lo, ldc, accumulate);
  });
}

}  // namespace odm::kernels
