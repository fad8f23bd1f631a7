/* The FE moving-window catenary stepped in C; see fewin.h (where its operation order differs from
 * the numba kernels', so the two agree to round-off). */
#include "fewin.h"

#include <float.h>
#include <math.h>

#define TINY 1e-100 /* below this a state value is flushed to zero (subnormal guard) */

/* On x86 with GCC or Clang the step is compiled twice, for the baseline ISA and for AVX2, and the one
 * the CPU runs is chosen at the first step (cpuid). The loops vectorise across rows, each row's sum in
 * its own lane in source order and no FMA (-ffp-contract=off), so both give the same bits. */
#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#include <cpuid.h>
#define FEWIN_DISPATCH 1
#define STEP_INLINE __attribute__((always_inline)) inline
static int avx2_usable(void) {
    unsigned a, b, c, d, lo, hi;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_OSXSAVE) || !(c & bit_AVX)) return 0;
    __asm__("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0)); /* the OS saves the ymm registers */
    if ((lo & 6u) != 6u || __get_cpuid_max(0, 0) < 7) return 0;
    __cpuid_count(7, 0, a, b, c, d);
    (void)hi;
    return (b & bit_AVX2) != 0;
}
#else
#define STEP_INLINE inline
#endif

/* y = c q + M p + K q, M and K symmetric in lower band storage (row i: entry (j + i, j) at column j),
 * each row summed in one pass over its 11 entries; the rows of a span away from its ends read one
 * block of the span blocks and vectorise, the few others look their columns up. */
static STEP_INLINE void newmark_rhs(const FewinData *d, int c, const double *restrict p, const double *restrict q,
                                     double *restrict y) {
    const int64_t w = d->bw, n = d->n, P = d->dpn * d->nps, N = n / P, nc = d->rb_n[c];
    const double *restrict M = d->rb_M[c], *restrict K = d->rb_K[c], *restrict cd = d->rb_c[c];
    int64_t s, j;
    for (s = 0; s <= N; s++) {
        const int64_t j0 = s * P, j1 = s < N ? j0 + P : n;
        /* the fast rows (half-bandwidth FEWIN_BW or 6; a wider band sums every row in the loop below) */
        const int64_t f0 = j0 + w, f1 = w > FEWIN_BW + 1 ? f0 : s < N && j1 <= n - w ? j1 : j1 - w;
        /* column of dof j0 in the blocks, and of dof j0 - P (the span before) */
        const int64_t o0 = s < N ? d->rb_span[c][s] * P : nc - (n - j0), ob = s > 0 ? d->rb_span[c][s - 1] * P : 0;
        for (j = j0; j < j1; j++) {
            double t;
            int64_t o;
            if (j == f0 && f0 < f1) j = f1; /* the fast rows below */
            if (j >= j1) break;
            o = o0 + (j - j0);
            t = cd[o] * q[j] + M[o] * p[j] + K[o] * q[j];
            for (int64_t i = 1; i <= w; i++) {
                if (j - i >= 0) {
                    const int64_t b = j - i >= j0 ? o - i : ob + (j - i - (j0 - P));
                    t += M[i * nc + b] * p[j - i] + K[i * nc + b] * q[j - i];
                }
                if (j + i < n) t += M[i * nc + o] * p[j + i] + K[i * nc + o] * q[j + i];
            }
            y[j] = t;
        }
        if (s < N && f0 < f1 && w == FEWIN_BW + 1) { /* stitch wires: 13 entries a row */
            const int64_t base = d->rb_span[c][s] * P - j0;
            const double *restrict c0 = cd + base;
            const double *restrict mb[FEWIN_BW + 2], *restrict kb[FEWIN_BW + 2];
            for (int64_t i = 0; i <= w; i++) {
                mb[i] = M + i * nc + base;
                kb[i] = K + i * nc + base;
            }
            for (j = f0; j < f1; j++) {
                double t = c0[j] * q[j] + mb[0][j] * p[j] + kb[0][j] * q[j];
                t += mb[1][j - 1] * p[j - 1] + kb[1][j - 1] * q[j - 1] + mb[1][j] * p[j + 1] + kb[1][j] * q[j + 1];
                t += mb[2][j - 2] * p[j - 2] + kb[2][j - 2] * q[j - 2] + mb[2][j] * p[j + 2] + kb[2][j] * q[j + 2];
                t += mb[3][j - 3] * p[j - 3] + kb[3][j - 3] * q[j - 3] + mb[3][j] * p[j + 3] + kb[3][j] * q[j + 3];
                t += mb[4][j - 4] * p[j - 4] + kb[4][j - 4] * q[j - 4] + mb[4][j] * p[j + 4] + kb[4][j] * q[j + 4];
                t += mb[5][j - 5] * p[j - 5] + kb[5][j - 5] * q[j - 5] + mb[5][j] * p[j + 5] + kb[5][j] * q[j + 5];
                t += mb[6][j - 6] * p[j - 6] + kb[6][j - 6] * q[j - 6] + mb[6][j] * p[j + 6] + kb[6][j] * q[j + 6];
                y[j] = t;
            }
        } else if (s < N && f0 < f1) {
            const int64_t base = d->rb_span[c][s] * P - j0; /* column j of this span is base + j */
            const double *restrict m0 = M + base, *restrict m1 = M + nc + base, *restrict m2 = M + 2 * nc + base,
                         *restrict m3 = M + 3 * nc + base, *restrict m4 = M + 4 * nc + base,
                         *restrict m5 = M + 5 * nc + base;
            const double *restrict k0 = K + base, *restrict k1 = K + nc + base, *restrict k2 = K + 2 * nc + base,
                         *restrict k3 = K + 3 * nc + base, *restrict k4 = K + 4 * nc + base,
                         *restrict k5 = K + 5 * nc + base, *restrict c0 = cd + base;
            for (j = f0; j < f1; j++) {
                double t = c0[j] * q[j] + m0[j] * p[j] + k0[j] * q[j];
                t += m1[j - 1] * p[j - 1] + k1[j - 1] * q[j - 1] + m1[j] * p[j + 1] + k1[j] * q[j + 1];
                t += m2[j - 2] * p[j - 2] + k2[j - 2] * q[j - 2] + m2[j] * p[j + 2] + k2[j] * q[j + 2];
                t += m3[j - 3] * p[j - 3] + k3[j - 3] * q[j - 3] + m3[j] * p[j + 3] + k3[j] * q[j + 3];
                t += m4[j - 4] * p[j - 4] + k4[j - 4] * q[j - 4] + m4[j] * p[j + 4] + k4[j] * q[j + 4];
                t += m5[j - 5] * p[j - 5] + k5[j - 5] * q[j - 5] + m5[j] * p[j + 5] + k5[j] * q[j + 5];
                y[j] = t;
            }
        }
    }
}

/* b = K_eff^-1 b with the twisted factor (fewin.h): rows 0..m-1 eliminated downwards and rows n-1..m+5
 * upwards in the same loop (two independent chains), the separator m..m+4 solved, then both
 * back-substitutions outwards in one loop. L row j: 1/D_j, l(j, j -+ 1..5); the separator's rows are 0. */
/* One row of an elimination chain: x5 (the oldest of the last five values) becomes the row's value
 * d * b - l5 x5 - l4 x4 - l3 x3 - l2 x2 - l1 x1 (x1 the newest; the separate last product keeps the
 * chain one multiply and one subtraction long). The unrolled loops rotate the names, not the values. */
#define CHAIN(d, bj, l5, l4, l3, l2, l1, x5, x4, x3, x2, x1)                                                           \
    do {                                                                                                               \
        x5 = (d) * (bj) - (l5) * x5 - (l4) * x4 - (l3) * x3 - (l2) * x2;                                               \
        x5 = x5 - (l1) * x1;                                                                                           \
    } while (0)
/* forward rows: top row k reads its own row of L, bottom row i = n - 1 - k its own */
#define FWD(k, T5, T4, T3, T2, T1, U5, U4, U3, U2, U1)                                                                 \
    do {                                                                                                               \
        const double *l_ = L + (k) * w, *r_ = L + (n - 1 - (k)) * w;                                                   \
        CHAIN(1.0, b[k], l_[5], l_[4], l_[3], l_[2], l_[1], T5, T4, T3, T2, T1);                                       \
        CHAIN(1.0, b[n - 1 - (k)], r_[5], r_[4], r_[3], r_[2], r_[1], U5, U4, U3, U2, U1);                             \
        b[k] = T5;                                                                                                     \
        b[n - 1 - (k)] = U5;                                                                                           \
    } while (0)
/* backward rows: top row j = m - 1 - k and bottom row i = m + 5 + k read the columns of L below/above */
#define BWD(k, T5, T4, T3, T2, T1, U5, U4, U3, U2, U1)                                                                 \
    do {                                                                                                               \
        const int64_t j_ = m - 1 - (k), i_ = m + FEWIN_BW + (k);                                                       \
        CHAIN(L[j_ * w], b[j_], L[(j_ + 5) * w + 5], L[(j_ + 4) * w + 4], L[(j_ + 3) * w + 3], L[(j_ + 2) * w + 2],    \
              L[(j_ + 1) * w + 1], T5, T4, T3, T2, T1);                                                                \
        CHAIN(L[i_ * w], b[i_], L[(i_ - 5) * w + 5], L[(i_ - 4) * w + 4], L[(i_ - 3) * w + 3], L[(i_ - 2) * w + 2],    \
              L[(i_ - 1) * w + 1], U5, U4, U3, U2, U1);                                                                \
        b[j_] = T5;                                                                                                    \
        b[i_] = U5;                                                                                                    \
    } while (0)

static STEP_INLINE void twisted_solve(const double *L, const double *iface, int64_t m, double *b, int64_t n) {
    const int w = FEWIN_BW + 1;
    const int64_t nb = n - m - FEWIN_BW; /* rows of the bottom chain: nb == m or m + 1 */
    double t1 = 0, t2 = 0, t3 = 0, t4 = 0, t5 = 0, u1 = 0, u2 = 0, u3 = 0, u4 = 0, u5 = 0, tmp;
    int64_t k;
    for (k = 0; k + 5 <= m; k += 5) {
        FWD(k, t5, t4, t3, t2, t1, u5, u4, u3, u2, u1);
        FWD(k + 1, t4, t3, t2, t1, t5, u4, u3, u2, u1, u5);
        FWD(k + 2, t3, t2, t1, t5, t4, u3, u2, u1, u5, u4);
        FWD(k + 3, t2, t1, t5, t4, t3, u2, u1, u5, u4, u3);
        FWD(k + 4, t1, t5, t4, t3, t2, u1, u5, u4, u3, u2);
    }
    for (; k < m; k++) {
        FWD(k, t5, t4, t3, t2, t1, u5, u4, u3, u2, u1);
        tmp = t5; t5 = t4; t4 = t3; t3 = t2; t2 = t1; t1 = tmp;
        tmp = u5; u5 = u4; u4 = u3; u3 = u2; u2 = u1; u1 = tmp;
    }
    if (nb > m) { /* the bottom's row next to the separator */
        const double *r = L + (m + FEWIN_BW) * w;
        CHAIN(1.0, b[m + FEWIN_BW], r[5], r[4], r[3], r[2], r[1], u5, u4, u3, u2, u1);
        b[m + FEWIN_BW] = u5;
    }
    {
        const double *PT = iface, *PB = iface + 25, *QT = iface + 50, *QB = iface + 75, *Si = iface + 100;
        double r[FEWIN_BW], x[FEWIN_BW];
        int a, c;
        for (a = 0; a < FEWIN_BW; a++) {
            double s = b[m + a];
            for (c = 0; c < FEWIN_BW; c++) s -= PT[a * 5 + c] * b[m - 5 + c] + PB[a * 5 + c] * b[m + 5 + c];
            r[a] = s;
        }
        for (a = 0; a < FEWIN_BW; a++) {
            double s = 0.0;
            for (c = 0; c < FEWIN_BW; c++) s += Si[a * 5 + c] * r[c];
            x[a] = s;
        }
        for (a = 0; a < FEWIN_BW; a++) {
            b[m + a] = x[a];
            for (c = 0; c < FEWIN_BW; c++) {
                b[m - 5 + a] -= QT[a * 5 + c] * x[c];
                b[m + 5 + a] -= QB[a * 5 + c] * x[c];
            }
        }
    }
    t1 = b[m]; t2 = b[m + 1]; t3 = b[m + 2]; t4 = b[m + 3]; t5 = b[m + 4];
    u1 = b[m + 4]; u2 = b[m + 3]; u3 = b[m + 2]; u4 = b[m + 1]; u5 = b[m];
    for (k = 0; k + 5 <= m; k += 5) {
        BWD(k, t5, t4, t3, t2, t1, u5, u4, u3, u2, u1);
        BWD(k + 1, t4, t3, t2, t1, t5, u4, u3, u2, u1, u5);
        BWD(k + 2, t3, t2, t1, t5, t4, u3, u2, u1, u5, u4);
        BWD(k + 3, t2, t1, t5, t4, t3, u2, u1, u5, u4, u3);
        BWD(k + 4, t1, t5, t4, t3, t2, u1, u5, u4, u3, u2);
    }
    for (; k < m; k++) {
        BWD(k, t5, t4, t3, t2, t1, u5, u4, u3, u2, u1);
        tmp = t5; t5 = t4; t4 = t3; t3 = t2; t2 = t1; t1 = tmp;
        tmp = u5; u5 = u4; u4 = u3; u3 = u2; u2 = u1; u1 = tmp;
    }
    if (nb > m) { /* the bottom's last row */
        const int64_t i = n - 1;
        CHAIN(L[i * w], b[i], L[(i - 5) * w + 5], L[(i - 4) * w + 4], L[(i - 3) * w + 3], L[(i - 2) * w + 2],
              L[(i - 1) * w + 1], u5, u4, u3, u2, u1);
        b[i] = u5;
    }
}

#undef CHAIN
#undef FWD
#undef BWD

/* twisted_solve for any half-bandwidth w (stitch wires: 6), a separator of w dofs: the same two chains
 * (in one loop each way) and separator system in plain loops, each row's sum in twisted_solve's order
 * (oldest value first). The bottom chain has n - m - w rows, m or m + 1. */
static void twisted_solve_any(const double *L, const double *iface, int64_t m, double *b, int64_t n, int64_t w) {
    const int64_t r = w + 1, ww = w * w;
    const double *PT = iface, *PB = iface + ww, *QT = iface + 2 * ww, *QB = iface + 3 * ww, *Si = iface + 4 * ww;
    double rr[16], x[16];
    int64_t k, i, a, c;
    for (k = 0; k < n - m - w; k++) { /* the top chain down and the bottom chain up, in one loop */
        const int64_t e = n - 1 - k;
        double t = b[k], u = b[e];
        if (k < m) {
            for (i = w; i >= 1; i--)
                if (k - i >= 0) t -= L[k * r + i] * b[k - i];
            b[k] = t;
        }
        for (i = w; i >= 1; i--)
            if (e + i < n) u -= L[e * r + i] * b[e + i];
        b[e] = u;
    }
    for (a = 0; a < w; a++) {
        double s = b[m + a];
        for (c = 0; c < w; c++) s -= PT[a * w + c] * b[m - w + c] + PB[a * w + c] * b[m + w + c];
        rr[a] = s;
    }
    for (a = 0; a < w; a++) {
        double s = 0.0;
        for (c = 0; c < w; c++) s += Si[a * w + c] * rr[c];
        x[a] = s;
    }
    for (a = 0; a < w; a++) {
        b[m + a] = x[a];
        for (c = 0; c < w; c++) {
            b[m - w + a] -= QT[a * w + c] * x[c];
            b[m + w + a] -= QB[a * w + c] * x[c];
        }
    }
    for (k = 0; k < n - m - w; k++) { /* both back-substitutions outwards, in one loop */
        const int64_t j = m - 1 - k, e = m + w + k;
        if (j >= 0) {
            double t = L[j * r] * b[j];
            for (i = w; i >= 1; i--)
                if (j + i < m) t -= L[(j + i) * r + i] * b[j + i];
            b[j] = t;
        }
        {
            double u = L[e * r] * b[e];
            for (i = w; i >= 1; i--)
                if (e - i >= m + w) u -= L[(e - i) * r + i] * b[e - i];
            b[e] = u;
        }
    }
}

static int64_t locate(const double *xn, int64_t nn, double x) {
    int64_t lo = 0, hi = nn - 1;
    if (x <= xn[0]) return 0;
    if (x >= xn[hi]) return hi - 1;
    while (hi - lo > 1) {
        int64_t mid = (lo + hi) / 2;
        if (xn[mid] <= x) lo = mid; else hi = mid;
    }
    return lo;
}

static void shape(const double *xn, int64_t e, double x, double *N) {
    double l = xn[e + 1] - xn[e], s = (x - xn[e]) / l;
    N[0] = 1.0 - 3.0 * s * s + 2.0 * s * s * s;
    N[1] = l * (s - 2.0 * s * s + s * s * s);
    N[2] = 3.0 * s * s - 2.0 * s * s * s;
    N[3] = l * (-s * s + s * s * s);
}

static void shape_dx(const double *xn, int64_t e, double x, double *D) {
    double l = xn[e + 1] - xn[e], s = (x - xn[e]) / l;
    D[0] = (-6.0 * s + 6.0 * s * s) / l;
    D[1] = 1.0 - 4.0 * s + 3.0 * s * s;
    D[2] = (6.0 * s - 6.0 * s * s) / l;
    D[3] = -2.0 * s + 3.0 * s * s;
}

static void small_solve(double *A, int64_t lda, double *r, int64_t s) {
    for (int64_t k = 0; k < s; k++) {
        double p = A[k * lda + k];
        for (int64_t i = k + 1; i < s; i++) {
            double f = A[i * lda + k] / p;
            if (f != 0.0) {
                for (int64_t j = k; j < s; j++) A[i * lda + j] -= f * A[k * lda + j];
                r[i] -= f * r[k];
            }
        }
    }
    for (int64_t k = s - 1; k >= 0; k--) {
        double acc = r[k];
        for (int64_t j = k + 1; j < s; j++) acc -= A[k * lda + j] * r[j];
        r[k] = acc / A[k * lda + k];
    }
}

static int64_t segment(const double *eb, int64_t nseg, double e) {
    if (e <= 0.0) return -1;
    int64_t s = 0;
    for (int64_t i = 1; i < nseg; i++)
        if (eb[i] <= e) s = i;
    return s;
}

static void law_coefficients(const FewinData *d, int64_t s, double T0j, double e0j, double kj, double *al, double *be) {
    if (s < 0) {
        *al = -T0j;
        *be = -kj;
        return;
    }
    *al = d->Fb[s] + d->ks[s] * (e0j - d->eb[s]) - T0j;
    *be = d->ks[s] - kj;
}

static int64_t assemble_active(Fewin *m, const double *uL, const double *G) {
    const FewinData *d = &m->d;
    int64_t nd = d->nd, s = 0;
    for (int64_t j = 0; j < nd; j++)
        if (m->seg[j] != m->seg0[j]) m->widx[s++] = j;
    for (int64_t p = 0; p < s; p++) {
        int64_t jp = m->widx[p];
        double al, be;
        law_coefficients(d, m->seg[jp], m->T0[jp], m->e0[jp], d->kj[jp], &al, &be);
        for (int64_t q = 0; q < s; q++) m->wA[p * nd + q] = be * G[jp * nd + m->widx[q]];
        m->wA[p * nd + p] += 1.0;
        m->wg[p] = -al - be * (uL[d->dm[m->cfg][jp]] - uL[d->drop_c[jp]]);
    }
    if (s > 0) small_solve(m->wA, nd, m->wg, s);
    return s;
}

static int64_t dropper_correction(Fewin *m, double *uL) {
    const FewinData *d = &m->d;
    const int c = (int)m->cfg;
    const double *G = d->G[c], *Z = d->Z[c];
    int64_t nd = d->nd, max_it = d->max_it, it_used = max_it + 1, s = 0;
    for (int64_t it = 0; it < max_it; it++) {
        s = assemble_active(m, uL, G);
        int changed = 0;
        for (int64_t j = 0; j < nd; j++) {
            double dd = uL[d->dm[c][j]] - uL[d->drop_c[j]];
            for (int64_t p = 0; p < s; p++) dd += G[j * nd + m->widx[p]] * m->wg[p];
            int64_t now = segment(d->eb, d->nseg, m->e0[j] + dd);
            if (now != m->seg[j]) {
                m->seg[j] = now;
                changed = 1;
            }
        }
        if (!changed) {
            it_used = it + 1;
            break;
        }
    }
    if (it_used > max_it) s = assemble_active(m, uL, G);
    for (int64_t p = 0; p < s; p++) {
        int64_t row = m->widx[p];
        double g = m->wg[p];
        const double *z = Z + row * d->n;
        for (int64_t i = d->z_lo[c][row]; i < d->z_hi[c][row]; i++) uL[i] += g * z[i];
    }
    return it_used;
}

static STEP_INLINE int64_t kernel_body(Fewin *m, int64_t n_steps, double dx_step) {
    const FewinData *d = &m->d;
    const int c = (int)m->cfg;
    const int64_t n = d->n, nk = m->n_contacts;
    const double a0 = d->a[0], a1 = d->a[1], a2 = d->a[2], a3 = d->a[3], a4 = d->a[4], a5 = d->a[5];
    const double gamma_dt = a1 / a0, dt = a2 / a0, alpha = d->alpha;
    const int64_t *dw = d->dw[c], *dtt = d->dt[c];
    double *restrict u = m->u, *restrict v = m->v, *restrict acc = m->acc, *restrict rhs = m->rhs,
                    *restrict p = m->p, *restrict q = m->q;
    double N[4];
    int64_t bad = 0;
    int nonfinite = 0;
    for (int64_t step = 0; step < n_steps; step++) {
        for (int64_t i = 0; i < n; i++) {
            q[i] = a1 * u[i] + a4 * v[i] + a5 * acc[i];
            p[i] = a0 * u[i] + a2 * v[i] + a3 * acc[i] + alpha * q[i];
        }
        newmark_rhs(d, c, p, q, rhs);
        for (int64_t k = 0; k < nk; k++) {
            m->xc[k] += dx_step;
            if (m->forces[k] != 0.0) {
                int64_t e = locate(d->xn, d->nn, m->xc[k]);
                shape(d->xn, e, m->xc[k], N);
                int64_t idx[4] = {dw[e], dtt[e], dw[e + 1], dtt[e + 1]};
                for (int j = 0; j < 4; j++)
                    if (idx[j] >= 0) rhs[idx[j]] += m->forces[k] * N[j];
            }
        }
        if (d->bw == FEWIN_BW)
            twisted_solve(d->tw_L[c], d->tw_iface[c], d->tw_m[c], rhs, n);
        else
            twisted_solve_any(d->tw_L[c], d->tw_iface[c], d->tw_m[c], rhs, n, d->bw);
        if (dropper_correction(m, rhs) > d->max_it) bad++;
        nonfinite = 0; /* no early exit: the loop vectorises */
        for (int64_t i = 0; i < n; i++) {
            double a_new = a0 * (rhs[i] - u[i]) - a2 * v[i] - a3 * acc[i];
            double v_new = v[i] + (dt - gamma_dt) * acc[i] + gamma_dt * a_new;
            double u_new = rhs[i];
            if (fabs(u_new) < TINY) u_new = 0.0;
            if (fabs(v_new) < TINY) v_new = 0.0;
            if (fabs(a_new) < TINY) a_new = 0.0;
            nonfinite |= !(fabs(u_new) <= DBL_MAX);
            u[i] = u_new;
            v[i] = v_new;
            acc[i] = a_new;
        }
    }
    m->nonfinite = nonfinite;
    return bad;
}

static int64_t kernel_baseline(Fewin *m, int64_t n_steps, double dx_step) { return kernel_body(m, n_steps, dx_step); }

#ifdef FEWIN_DISPATCH
__attribute__((target("avx2"))) static int64_t kernel_avx2(Fewin *m, int64_t n_steps, double dx_step) {
    return kernel_body(m, n_steps, dx_step);
}

static int64_t kernel(Fewin *m, int64_t n_steps, double dx_step) {
    static int avx2 = -1; /* set once; every thread finds the same value */
    if (avx2 < 0) avx2 = avx2_usable();
    return avx2 ? kernel_avx2(m, n_steps, dx_step) : kernel_baseline(m, n_steps, dx_step);
}
#else
static int64_t kernel(Fewin *m, int64_t n_steps, double dx_step) { return kernel_baseline(m, n_steps, dx_step); }
#endif

void fewin_warm(Fewin *m, int64_t n_steps) {
    const FewinData *d = &m->d;
    double forces[FEWIN_MAX_CONTACTS];
    int64_t k;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        forces[k] = m->forces[k];
        m->forces[k] = 0.0;
    }
    (void)kernel(m, n_steps, 0.0);
    for (k = 0; k < d->n; k++) m->u[k] = m->v[k] = m->acc[k] = 0.0;
    for (k = 0; k < d->nd; k++) m->seg[k] = m->seg0[k];
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) m->forces[k] = forces[k];
    m->nonfinite = 0;
}

void fewin_place(Fewin *m, int64_t s0) {
    const FewinData *d = &m->d;
    int64_t a = s0 * d->nps, b = s0 * d->ndps;
    for (int64_t i = 0; i < d->nn; i++) {
        m->zs_w[i] = d->zs_w_full[a + i];
        m->zs_t[i] = d->zs_t_full[a + i];
    }
    for (int64_t j = 0; j < d->nd; j++) {
        m->T0[j] = d->T0_full[b + j];
        m->e0[j] = d->e0_full[b + j];
        m->seg0[j] = d->seg0_full[b + j];
    }
    m->s0 = s0;
    int left = d->pinned_ends || s0 == 0, right = d->pinned_ends || s0 == d->max_start_span;
    m->cfg = 2 * left + right;
}

int64_t fewin_start_span(const Fewin *m, double x_lead) {
    int64_t s = (int64_t)floor(x_lead / m->d.span + 1e-12) - m->d.spans_behind;
    if (s < 0) s = 0;
    if (s > m->d.max_start_span) s = m->d.max_start_span;
    return s;
}

void fewin_slide_reset(Fewin *m, int keep) {
    if (m->room <= 0) return;
    if (keep && m->u != m->u0)
        for (int64_t i = 0; i < m->d.n; i++) { /* forward: the source lies after the target */
            m->u0[i] = m->u[i];
            m->v0[i] = m->v[i];
            m->acc0[i] = m->acc[i];
        }
    m->u = m->u0;
    m->v = m->v0;
    m->acc = m->acc0;
    m->slide = 0;
}

void fewin_shift(Fewin *m) {
    const FewinData *d = &m->d;
    int64_t k = d->dpn * d->nps, n = d->n, nd = d->nd, kd = d->ndps;
    if (m->room > 0) {
        /* the state moves by its pointers; only the entering span is written (at rest). Once the room is
         * used up the state is copied back to the start, the cost every shift had without room */
        if (m->slide >= m->room) fewin_slide_reset(m, 1);
        m->u += k;
        m->v += k;
        m->acc += k;
        m->slide++;
    } else {
        for (int64_t i = 0; i < n - k; i++) {
            m->u[i] = m->u[i + k];
            m->v[i] = m->v[i + k];
            m->acc[i] = m->acc[i + k];
        }
    }
    for (int64_t i = n - k; i < n; i++) m->u[i] = m->v[i] = m->acc[i] = 0.0;
    fewin_place(m, m->s0 + 1);
    for (int64_t i = 0; i < d->n_dead[m->cfg]; i++) { /* a stitch wire cut at the window's end: held at rest */
        const int64_t j = d->dead[m->cfg][i];
        m->u[j] = m->v[j] = m->acc[j] = 0.0;
    }
    for (int64_t j = 0; j < nd - kd; j++) m->seg[j] = m->seg[j + kd];
    for (int64_t j = nd - kd; j < nd; j++) m->seg[j] = m->seg0[j];
    m->shifts++;
}

/* n_sub steps at `speed` with the forces set, the window shifting where the contact points need it;
 * `stepped` 0: the window's clock and placement only (a window at rest under no force: every step
 * would give its zero state again) */
static int64_t advance(Fewin *m, int64_t n_sub, double speed, int stepped) {
    const FewinData *d = &m->d;
    const double h = d->step, L = d->span, dx_step = speed * h;
    int64_t bad = 0, left = n_sub;
    m->speed = speed;
    m->nonfinite = 0;
    while (left > 0) {
        int64_t steps = left;
        if (m->s0 < d->max_start_span && dx_step > 0.0) {
            double xb = (double)(m->s0 + d->spans_behind + 1) * L;
            double c = ceil((xb - (m->x_train + m->off_max)) / dx_step - 1e-9) - 1.0;
            if (c < 0.0) c = 0.0;
            if (c < (double)steps) steps = (int64_t)c;
        }
        if (steps == 0) {
            fewin_shift(m);
            continue;
        }
        if (stepped) {
            for (int64_t k = 0; k < m->n_contacts; k++) m->xc[k] = (m->x_train - (double)m->s0 * L) + m->offsets[k];
            bad += kernel(m, steps, dx_step);
        }
        m->x_train += (double)steps * dx_step;
        m->time += (double)steps * h;
        left -= steps;
    }
    m->unconverged += bad;
    return bad;
}

int64_t fewin_advance(Fewin *m, int64_t n_sub, double speed, const double *forces) {
    for (int64_t k = 0; k < m->n_contacts; k++) m->forces[k] = forces[k];
    return advance(m, n_sub, speed, 1);
}

void fewin_advance_at_rest(Fewin *m, int64_t n_sub, double speed) {
    for (int64_t k = 0; k < m->n_contacts; k++) m->forces[k] = 0.0;
    advance(m, n_sub, speed, 0);
}

void fewin_contact_outputs(const Fewin *m, double *z_out, double *vz_out) {
    const FewinData *d = &m->d;
    const int c = (int)m->cfg;
    const int64_t *dw = d->dw[c], *dtt = d->dt[c];
    double N[4], D[4];
    for (int64_t k = 0; k < m->n_contacts; k++) {
        double x = (m->x_train + m->offsets[k]) - (double)m->s0 * d->span;
        int64_t e = locate(d->xn, d->nn, x);
        shape(d->xn, e, x, N);
        shape_dx(d->xn, e, x, D);
        double stat[4] = {m->zs_w[e], m->zs_t[e], m->zs_w[e + 1], m->zs_t[e + 1]};
        double z = 0.0, slope = 0.0, vz = 0.0;
        for (int j = 0; j < 4; j++) {
            z += N[j] * stat[j];
            slope += D[j] * stat[j];
        }
        int64_t idx[4] = {dw[e], dtt[e], dw[e + 1], dtt[e + 1]};
        for (int j = 0; j < 4; j++) {
            if (idx[j] >= 0) {
                z += N[j] * m->u[idx[j]];
                slope += D[j] * m->u[idx[j]];
                vz += N[j] * m->v[idx[j]];
            }
        }
        z_out[k] = z;
        vz_out[k] = vz + m->speed * slope;
    }
}
