/* Ahead-of-time compiled twins of the numba kernels on the default describe and register path.
 *
 * Each function here reproduces one numba kernel operation for operation, in the same dtypes
 * (numba's promotions written out: a float32 combined with an int64 or a Python float is a
 * float64), so the two give the same bits; tests/test_native.py holds each to its numba kernel
 * and to the numpy definition beside it. Built by setup.py as mvdesc/_native_kernels*.so, a plain
 * shared library (no Python API: it is never imported, and builds without Python's headers),
 * and called through ctypes (mvdesc/_native.py), which releases the GIL for each call.
 *
 * Floating point: compiled with -ffp-contract=off (no fused multiply-add but the explicit fmaf
 * calls, where the numba kernel names one) and without -ffast-math, so vectorised loops give the
 * scalar code's IEEE results. The hot loops are cloned per instruction set (x86-64-v4 = AVX-512,
 * v3 = AVX2 + FMA, and the baseline) and the loader picks one at run time: the results do not
 * depend on which.
 *
 * The fixed-radius grid search at the end has no numba twin: it answers what scipy's cKDTree does
 * (tests/ops/test_radius_index.py holds it to the tree, boundaries included). The neighbour lists
 * after it (k nearest, all within a radius, the nearest with its index) order the points by
 * squared distance, then by index, so their answers do not depend on any tree's traversal
 * (tests/ops/test_neighbours.py holds them to a brute-force sort).
 *
 * Threads: none here. The renderer's images are independent, so the caller splits them among
 * its own threads (each call writes only its own images).
 */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__x86_64__) && defined(__GNUC__) && defined(__ELF__)
#define MV_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define MV_CLONES
#endif

#define MV_EXPORT __attribute__((visibility("default")))

/* The ABI version the Python side checks (bump on any signature change). */
MV_EXPORT int64_t mv_abi_version(void) { return 4; }

/* ---------------------------------------------------------------- sampling (ops/sampling_kernels.py) */

/* _keys_kernel: packed cell keys of float32 (f32 = 1) or float64 points (N, 3), floor(p / voxel)
 * in float64; cell (N, 3) int64 scratch. span (3,) receives the grid's extent; span[0] = -1 when a
 * cell index or the packed key is out of range (keys are then undefined). */
#define KEYS_BODY(T)                                                                              \
    int64_t lo[3] = {INT64_MAX, INT64_MAX, INT64_MAX}, hi[3] = {INT64_MIN, INT64_MIN, INT64_MIN}; \
    for (int64_t i = 0; i < n; i++) {                                                             \
        for (int a = 0; a < 3; a++) {                                                             \
            double f = floor((double)((const T *)pts)[3 * i + a] / voxel);                        \
            if (!(fabs(f) < max_cell)) {                                                          \
                span[0] = -1;                                                                     \
                return;                                                                           \
            }                                                                                     \
            int64_t c = (int64_t)f;                                                               \
            cell[3 * i + a] = c;                                                                  \
            if (c < lo[a]) lo[a] = c;                                                             \
            if (c > hi[a]) hi[a] = c;                                                             \
        }                                                                                         \
    }                                                                                             \
    for (int a = 0; a < 3; a++) span[a] = hi[a] - lo[a] + 1;                                      \
    if ((double)span[0] * (double)span[1] * (double)span[2] >= max_key) {                         \
        span[0] = -1;                                                                             \
        return;                                                                                   \
    }                                                                                             \
    for (int64_t i = 0; i < n; i++)                                                               \
        keys[i] = ((cell[3 * i] - lo[0]) * span[1] + (cell[3 * i + 1] - lo[1])) * span[2] + (cell[3 * i + 2] - lo[2]);

MV_CLONES
MV_EXPORT void mv_voxel_keys(const void *pts, int64_t f32, int64_t n, double voxel, double max_cell, double max_key,
                             int64_t *restrict cell, int64_t *restrict keys, int64_t *restrict span) {
    if (f32) {
        KEYS_BODY(float)
    } else {
        KEYS_BODY(double)
    }
}

/* _dense_cells_kernel, first half: number the occupied keys in [0, cells) in key order.
 * slot (cells,) int32 is -1 on entry; returns the number of occupied cells. */
MV_EXPORT int64_t mv_dense_slots(const int64_t *keys, int64_t n, int64_t cells, int32_t *slot) {
    for (int64_t i = 0; i < n; i++) slot[keys[i]] = 0;
    int64_t m = 0;
    for (int64_t k = 0; k < cells; k++)
        if (slot[k] == 0) slot[k] = (int32_t)m++;
    return m;
}

/* _dense_cells_kernel, second half: each point's cell and the points per cell (counts zeroed). */
MV_EXPORT void mv_dense_cells(const int64_t *keys, int64_t n, const int32_t *slot, int64_t *inverse, int64_t *counts) {
    for (int64_t i = 0; i < n; i++) {
        int64_t j = slot[keys[i]];
        inverse[i] = j;
        counts[j] += 1;
    }
}

/* ---------------------------------------------------------------- radii (ops/radii_kernels.py) */

/* _project_kernel: float64 projections (N,) of float32 / float64 points on a unit direction. */
MV_CLONES
MV_EXPORT void mv_project(const void *pts, int64_t f32, int64_t n, const double *d, double *out) {
    if (f32) {
        const float *p = (const float *)pts;
        for (int64_t i = 0; i < n; i++) out[i] = ((double)p[3 * i] * d[0] + (double)p[3 * i + 1] * d[1]) + (double)p[3 * i + 2] * d[2];
    } else {
        const double *p = (const double *)pts;
        for (int64_t i = 0; i < n; i++) out[i] = (p[3 * i] * d[0] + p[3 * i + 1] * d[1]) + p[3 * i + 2] * d[2];
    }
}

/* _nearest_other_kernel: for each position start[j] of order (the points sorted by key), the
 * distance to the nearest other point, scanning both ways while the key gap can still win. */
#define NEAREST_BODY(T)                                                                 \
    const T *pts = (const T *)pts_;                                                     \
    double slack = 0.0;                                                                 \
    for (int64_t i = 0; i < n; i++) {                                                   \
        double a = fabs(key[i]);                                                        \
        slack = a > slack ? a : slack;                                                  \
    }                                                                                   \
    slack *= 1e-12;                                                                     \
    for (int64_t j = 0; j < nq; j++) {                                                  \
        int64_t s = start[j], p = order[s];                                             \
        double x0 = (double)pts[3 * p], y0 = (double)pts[3 * p + 1], z0 = (double)pts[3 * p + 2]; \
        double k0 = key[p], best = INFINITY;                                            \
        for (int step = -1; step <= 1; step += 2) {                                     \
            int64_t i = s + step;                                                       \
            while (0 <= i && i < n && best > 0.0) {                                     \
                int64_t k = order[i];                                                   \
                double g = fabs(key[k] - k0) - slack;                                   \
                if (g > 0.0 && g * g > best) break;                                     \
                double dx = (double)pts[3 * k] - x0, dy = (double)pts[3 * k + 1] - y0;  \
                double dz = (double)pts[3 * k + 2] - z0;                                \
                double d = dx * dx + dy * dy + dz * dz;                                 \
                if (d < best) best = d;                                                 \
                i += step;                                                              \
            }                                                                           \
        }                                                                               \
        out[j] = sqrt(best);                                                            \
    }

MV_CLONES
MV_EXPORT void mv_nearest_other(const void *pts_, int64_t f32, const double *key, const int64_t *order, int64_t n,
                                const int64_t *start, int64_t nq, double *out) {
    if (f32) {
        NEAREST_BODY(float)
    } else {
        NEAREST_BODY(double)
    }
}

/* ---------------------------------------------------------------- SC2 (registration/sc2_kernels.py) */

/* compatibility_bits: bit-packed first-order compatibility (N, W) uint64, zeroed on entry, of
 * float32 correspondences; flag (N,) uint8 scratch. Lengths by the Gram expansion with fmaf. */
static inline void compat_row(const float *sx, const float *sy, const float *sz, const float *tx, const float *ty,
                       const float *tz, const float *ss, const float *ts, int64_t n, int64_t i, float compat,
                       uint8_t *flag) {
    const float zero = 0.0f;
    for (int64_t j = 0; j < n; j++) {
        float g = fmaf(sz[i], sz[j], fmaf(sy[i], sy[j], sx[i] * sx[j]));
        float h = fmaf(tz[i], tz[j], fmaf(ty[i], ty[j], tx[i] * tx[j]));
        float ds = (ss[i] + ss[j]) - (g + g);
        float dt = (ts[i] + ts[j]) - (h + h);
        ds = sqrtf(ds > zero ? ds : zero);
        dt = sqrtf(dt > zero ? dt : zero);
        flag[j] = fabsf(ds - dt) < compat;
    }
}

MV_CLONES
MV_EXPORT int64_t mv_compatibility_bits(const float *src, const float *tgt, int64_t n, float compat, uint64_t *out) {
    int64_t w = (n + 63) / 64;
    float *buf = (float *)malloc(sizeof(float) * 8 * (size_t)(n > 0 ? n : 1));
    uint8_t *flag = (uint8_t *)calloc((size_t)(64 * w > 0 ? 64 * w : 1), 1);
    if (!buf || !flag) {
        free(buf);
        free(flag);
        return -1;
    }
    float *sx = buf, *sy = buf + n, *sz = buf + 2 * n, *tx = buf + 3 * n, *ty = buf + 4 * n, *tz = buf + 5 * n;
    float *ss = buf + 6 * n, *ts = buf + 7 * n;
    for (int64_t i = 0; i < n; i++) {
        sx[i] = src[3 * i], sy[i] = src[3 * i + 1], sz[i] = src[3 * i + 2];
        tx[i] = tgt[3 * i], ty[i] = tgt[3 * i + 1], tz[i] = tgt[3 * i + 2];
    }
    for (int64_t i = 0; i < n; i++) {
        ss[i] = (sx[i] * sx[i] + sy[i] * sy[i]) + sz[i] * sz[i];
        ts[i] = (tx[i] * tx[i] + ty[i] * ty[i]) + tz[i] * tz[i];
    }
    for (int64_t i = 0; i < n; i++) {
        compat_row(sx, sy, sz, tx, ty, tz, ss, ts, n, i, compat, flag);
        flag[i] = 0;
        for (int64_t k = 0; k < w; k++) {
            uint64_t word = 0;
            for (int b = 0; b < 64; b++) word |= (uint64_t)flag[64 * k + b] << b;
            out[i * w + k] = word;
        }
    }
    free(buf);
    free(flag);
    return 0;
}

/* second_order_counts: out (N, ld) of uint16 (wide = 0) or uint32 (wide = 1), zeros on entry,
 * receives popcount(C_i & C_j) where C is 1; the upper triangle counted, then mirrored. */
static inline uint64_t and_popcount(const uint64_t *a, const uint64_t *b, int64_t w) {
    uint64_t c = 0;
    for (int64_t q = 0; q < w; q++) c += (uint64_t)__builtin_popcountll(a[q] & b[q]);
    return c;
}

MV_CLONES
MV_EXPORT void mv_second_order_counts(const uint64_t *bits, int64_t w, int64_t n, void *out, int64_t ld, int64_t wide) {
    uint16_t *o16 = (uint16_t *)out;
    uint32_t *o32 = (uint32_t *)out;
    for (int64_t i = 0; i < n; i++) {
        int64_t k0 = (i + 1) >> 6;
        for (int64_t k = k0; k < w; k++) {
            uint64_t word = bits[i * w + k];
            if (k == k0) word &= ~((((uint64_t)1) << ((i + 1) & 63)) - 1);
            while (word != 0) {
                int64_t j = 64 * k + __builtin_ctzll(word);
                uint64_t c = and_popcount(bits + i * w, bits + j * w, w);
                if (wide) o32[i * ld + j] = (uint32_t)c;
                else o16[i * ld + j] = (uint16_t)c;
                word &= word - 1;
            }
        }
    }
    for (int64_t i = 0; i < n; i++)
        for (int64_t j = 0; j < i; j++) {
            if (wide) o32[i * ld + j] = o32[j * ld + i];
            else o16[i * ld + j] = o16[j * ld + i];
        }
}

/* symmetric_matvec: w_i = sum_j m[j, i] * v[j] in increasing j, float64, m (N, ld) uint16 / uint32. */
static inline void axpy16(const uint16_t *row, double vj, double *out, int64_t n) {
    for (int64_t i = 0; i < n; i++) out[i] += (double)row[i] * vj;
}

static inline void axpy32(const uint32_t *row, double vj, double *out, int64_t n) {
    for (int64_t i = 0; i < n; i++) out[i] += (double)row[i] * vj;
}

MV_CLONES
MV_EXPORT void mv_symmetric_matvec(const void *m, int64_t ld, int64_t n, int64_t wide, const double *v, double *out) {
    for (int64_t i = 0; i < n; i++) out[i] = 0.0;
    for (int64_t j = 0; j < n; j++) {
        if (wide) axpy32((const uint32_t *)m + j * ld, v[j], out, n);
        else axpy16((const uint16_t *)m + j * ld, v[j], out, n);
    }
}

/* top_rows: per row of (S, N) float32, column first[s] then the k - 1 other columns of the
 * largest values, ties to the lower column -> out (S, k) int64; val (k,) float32 scratch. */
MV_EXPORT void mv_top_rows(const float *rows, int64_t s_count, int64_t n, const int64_t *first, int64_t k, int64_t *out) {
    float *val = (float *)malloc(sizeof(float) * (size_t)(k > 0 ? k : 1));
    if (!val) return;
    for (int64_t s = 0; s < s_count; s++) {
        int64_t *idx = out + s * k;
        const float *r = rows + s * n;
        idx[0] = first[s];
        val[0] = INFINITY;
        int64_t size = 1;
        for (int64_t j = 0; j < n; j++) {
            if (j == first[s]) continue;
            float x = r[j];
            if (size == k && !(x > val[k - 1])) continue;
            int64_t pos = size < k ? size : k - 1;
            while (pos > 1 && x > val[pos - 1]) {
                idx[pos] = idx[pos - 1];
                val[pos] = val[pos - 1];
                pos--;
            }
            idx[pos] = j;
            val[pos] = x;
            if (size < k) size++;
        }
    }
    free(val);
}

/* hypothesis_support: (H, N) uint8, correspondence n within distance of pose h (rot (H, 3, 3),
 * trans (H, 3) float32), in float32; cols (6, N) float32: the source then target coordinates. */
static inline void support_row(const float *r, const float *t, const float *x, const float *y, const float *z,
                        const float *u, const float *v, const float *w, int64_t n, float distance, uint8_t *out) {
    for (int64_t i = 0; i < n; i++) {
        float dx = (((r[0] * x[i] + r[1] * y[i]) + r[2] * z[i]) + t[0]) - u[i];
        float dy = (((r[3] * x[i] + r[4] * y[i]) + r[5] * z[i]) + t[1]) - v[i];
        float dz = (((r[6] * x[i] + r[7] * y[i]) + r[8] * z[i]) + t[2]) - w[i];
        out[i] = sqrtf((dx * dx + dy * dy) + dz * dz) < distance;
    }
}

MV_CLONES
MV_EXPORT void mv_hypothesis_support(const float *rot, const float *trans, int64_t h_count, const float *cols, int64_t n,
                                     float distance, uint8_t *out) {
    for (int64_t h = 0; h < h_count; h++)
        support_row(rot + 9 * h, trans + 3 * h, cols, cols + n, cols + 2 * n, cols + 3 * n, cols + 4 * n, cols + 5 * n, n,
                    distance, out + h * n);
}

/* ---------------------------------------------------------------- renderer (render/compiled.py) */

/* The culled renderer's numeric settings (render/constants.py), passed in so that one module
 * holds them: the Python side checks their count. */
typedef struct {
    double plane_margin, z_margin, screen_margin, span_margin, small_disc, quad_disc;
    int64_t tile, chunk;
} RenderSettings;

typedef struct {
    double key;
    int64_t cell;
} KeyCell;

static int keycell_less(const void *a, const void *b) {
    const KeyCell *x = (const KeyCell *)a, *y = (const KeyCell *)b;
    if (x->key < y->key) return -1;
    if (x->key > y->key) return 1;
    return (x->cell > y->cell) - (x->cell < y->cell);
}

/* _linear_range: min and max of a . (x, 1) over the box lo..hi, and its magnitude bound. */
static inline void linear_range(const double *a, const double *lo, const double *hi, double *vmin, double *vmax, double *mag) {
    double mid = a[3], rad = 0.0, m = fabs(a[3]);
    for (int i = 0; i < 3; i++) {
        double c = 0.5 * (lo[i] + hi[i]);
        double h = 0.5 * (hi[i] - lo[i]);
        mid += a[i] * c;
        rad += fabs(a[i]) * h;
        double al = fabs(lo[i]), ah = fabs(hi[i]);
        m += fabs(a[i]) * (al > ah ? al : ah);
    }
    *vmin = mid - rad;
    *vmax = mid + rad;
    *mag = m;
}

/* _project_cell: points b0..b1 projected with the float32 MVP a into NDC x, y, z and disc radius
 * (-1 where a point test rejects it); branch-free, so it vectorises. */
static inline void project_cell(const float *restrict a, const float *restrict xs, const float *restrict ys,
                                const float *restrict zs, const float *restrict radii, int64_t b0, int64_t b1,
                                const float *restrict consts, float *restrict xo, float *restrict yo, float *restrict zo,
                                float *restrict ro) {
    const float zero = consts[0], one = consts[1], half = consts[2], two = consts[3], eps_w = consts[4], eps_r = consts[5];
    const float c1 = consts[6], c2 = consts[7], c3 = consts[8], tanh_ = consts[9];
    const float a00 = a[0], a01 = a[1], a02 = a[2], a03 = a[3], a10 = a[4], a11 = a[5], a12 = a[6], a13 = a[7];
    const float a20 = a[8], a21 = a[9], a22 = a[10], a23 = a[11], a30 = a[12], a31 = a[13], a32 = a[14], a33 = a[15];
    for (int64_t i = 0; i < b1 - b0; i++) {
        int64_t n = b0 + i;
        float x = xs[n], y = ys[n], z = zs[n], rw = radii[n];
        float cw = ((a30 * x + a31 * y) + a32 * z) + a33;
        float xn = ((((a00 * x + a01 * y) + a02 * z) + a03) / cw + one) * half;
        float yn = ((((a10 * x + a11 * y) + a12 * z) + a13) / cw + one) * half;
        float zn = ((((a20 * x + a21 * y) + a22 * z) + a23) / cw + one) * half;
        float depth = c1 / (c2 - (two * zn - one) * c3);
        float rn = rw / (tanh_ * depth);
        int ok = (rw >= eps_r) & (fabsf(cw) >= eps_w) & (xn >= zero) & (xn <= one) & (yn >= zero) & (yn <= one) &
                 (zn >= zero) & (zn <= one);
        xo[i] = xn;
        yo[i] = yn;
        zo[i] = zn;
        ro[i] = ok ? rn : -one;
    }
}

static inline int64_t imin(int64_t a, int64_t b) { return a < b ? a : b; }
static inline int64_t imax(int64_t a, int64_t b) { return a > b ? a : b; }

/* _splat: a disc of any size, rows' chords widened by a pixel (the exact test decides). */
static inline void splat_large(float *zb, int64_t s, float xn, float yn, float zn, float rn, const float *centres) {
    float rr = rn * rn;
    int64_t px0 = imax((int64_t)floor((double)(xn - rn) * (double)s), 0);
    int64_t px1 = imin((int64_t)ceil((double)(xn + rn) * (double)s), s - 1);
    int64_t py0 = imax((int64_t)floor((double)(yn - rn) * (double)s), 0);
    int64_t py1 = imin((int64_t)ceil((double)(yn + rn) * (double)s), s - 1);
    double inv = (double)s - 1.0;
    for (int64_t py = py0; py <= py1; py++) {
        float dy = yn - centres[py];
        float dy2 = dy * dy;
        if (dy2 > rr) continue;
        float diff = rr - dy2;
        double half = sqrt(diff > 0.0f ? (double)diff : 0.0);
        int64_t a = imax(px0, (int64_t)floor(((double)xn - half) * inv) - 1);
        int64_t b = imin(px1, (int64_t)ceil(((double)xn + half) * inv) + 1);
        float *row = zb + py * s;
        for (int64_t px = a; px <= b; px++) {
            float dx = xn - centres[px];
            if (dx * dx + dy2 <= rr && zn < row[px]) row[px] = zn;
        }
    }
}

/* _keep_nearer: zn where the disc covers the pixel and is nearer than z, else z, as a bit select
 * (a branch here is mispredicted about half the time: coverage of the 2 x 2 pixels is a coin toss). */
static inline float keep_nearer(float z, float zn, int covered) {
    uint32_t take = (uint32_t)0 - (uint32_t)(covered & (zn < z)), a, b;
    memcpy(&a, &zn, 4);
    memcpy(&b, &z, 4);
    a = (a & take) | (b & ~take);
    memcpy(&z, &a, 4);
    return z;
}

/* _splat_quad over a chunk: each disc under QUAD_DISC pixels z-tests the 2 x 2 pixels around its
 * centre (branch-free selects); the larger ones are listed in rest for the caller. box (4,) holds
 * the union of the windows drawn (x0, x1, y0, y1) and is updated. Returns the number listed. */
static inline int64_t splat_quads(float *restrict zb, int64_t s, const float *restrict xo, const float *restrict yo,
                                  const float *restrict zo, const float *restrict ro, int64_t cnt,
                                  const float *restrict centres, double sm1, double quad, double s1, uint64_t top,
                                  float zero, int64_t *restrict rest, int64_t *restrict box) {
    int64_t nrest = 0, bx0 = box[0], bx1 = box[1], by0 = box[2], by1 = box[3];
    for (int64_t i = 0; i < cnt; i++) {
        float rn = ro[i];
        if (!(rn >= zero)) continue;
        if (!((double)rn * sm1 < quad)) {
            rest[nrest++] = i;
            continue;
        }
        float xn = xo[i], yn = yo[i], zn = zo[i];
        uint64_t x0 = (uint64_t)((double)xn * s1), y0 = (uint64_t)((double)yn * s1);
        uint64_t x1 = x0 + 1 < top ? x0 + 1 : top, y1 = y0 + 1 < top ? y0 + 1 : top;
        float rr = rn * rn;
        float dxa = xn - centres[x0], dxb = xn - centres[x1];
        float dxa2 = dxa * dxa, dxb2 = dxb * dxb;
        float dya = yn - centres[y0], dyb = yn - centres[y1];
        float dya2 = dya * dya, dyb2 = dyb * dyb;
        float *ra = zb + (int64_t)y0 * s, *rb = zb + (int64_t)y1 * s;
        /* row y0 then row y1 (the same row twice at the top edge: idempotent), as numba's unrolled loop */
        ra[x0] = keep_nearer(ra[x0], zn, dxa2 + dya2 <= rr);
        ra[x1] = keep_nearer(ra[x1], zn, dxb2 + dya2 <= rr);
        rb[x0] = keep_nearer(rb[x0], zn, dxa2 + dyb2 <= rr);
        rb[x1] = keep_nearer(rb[x1], zn, dxb2 + dyb2 <= rr);
        bx0 = imin(bx0, (int64_t)x0), bx1 = imax(bx1, (int64_t)x1);
        by0 = imin(by0, (int64_t)y0), by1 = imax(by1, (int64_t)y1);
    }
    box[0] = bx0, box[1] = bx1, box[2] = by0, box[3] = by1;
    return nrest;
}

/* The culled renderer (_render_culled_kernel) of images m0..m1 of mvp (M, 4, 4) float32: their
 * z-buffers into zbuf (M, S, S) (all 1 on entry), depth images into images (M, S, S), the counts
 * of cells in the frustum and drawn into visited (M, 2). Returns 0, or -1 when out of memory. */
MV_CLONES
MV_EXPORT int64_t mv_render_culled(const float *xs, const float *ys, const float *zs, const float *radii, const int64_t *start,
                                   const double *clo, const double *chi, const double *crmax, int64_t n_cells, const float *mvp,
                                   int64_t m0, int64_t m1, const float *consts, const float *centres, int64_t s, float *zbuf,
                                   float *images, int64_t *visited, const RenderSettings *cfg) {
    const float zero = consts[0], one = consts[1], two = consts[3], eps_r = consts[5];
    const float c1 = consts[6], c2 = consts[7], c3 = consts[8], tanh_ = consts[9];
    const int64_t tile = cfg->tile, chunk = cfg->chunk;
    const int64_t nt = (s + tile - 1) / tile;
    const double f_near = (double)c1 / (double)(c2 + c3);
    const double sm1 = (double)zero + (double)(s - 1);
    const double small = (double)zero + cfg->small_disc;
    const double margin = (double)zero + cfg->span_margin;
    const double quad = (double)zero + cfg->quad_disc;
    const double s1 = (double)(s - 1);
    const uint64_t top = (uint64_t)(s - 1);
    KeyCell *kc = (KeyCell *)malloc(sizeof(KeyCell) * (size_t)(n_cells > 0 ? n_cells : 1));
    float *proj = (float *)malloc(sizeof(float) * 4 * (size_t)chunk);
    int64_t *rest = (int64_t *)malloc(sizeof(int64_t) * (size_t)chunk);
    double *tmax = (double *)malloc(sizeof(double) * (size_t)(nt * nt));
    uint8_t *dirty = (uint8_t *)malloc((size_t)(nt * nt));
    if (!kc || !proj || !rest || !tmax || !dirty) {
        free(kc), free(proj), free(rest), free(tmax), free(dirty);
        return -1;
    }
    float *xo = proj, *yo = proj + chunk, *zo = proj + 2 * chunk, *ro = proj + 3 * chunk;
    for (int64_t m = m0; m < m1; m++) {
        float *zb = zbuf + m * s * s;
        const float *a32 = mvp + 16 * m;
        double a[16], planes[24];
        for (int i = 0; i < 16; i++) a[i] = (double)a32[i];
        for (int j = 0; j < 4; j++) {
            planes[0 + j] = a[12 + j] + a[0 + j];
            planes[4 + j] = a[12 + j] - a[0 + j];
            planes[8 + j] = a[12 + j] + a[4 + j];
            planes[12 + j] = a[12 + j] - a[4 + j];
            planes[16 + j] = a[12 + j] + a[8 + j];
            planes[20 + j] = a[12 + j] - a[8 + j];
        }
        int64_t count = 0;
        for (int64_t c = 0; c < n_cells; c++) {
            if (!(crmax[c] >= (double)eps_r)) continue;
            const double *lo = clo + 3 * c, *hi = chi + 3 * c;
            double wmin, wmax, wmag;
            linear_range(a + 12, lo, hi, &wmin, &wmax, &wmag);
            double tol_w = cfg->plane_margin * (1.0 + wmag);
            int front_out = wmax < -tol_w, back_out = wmin > tol_w;
            for (int q = 0; q < 6; q++) {
                if (front_out && back_out) break;
                double vmin, vmax, mag;
                linear_range(planes + 4 * q, lo, hi, &vmin, &vmax, &mag);
                double tol = cfg->plane_margin * (1.0 + mag);
                if (vmax < -tol) front_out = 1;
                if (vmin > tol) back_out = 1;
            }
            if (!(front_out && back_out)) {
                kc[count].key = wmin;
                kc[count].cell = c;
                count++;
            }
        }
        /* nearest first; any order gives the same images (a pixel keeps the minimum z) */
        qsort(kc, (size_t)count, sizeof(KeyCell), keycell_less);
        for (int64_t t = 0; t < nt * nt; t++) tmax[t] = 1.0, dirty[t] = 0;
        int64_t drawn = 0;
        for (int64_t oi = 0; oi < count; oi++) {
            int64_t c = kc[oi].cell;
            const double *lo = clo + 3 * c, *hi = chi + 3 * c;
            double wmin, wmax, mag;
            linear_range(a + 12, lo, hi, &wmin, &wmax, &mag);
            if (wmin > 1e-3) { /* cell-level z test: only when the whole box lies in front of the camera */
                double xmin = 1e30, xmax = -1e30, ymin = 1e30, ymax = -1e30, zmin = 1e30;
                for (int corner = 0; corner < 8; corner++) {
                    double px_ = (corner & 1) == 0 ? lo[0] : hi[0];
                    double py_ = (corner & 2) == 0 ? lo[1] : hi[1];
                    double pz_ = (corner & 4) == 0 ? lo[2] : hi[2];
                    double cw = ((a[12] * px_ + a[13] * py_) + a[14] * pz_) + a[15];
                    double xn = ((((a[0] * px_ + a[1] * py_) + a[2] * pz_) + a[3]) / cw + 1.0) * 0.5;
                    double yn = ((((a[4] * px_ + a[5] * py_) + a[6] * pz_) + a[7]) / cw + 1.0) * 0.5;
                    double zn = ((((a[8] * px_ + a[9] * py_) + a[10] * pz_) + a[11]) / cw + 1.0) * 0.5;
                    xmin = xn < xmin ? xn : xmin;
                    xmax = xn > xmax ? xn : xmax;
                    ymin = yn < ymin ? yn : ymin;
                    ymax = yn > ymax ? yn : ymax;
                    zmin = zn < zmin ? zn : zmin;
                }
                double zlow = zmin - cfg->z_margin;
                double dmin = (double)c1 / ((double)c2 - (2.0 * (zlow > 0.0 ? zlow : 0.0) - 1.0) * (double)c3);
                dmin = dmin > f_near ? dmin : f_near;
                double rs = crmax[c] / ((double)tanh_ * dmin) * (1.0 + 1e-4) + cfg->screen_margin;
                int64_t px0 = imax((int64_t)floor(((xmin > 0.0 ? xmin : 0.0) - rs) * (double)s), 0);
                int64_t px1 = imin((int64_t)ceil(((xmax < 1.0 ? xmax : 1.0) + rs) * (double)s), s - 1);
                int64_t py0 = imax((int64_t)floor(((ymin > 0.0 ? ymin : 0.0) - rs) * (double)s), 0);
                int64_t py1 = imin((int64_t)ceil(((ymax < 1.0 ? ymax : 1.0) + rs) * (double)s), s - 1);
                if (px0 > px1 || py0 > py1) continue;
                int hidden = 1;
                for (int64_t ty = py0 / tile; ty <= py1 / tile && hidden; ty++) {
                    for (int64_t tx = px0 / tile; tx <= px1 / tile; tx++) {
                        /* tmax stays an upper bound as the z-buffer only decreases: recompute a
                           tile's maximum only when a stale one is too high */
                        int64_t t = ty * nt + tx;
                        if (tmax[t] > zlow && dirty[t]) {
                            double mx = 0.0;
                            for (int64_t yy = ty * tile; yy < imin(ty * tile + tile, s); yy++)
                                for (int64_t xx = tx * tile; xx < imin(tx * tile + tile, s); xx++) {
                                    double v = (double)zb[yy * s + xx];
                                    if (v > mx) mx = v;
                                }
                            tmax[t] = mx;
                            dirty[t] = 0;
                        }
                        if (tmax[t] > zlow) {
                            hidden = 0;
                            break;
                        }
                    }
                }
                if (hidden) continue;
            }
            drawn++;
            int64_t box[4] = {s, -1, s, -1}; /* the union of the drawn discs' pixel windows: x0, x1, y0, y1 */
            for (int64_t b0 = start[c]; b0 < start[c + 1]; b0 += chunk) {
                int64_t b1 = imin(b0 + chunk, start[c + 1]);
                project_cell(a32, xs, ys, zs, radii, b0, b1, consts, xo, yo, zo, ro);
                int64_t nrest = splat_quads(zb, s, xo, yo, zo, ro, b1 - b0, centres, sm1, quad, s1, top, zero, rest, box);
                for (int64_t j = 0; j < nrest; j++) {
                    int64_t i = rest[j];
                    float rn = ro[i], xn = xo[i], yn = yo[i], zn = zo[i];
                    int64_t x0, x1, y0, y1;
                    if ((double)rn * sm1 <= small) { /* _splat_small: the pixels of the disc's span */
                        x0 = (int64_t)ceil((double)(xn - rn) * sm1 - margin);
                        x1 = (int64_t)floor((double)(xn + rn) * sm1 + margin);
                        y0 = (int64_t)ceil((double)(yn - rn) * sm1 - margin);
                        y1 = (int64_t)floor((double)(yn + rn) * sm1 + margin);
                        x0 = imax(x0, 0), x1 = imin(x1, s - 1), y0 = imax(y0, 0), y1 = imin(y1, s - 1);
                        float rr = rn * rn;
                        for (int64_t py = y0; py <= y1; py++) {
                            float dy = yn - centres[py];
                            float dy2 = dy * dy;
                            if (dy2 > rr) continue;
                            float *row = zb + py * s;
                            for (int64_t px = x0; px <= x1; px++) {
                                float dx = xn - centres[px];
                                if (dx * dx + dy2 <= rr && zn < row[px]) row[px] = zn;
                            }
                        }
                    } else {
                        splat_large(zb, s, xn, yn, zn, rn, centres);
                        x0 = imax((int64_t)floor((double)(xn - rn) * (double)s), 0);
                        x1 = imin((int64_t)ceil((double)(xn + rn) * (double)s), s - 1);
                        y0 = imax((int64_t)floor((double)(yn - rn) * (double)s), 0);
                        y1 = imin((int64_t)ceil((double)(yn + rn) * (double)s), s - 1);
                    }
                    box[0] = imin(box[0], x0), box[1] = imax(box[1], x1), box[2] = imin(box[2], y0), box[3] = imax(box[3], y1);
                }
            }
            if (box[3] >= box[2] && box[1] >= box[0]) /* those tiles may have lost their maximum */
                for (int64_t ty = box[2] / tile; ty <= box[3] / tile; ty++)
                    for (int64_t tx = box[0] / tile; tx <= box[1] / tile; tx++) dirty[ty * nt + tx] = 1;
        }
        /* _depth_image: the z-buffer as depth, row S-1-py */
        float *image = images + m * s * s;
        for (int64_t py = 0; py < s; py++) {
            const float *src = zb + py * s;
            float *dst = image + (s - 1 - py) * s;
            for (int64_t px = 0; px < s; px++) {
                float z = src[px];
                dst[px] = z < one ? c1 / (c2 - (two * z - one) * c3) : zero;
            }
        }
        visited[2 * m] = count;
        visited[2 * m + 1] = drawn;
    }
    free(kc), free(proj), free(rest), free(tmax), free(dirty);
    return 0;
}

/* ---------------------------------------------------------------- fixed-radius search (ops/neighbours.py) */

/* ops.neighbours.CellGrid's buckets: the points in cell order (x, y, z (n,) float64 each), their
 * sorted cell keys (n,) and original indices (n,), the grid's corner lo (3,) and cell h (m), the
 * last cell along each axis top (3,), and the key packing's span (3,) and pad (cells of room
 * around the grid: a key is ((cx + pad) span1 + cy + pad) span2 + cz + pad, so the cells along z
 * are consecutive keys). */
typedef struct {
    const double *x, *y, *z;
    const int64_t *keys, *order;
    int64_t n;
    const double *lo;
    double h;
    const int64_t *top, *span;
    int64_t pad;
    const int64_t *cols; /* NULL, or per (x, y) column of cells, (cx + pad) span1 + cy + pad: the first
                            position in cell order of a key in that column or after it ((span0 span1 + 1,)) */
} Grid;

static inline int64_t lower_bound(const int64_t *a, int64_t lo, int64_t hi, int64_t key) {
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (a[mid] < key) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

/* The first position in cell order of a key >= key, key being in column (cx, cy) (indices within
 * the padded grid). */
static inline int64_t grid_find(const Grid *g, int64_t cx, int64_t cy, int64_t key) {
    if (g->cols) {
        int64_t c = (cx + g->pad) * g->span[1] + cy + g->pad;
        return lower_bound(g->keys, g->cols[c], g->cols[c + 1], key);
    }
    return lower_bound(g->keys, 0, g->n, key);
}

/* The cell of a point (floor((q - lo) / h) per axis, as CellGrid computes it); 0 when it lies more
 * than reach cells outside the grid (then no point is within reach cells of it) or is not finite. */
static inline int grid_cell(const Grid *g, const double *q, int64_t reach, int64_t *c) {
    for (int a = 0; a < 3; a++) {
        double f = floor((q[a] - g->lo[a]) / g->h);
        if (!(f >= (double)-reach && f <= (double)(g->top[a] + reach))) return 0;
        c[a] = (int64_t)f;
    }
    return 1;
}

static inline int64_t grid_key(const Grid *g, int64_t cx, int64_t cy, int64_t cz) {
    return ((cx + g->pad) * g->span[1] + cy + g->pad) * g->span[2] + cz + g->pad;
}

/* Squared distance as scipy's cKDTree sums it in three dimensions: ((dx dx + dy dy) + dz dz). */
static inline double grid_d2(const Grid *g, int64_t j, const double *q) {
    double dx = q[0] - g->x[j], dy = q[1] - g->y[j], dz = q[2] - g->z[j];
    return (dx * dx + dy * dy) + dz * dz;
}

/* Every point in the (2 reach + 1)^3 cells around q's own: j runs over its positions in cell order. */
#define GRID_SCAN(g, q, reach, ...)                                                      \
    do {                                                                                \
        int64_t c_[3];                                                                  \
        if (!grid_cell(g, q, reach, c_)) break;                                         \
        for (int64_t ox_ = -(reach); ox_ <= (reach); ox_++)                             \
            for (int64_t oy_ = -(reach); oy_ <= (reach); oy_++) {                       \
                int64_t k0_ = grid_key(g, c_[0] + ox_, c_[1] + oy_, c_[2] - (reach));   \
                int64_t k1_ = k0_ + 2 * (reach);                                        \
                for (int64_t j = grid_find(g, c_[0] + ox_, c_[1] + oy_, k0_); j < g->n && g->keys[j] <= k1_; j++) { \
                    __VA_ARGS__                                                         \
                }                                                                       \
            }                                                                           \
    } while (0)

/* cKDTree.query(q, k=1, distance_upper_bound=r): the distance (nq,) to each query's nearest
 * point with squared distance below bound2 = r * r (strictly), inf where there is none. */
MV_EXPORT void mv_grid_nearest(const Grid *g, const double *q, int64_t nq, int64_t reach, double bound2, double *out) {
    for (int64_t i = 0; i < nq; i++) {
        const double *qi = q + 3 * i;
        double best = INFINITY;
        GRID_SCAN(g, qi, reach, {
            double s = grid_d2(g, j, qi);
            if (s < bound2 && s < best) best = s;
        });
        out[i] = best < INFINITY ? sqrt(best) : INFINITY;
    }
}

/* cKDTree.query_ball_point(q, r, return_length=True): how many points (nq,) lie at squared
 * distance at most bound2 = r * r from each query. */
MV_EXPORT void mv_grid_count(const Grid *g, const double *q, int64_t nq, int64_t reach, double bound2, int64_t *out) {
    for (int64_t i = 0; i < nq; i++) {
        const double *qi = q + 3 * i;
        int64_t count = 0;
        GRID_SCAN(g, qi, reach, {
            if (grid_d2(g, j, qi) <= bound2) count++;
        });
        out[i] = count;
    }
}

/* cKDTree.query_pairs(r): the pairs (i, j), i < j original indices, at squared distance at most
 * bound2; the first cap go to out (cap, 2), in no set order. Returns how many there are. */
MV_EXPORT int64_t mv_grid_pairs(const Grid *g, int64_t reach, double bound2, int64_t *out, int64_t cap) {
    int64_t total = 0;
    for (int64_t p = 0; p < g->n; p++) {
        const double qi[3] = {g->x[p], g->y[p], g->z[p]};
        const int64_t i = g->order[p];
        GRID_SCAN(g, qi, reach, {
            if (g->order[j] > i && grid_d2(g, j, qi) <= bound2) {
                if (total < cap) {
                    out[2 * total] = i;
                    out[2 * total + 1] = g->order[j];
                }
                total++;
            }
        });
    }
    return total;
}

/* ---------------------------------------------------------------- neighbour lists (ops/neighbours.py NeighbourSearch) */

/* A point of a neighbour list: its squared distance and original index; lists are in (d, i) order. */
typedef struct {
    double d;
    int64_t i;
} Near;

static inline int near_before(double da, int64_t ia, double db, int64_t ib) { return da < db || (da == db && ia < ib); }

static inline int near_lt(const Near *x, const Near *y) { return near_before(x->d, x->i, y->d, y->i); }

static void near_sift(Near *a, int64_t root, int64_t n) {
    Near v = a[root];
    for (int64_t child; (child = 2 * root + 1) < n; root = child) {
        if (child + 1 < n && near_lt(&a[child], &a[child + 1])) child++;
        if (!near_lt(&v, &a[child])) break;
        a[root] = a[child];
    }
    a[root] = v;
}

/* Sorts a[0 .. n) into (d, i) order: quicksort (median of three, Hoare partition) with an inline
 * comparison, insertion sort for short runs, heapsort past a depth limit. (d, i) pairs are
 * distinct (each index once), so the order is total and every sort gives the same list;
 * libc's qsort gave it too, at a function call per comparison. */
static void near_sort(Near *a, int64_t n) {
    int depth = 2 * (int)log2((double)(n > 1 ? n : 1)) + 2;
    while (n > 24) {
        if (depth-- == 0) {
            for (int64_t r = n / 2 - 1; r >= 0; r--) near_sift(a, r, n);
            for (int64_t e = n - 1; e > 0; e--) {
                Near t = a[0];
                a[0] = a[e];
                a[e] = t;
                near_sift(a, 0, e);
            }
            return;
        }
        Near *lo = a, *mid = a + n / 2, *hi = a + n - 1, t;
        if (near_lt(mid, lo)) { t = *mid; *mid = *lo; *lo = t; }
        if (near_lt(hi, mid)) { t = *hi; *hi = *mid; *mid = t; }
        if (near_lt(mid, lo)) { t = *mid; *mid = *lo; *lo = t; }
        Near p = *mid;
        int64_t i = -1, j = n;
        for (;;) {
            do i++; while (near_lt(&a[i], &p));
            do j--; while (near_lt(&p, &a[j]));
            if (i >= j) break;
            t = a[i];
            a[i] = a[j];
            a[j] = t;
        }
        /* a[0 .. j] <= p <= a[j + 1 .. n): the shorter side recursively, the longer in the loop */
        int64_t left = j + 1;
        if (left < n - left) {
            near_sort(a, left);
            a += left;
            n -= left;
        } else {
            near_sort(a + left, n - left);
            n = left;
        }
    }
    for (int64_t k = 1; k < n; k++) {
        Near v = a[k];
        int64_t m = k;
        for (; m > 0 && near_lt(&v, &a[m - 1]); m--) a[m] = a[m - 1];
        a[m] = v;
    }
}

/* Squared distance from q to cell (cx, cy, cz)'s box, less a slack of 1e-6 cells per axis
 * (against the rounding of the points' cell indices), so no point of the cell is nearer: a cell
 * further than the best found so far is skipped. */
static inline double cell_gap2(const Grid *g, const double *q, int64_t cx, int64_t cy, int64_t cz) {
    const int64_t c[3] = {cx, cy, cz};
    double s = 0.0;
    for (int a = 0; a < 3; a++) {
        double lo = g->lo[a] + (double)c[a] * g->h, hi = lo + g->h;
        double d = (q[a] < lo ? lo - q[a] : (q[a] > hi ? q[a] - hi : 0.0)) - 1e-6 * g->h;
        if (d > 0) s += d * d;
    }
    return s;
}

/* Visit every point of cell (cx, cy, cz): j runs over its positions in cell order. */
#define CELL_SCAN(g, cx, cy, cz, ...)                                                      \
    do {                                                                                  \
        int64_t key_ = grid_key(g, cx, cy, cz);                                           \
        for (int64_t j = grid_find(g, cx, cy, key_); j < g->n && g->keys[j] == key_; j++) { \
            __VA_ARGS__                                                                   \
        }                                                                                 \
    } while (0)

/* The query's cell per axis as a double, held to +-2^40 cells (beyond that every grid cell is
 * further than any reach tried); 0 when the query is not finite. */
static inline int query_cell(const Grid *g, const double *q, double *c) {
    for (int a = 0; a < 3; a++) {
        if (!isfinite(q[a])) return 0;
        double f = floor((q[a] - g->lo[a]) / g->h);
        c[a] = f < -1099511627776.0 ? -1099511627776.0 : (f > 1099511627776.0 ? 1099511627776.0 : f);
    }
    return 1;
}

/* The grid cells within reach of cell c along one axis, clipped to the grid (0 .. top): [*a, *b];
 * empty when *a > *b. */
static inline void axis_range(double c, int64_t reach, int64_t top, int64_t *a, int64_t *b) {
    double lo = c - (double)reach, hi = c + (double)reach;
    *a = lo < 0 ? 0 : (lo > (double)top ? top + 1 : (int64_t)lo);
    *b = hi > (double)top ? top : (hi < 0 ? -1 : (int64_t)hi);
}

/* The 27 cell offsets of reach 1, by their Manhattan length. */
static const int8_t NEAR27[27][3] = {
    {0, 0, 0},   {-1, 0, 0},  {1, 0, 0},   {0, -1, 0},  {0, 1, 0},   {0, 0, -1},  {0, 0, 1},
    {-1, -1, 0}, {-1, 1, 0},  {1, -1, 0},  {1, 1, 0},   {-1, 0, -1}, {-1, 0, 1},  {1, 0, -1},
    {1, 0, 1},   {0, -1, -1}, {0, -1, 1},  {0, 1, -1},  {0, 1, 1},   {-1, -1, -1}, {-1, -1, 1},
    {-1, 1, -1}, {-1, 1, 1},  {1, -1, -1}, {1, -1, 1},  {1, 1, -1},  {1, 1, 1}};

/* Offer cell (cx, cy, cz)'s points to a query's sorted list bd / bi of *count (at most k) entries:
 * a point enters when the list is not full or it comes before the last (which then drops out);
 * a cell whose box lies beyond a full list's last is skipped. */
static inline void knn_cell(const Grid *g, const double *qi, int64_t cx, int64_t cy, int64_t cz, int64_t k,
                            int64_t *count, double *bd, int64_t *bi) {
    if (*count == k && cell_gap2(g, qi, cx, cy, cz) > bd[k - 1]) return;
    CELL_SCAN(g, cx, cy, cz, {
        double s = grid_d2(g, j, qi);
        int64_t o = g->order[j];
        if (*count == k && !near_before(s, o, bd[k - 1], bi[k - 1])) continue;
        int64_t m = *count < k ? (*count)++ : k - 1;
        while (m > 0 && near_before(s, o, bd[m - 1], bi[m - 1])) {
            bd[m] = bd[m - 1];
            bi[m] = bi[m - 1];
            m--;
        }
        bd[m] = s;
        bi[m] = o;
    });
}

/* The k nearest grid points to each query, nearest first, ties by the lower original index:
 * out_idx (nq, k) original indices and out_d2 (nq, k) squared distances ((dx dx + dy dy) + dz dz,
 * float64). The cube of cells within reach 1, 2, 3, 5, 9, ... of the query's cell holds every
 * point within reach * h of the query (h * margin, against the rounding of the cell index), so a
 * query is done once its k-th point lies that near, or once the cube covers the grid. k <= n;
 * a query that is not finite gets index -1 and distance inf. */
MV_EXPORT void mv_grid_knn(const Grid *g, const double *q, int64_t nq, int64_t k, double margin, int64_t *out_idx,
                           double *out_d2) {
    for (int64_t i = 0; i < nq; i++) {
        const double *qi = q + 3 * i;
        int64_t *bi = out_idx + k * i;
        double *bd = out_d2 + k * i, c[3];
        for (int64_t m = 0; m < k; m++) {
            bi[m] = -1;
            bd[m] = INFINITY;
        }
        if (k <= 0 || !query_cell(g, qi, c)) continue;
        int64_t reach0 = 0; /* cells from the query's to the grid along the furthest axis */
        for (int a = 0; a < 3; a++) {
            double off = c[a] < 0 ? -c[a] : (c[a] > (double)g->top[a] ? c[a] - (double)g->top[a] : 0.0);
            if (off > (double)reach0) reach0 = (int64_t)off;
        }
        for (int64_t step = 1;; step *= 2) {
            int64_t reach = reach0 + step, count = 0, lo[3], hi[3];
            for (int a = 0; a < 3; a++) axis_range(c[a], reach, g->top[a], &lo[a], &hi[a]);
            if (reach == 1 && lo[0] <= hi[0] && lo[1] <= hi[1] && lo[2] <= hi[2]) {
                /* nearer cells first, so the list fills with near points and the far cells are skipped */
                for (int m = 0; m < 27; m++) {
                    int64_t cx = (int64_t)c[0] + NEAR27[m][0], cy = (int64_t)c[1] + NEAR27[m][1], cz = (int64_t)c[2] + NEAR27[m][2];
                    if (cx < lo[0] || cx > hi[0] || cy < lo[1] || cy > hi[1] || cz < lo[2] || cz > hi[2]) continue;
                    knn_cell(g, qi, cx, cy, cz, k, &count, bd, bi);
                }
            } else {
                for (int64_t cx = lo[0]; cx <= hi[0]; cx++)
                    for (int64_t cy = lo[1]; cy <= hi[1]; cy++)
                        for (int64_t cz = lo[2]; cz <= hi[2]; cz++) knn_cell(g, qi, cx, cy, cz, k, &count, bd, bi);
            }
            int covers = 1;
            for (int a = 0; a < 3; a++)
                covers &= (c[a] - (double)reach <= 0.0) && (c[a] + (double)reach >= (double)g->top[a]);
            double near = (double)reach * g->h * margin;
            if (covers || (count == k && bd[k - 1] <= near * near)) break;
        }
    }
}

/* Every grid point at squared distance below bound2 from each query (strictly), nearest first,
 * ties by the lower original index (every such point within reach cells): counts (nq,) per
 * query; query after query, the lists' indices to out_idx and squared distances to out_d2, the
 * first cap entries only. Returns the total (the caller asks again with a larger cap when it is
 * over cap). A query that is not finite has none. */
MV_EXPORT int64_t mv_grid_within(const Grid *g, const double *q, int64_t nq, int64_t reach, double bound2,
                                 int64_t *counts, int64_t *out_idx, double *out_d2, int64_t cap) {
    int64_t total = 0, room = 256;
    Near *buf = (Near *)malloc(sizeof(Near) * (size_t)room);
    if (!buf) return -1;
    for (int64_t i = 0; i < nq; i++) {
        const double *qi = q + 3 * i;
        int64_t count = 0, fail = 0;
        GRID_SCAN(g, qi, reach, {
            double s = grid_d2(g, j, qi);
            if (s < bound2 && !fail) {
                if (count == room) {
                    Near *more = (Near *)realloc(buf, sizeof(Near) * (size_t)(2 * room));
                    if (more) {
                        buf = more;
                        room *= 2;
                    } else {
                        fail = 1;
                    }
                }
                if (!fail) {
                    buf[count].d = s;
                    buf[count].i = g->order[j];
                    count++;
                }
            }
        });
        if (fail) {
            free(buf);
            return -1;
        }
        near_sort(buf, count);
        for (int64_t m = 0; m < count && total + m < cap; m++) {
            out_idx[total + m] = buf[m].i;
            out_d2[total + m] = buf[m].d;
        }
        counts[i] = count;
        total += count;
    }
    free(buf);
    return total;
}

/* The nearest grid point to each query at squared distance below bound2 (strictly), ties by the
 * lower original index (every such point within reach cells): out_idx (nq,) its original index,
 * -1 where there is none, and out_d2 (nq,) its squared distance, inf where none. */
MV_EXPORT void mv_grid_nearest_index(const Grid *g, const double *q, int64_t nq, int64_t reach, double bound2,
                                     int64_t *out_idx, double *out_d2) {
    for (int64_t i = 0; i < nq; i++) {
        const double *qi = q + 3 * i;
        double best = INFINITY;
        int64_t at = -1, c[3];
        if (grid_cell(g, qi, reach, c)) {
            /* the query's own column of cells first: columns further than what it holds are skipped */
            for (int pass = 0; pass < 2; pass++)
                for (int64_t ox = -reach; ox <= reach; ox++)
                    for (int64_t oy = -reach; oy <= reach; oy++) {
                        if ((ox == 0 && oy == 0) != (pass == 0)) continue;
                        double gap = cell_gap2(g, qi, c[0] + ox, c[1] + oy, c[2]); /* z: the query's own layer */
                        if (gap >= bound2 || (at >= 0 && gap > best)) continue;
                        int64_t k0 = grid_key(g, c[0] + ox, c[1] + oy, c[2] - reach), k1 = k0 + 2 * reach;
                        for (int64_t j = grid_find(g, c[0] + ox, c[1] + oy, k0); j < g->n && g->keys[j] <= k1; j++) {
                            double s = grid_d2(g, j, qi);
                            int64_t o = g->order[j];
                            if (s < bound2 && (at < 0 || near_before(s, o, best, at))) {
                                best = s;
                                at = o;
                            }
                        }
                    }
        }
        out_idx[i] = at;
        out_d2[i] = best;
    }
}
