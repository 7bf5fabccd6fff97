// wasm/src/blas_simd.cpp — the two BLAS routines Eigen calls for float products when
// built with EIGEN_USE_BLAS (sgemm_, sgemv_), as WebAssembly SIMD kernels. Eigen 3.4 has
// no WebAssembly SIMD packets and its SSE path does not build under Emscripten, so without
// these every GEMM of the networks would run Eigen's scalar kernels. Column-major, as
// BLAS; Eigen passes positive increments and 'N' / 'T' only (real floats).
#include <wasm_simd128.h>

#include <algorithm>
#include <vector>

namespace {

constexpr int MR = 8;    // rows of C per micro-tile (two f32x4)
constexpr int NR = 4;    // columns of C per micro-tile
constexpr int KC = 256;  // depth of one packed panel

bool transposed(const char* t) { return *t == 'T' || *t == 't' || *t == 'C' || *t == 'c'; }

// op(X)(i, j) of a column-major X with leading dimension ld.
float element(const float* x, int ld, bool trans, int i, int j) { return trans ? x[j + i * ld] : x[i + j * ld]; }

// C[0:rows, 0:cols] += alpha · Ap · Bp for one micro-tile: Ap is [kc][MR], Bp [kc][NR],
// zero-padded, so the loop is branch-free and only the write-back is clipped.
void micro_tile(int kc, const float* ap, const float* bp, float alpha, float* c, int ldc, int rows, int cols) {
  v128_t acc[NR][2];
  for (auto& column : acc) column[0] = column[1] = wasm_f32x4_splat(0.f);
  for (int p = 0; p < kc; ++p, ap += MR, bp += NR) {
    const v128_t a0 = wasm_v128_load(ap), a1 = wasm_v128_load(ap + 4);
    for (int j = 0; j < NR; ++j) {
      const v128_t b = wasm_f32x4_splat(bp[j]);
      acc[j][0] = wasm_f32x4_add(acc[j][0], wasm_f32x4_mul(a0, b));
      acc[j][1] = wasm_f32x4_add(acc[j][1], wasm_f32x4_mul(a1, b));
    }
  }
  alignas(16) float tile[NR][MR];
  for (int j = 0; j < NR; ++j) {
    wasm_v128_store(tile[j], acc[j][0]);
    wasm_v128_store(tile[j] + 4, acc[j][1]);
  }
  for (int j = 0; j < cols; ++j)
    for (int i = 0; i < rows; ++i) c[i + j * ldc] += alpha * tile[j][i];
}

}  // namespace

extern "C" {

// C = alpha · op(A) · op(B) + beta · C; op(A) is m × k, op(B) k × n.
int sgemm_(const char* transa, const char* transb, const int* m_, const int* n_, const int* k_, const float* alpha_, const float* a,
           const int* lda_, const float* b, const int* ldb_, const float* beta_, float* c, const int* ldc_) {
  const int m = *m_, n = *n_, k = *k_, lda = *lda_, ldb = *ldb_, ldc = *ldc_;
  const float alpha = *alpha_, beta = *beta_;
  const bool ta = transposed(transa), tb = transposed(transb);
  if (beta != 1.f)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < m; ++i) c[i + j * ldc] = beta == 0.f ? 0.f : beta * c[i + j * ldc];
  if (m <= 0 || n <= 0 || k <= 0 || alpha == 0.f) return 0;
  const int row_tiles = (m + MR - 1) / MR, column_tiles = (n + NR - 1) / NR;
  // Reused across calls; one pair per thread: the threaded build's pool runs GEMMs on
  // several threads at once (a plain global in the single-threaded build).
  thread_local std::vector<float> apack, bpack;
  apack.resize(size_t(row_tiles) * MR * KC);
  bpack.resize(size_t(column_tiles) * NR * KC);
  for (int pc = 0; pc < k; pc += KC) {
    const int kc = std::min(KC, k - pc);
    for (int t = 0; t < column_tiles; ++t)
      for (int p = 0; p < kc; ++p)
        for (int jj = 0; jj < NR; ++jj) {
          const int j = t * NR + jj;
          bpack[(size_t(t) * kc + p) * NR + jj] = j < n ? element(b, ldb, tb, pc + p, j) : 0.f;
        }
    for (int t = 0; t < row_tiles; ++t)
      for (int p = 0; p < kc; ++p)
        for (int ii = 0; ii < MR; ++ii) {
          const int i = t * MR + ii;
          apack[(size_t(t) * kc + p) * MR + ii] = i < m ? element(a, lda, ta, i, pc + p) : 0.f;
        }
    for (int tj = 0; tj < column_tiles; ++tj)
      for (int ti = 0; ti < row_tiles; ++ti)
        micro_tile(kc, &apack[size_t(ti) * kc * MR], &bpack[size_t(tj) * kc * NR], alpha, c + ti * MR + size_t(tj) * NR * ldc, ldc,
                   std::min(MR, m - ti * MR), std::min(NR, n - tj * NR));
  }
  return 0;
}

// y = alpha · op(A) · x + beta · y, A m × n.
int sgemv_(const char* trans, const int* m_, const int* n_, const float* alpha_, const float* a, const int* lda_, const float* x,
           const int* incx_, const float* beta_, float* y, const int* incy_) {
  const int m = *m_, n = *n_, lda = *lda_, incx = *incx_, incy = *incy_;
  const float alpha = *alpha_, beta = *beta_;
  const bool t = transposed(trans);
  const int xn = t ? m : n, yn = t ? n : m;
  // Contiguous copies, reused across calls like sgemm_'s panels: no allocation per call.
  thread_local std::vector<float> xs, ys;
  xs.resize(size_t(std::max(xn, 0)));
  ys.resize(size_t(std::max(yn, 0)));
  for (int i = 0; i < xn; ++i) xs[i] = x[size_t(i) * incx];
  for (int i = 0; i < yn; ++i) ys[i] = beta == 0.f ? 0.f : beta * y[size_t(i) * incy];
  if (alpha != 0.f) {
    if (t) {  // ys[j] += alpha · column j · x
      for (int j = 0; j < n; ++j) {
        const float* column = a + size_t(j) * lda;
        v128_t acc = wasm_f32x4_splat(0.f);
        int i = 0;
        for (; i + 4 <= m; i += 4) acc = wasm_f32x4_add(acc, wasm_f32x4_mul(wasm_v128_load(column + i), wasm_v128_load(&xs[i])));
        float sum = wasm_f32x4_extract_lane(acc, 0) + wasm_f32x4_extract_lane(acc, 1) + wasm_f32x4_extract_lane(acc, 2) +
                    wasm_f32x4_extract_lane(acc, 3);
        for (; i < m; ++i) sum += column[i] * xs[i];
        ys[j] += alpha * sum;
      }
    } else {  // ys += (alpha · x[j]) · column j
      for (int j = 0; j < n; ++j) {
        const float* column = a + size_t(j) * lda;
        const float s = alpha * xs[j];
        const v128_t sv = wasm_f32x4_splat(s);
        int i = 0;
        for (; i + 4 <= m; i += 4) wasm_v128_store(&ys[i], wasm_f32x4_add(wasm_v128_load(&ys[i]), wasm_f32x4_mul(sv, wasm_v128_load(column + i))));
        for (; i < m; ++i) ys[i] += s * column[i];
      }
    }
  }
  for (int i = 0; i < yn; ++i) y[size_t(i) * incy] = ys[i];
  return 0;
}

}  // extern "C"
