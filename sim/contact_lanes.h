/* The contact pass's data-parallel loops (contact.c), written once for a
 * number of lanes: contact.c includes this file once per width, with
 * LANES (2 or 4) and LANE_TARGET (the function attribute: nothing for
 * SSE2, the x86-64 baseline; target("avx2") for 4) defined, and uses the
 * widest the processor has. Each lane does the scalar arithmetic in the
 * scalar order, and there is no fused multiply-add (the baseline has
 * none, and "avx2" without "fma" neither), so every width gives the
 * same bits per element; the sums run in SLOTS fixed slots (element j
 * of a chunk to slot j % SLOTS) whatever the width, so they too. */

#define LANE_CAT_(a, b) a##_x##b
#define LANE_CAT(a, b) LANE_CAT_(a, b)
#define L_(name) LANE_CAT(name, LANES)

typedef double L_(vd) __attribute__((vector_size(8 * LANES)));
typedef long long L_(vi) __attribute__((vector_size(8 * LANES)));
#define VD L_(vd)
#define VI L_(vi)
#define UNROLL _Pragma("GCC unroll 16")
#ifndef LANE_SHUFFLE
#ifdef __clang__
#define LANE_SHUFFLE(I, a, b, ...) __builtin_shufflevector(a, b, __VA_ARGS__)
#else
#define LANE_SHUFFLE(I, a, b, ...) __builtin_shuffle(a, b, (I){__VA_ARGS__})
#endif
#endif

/* LANES doubles at p[l] + off for each lane l, transposed: out[k] holds
 * element k of every lane's row. */
static inline LANE_TARGET void L_(load_cols)(const double *const *p, size_t off, VD *out)
{
    VD r[LANES];
    UNROLL
    for (int l = 0; l < LANES; l++)
        memcpy(&r[l], p[l] + off, sizeof r[l]);
#if LANES == 2
    out[0] = LANE_SHUFFLE(VI, r[0], r[1], 0, 2);
    out[1] = LANE_SHUFFLE(VI, r[0], r[1], 1, 3);
#elif LANES == 4
    VD t0 = LANE_SHUFFLE(VI, r[0], r[1], 0, 4, 2, 6), t1 = LANE_SHUFFLE(VI, r[0], r[1], 1, 5, 3, 7);
    VD t2 = LANE_SHUFFLE(VI, r[2], r[3], 0, 4, 2, 6), t3 = LANE_SHUFFLE(VI, r[2], r[3], 1, 5, 3, 7);
    out[0] = LANE_SHUFFLE(VI, t0, t2, 0, 1, 4, 5);
    out[1] = LANE_SHUFFLE(VI, t1, t3, 0, 1, 4, 5);
    out[2] = LANE_SHUFFLE(VI, t0, t2, 2, 3, 6, 7);
    out[3] = LANE_SHUFFLE(VI, t1, t3, 2, 3, 6, 7);
#else
#error "LANES must be 2 or 4"
#endif
}

static inline LANE_TARGET VD L_(splat)(double x)
{
    VD v;
    UNROLL
    for (int l = 0; l < LANES; l++)
        v[l] = x;
    return v;
}

static inline LANE_TARGET VI L_(spliti)(long long x)
{
    VI v;
    UNROLL
    for (int l = 0; l < LANES; l++)
        v[l] = x;
    return v;
}

static inline LANE_TARGET VD L_(load)(const double *p)
{
    VD v;
    memcpy(&v, p, sizeof v);
    return v;
}

#if LANES == 4
/* For each mask of 4 lanes, the 32-bit indices that gather its set lanes'
 * doubles to the front: lane l is floats 2l, 2l + 1. */
static const int32_t pack_x4[16][8] __attribute__((aligned(32))) = {
#define P1(a) 2 * (a), 2 * (a) + 1
    {0}, {P1(0)}, {P1(1)}, {P1(0), P1(1)}, {P1(2)}, {P1(0), P1(2)}, {P1(1), P1(2)}, {P1(0), P1(1), P1(2)},
    {P1(3)}, {P1(0), P1(3)}, {P1(1), P1(3)}, {P1(0), P1(1), P1(3)}, {P1(2), P1(3)}, {P1(0), P1(2), P1(3)},
    {P1(1), P1(2), P1(3)}, {P1(0), P1(1), P1(2), P1(3)},
#undef P1
};
/* and the set lanes themselves, and how many */
static const int32_t pack_lane_x4[16][4] __attribute__((aligned(16))) = {
    {0}, {0}, {1}, {0, 1}, {2}, {0, 2}, {1, 2}, {0, 1, 2}, {3}, {0, 3}, {1, 3}, {0, 1, 3}, {2, 3}, {0, 2, 3},
    {1, 2, 3}, {0, 1, 2, 3},
};
static const unsigned char pack_count_x4[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};
#endif

/* Of the elements i0 .. i0 + n (n a multiple of LANES), those that the
 * cheap bound does not show out of reach of every slave triangle, into
 * keep, with that bound in kb (+inf: the certificate's epoch is not
 * alive); returns how many (keep and kb have room for LANES - 1 more).
 * The bound of an element whose epoch is alive is sigma reach + w
 * in that epoch (see pass_cache), and it is skipped when the bound is
 * below its slack. */
static LANE_TARGET size_t L_(head_keep)(const lane_heads *h, size_t i0, size_t n, uint32_t *keep, double *kb)
{
    typedef uint32_t VU __attribute__((vector_size(4 * LANES)));
    typedef int32_t VS __attribute__((vector_size(4 * LANES)));
    typedef float VF __attribute__((vector_size(4 * LANES)));
    const VD inf = L_(splat)(INFINITY);
    VU none;
    UNROLL
    for (int l = 0; l < LANES; l++)
        none[l] = 0;
#if LANES == 4
    /* each lane's own epoch by variable permutations (ids are EPOCHS n + slot) */
    _Static_assert(EPOCHS == 4, "one epoch per lane of the permutations");
    const __m128 idv = _mm_castsi128_ps(_mm_setr_epi32((int)h->eid[0], (int)h->eid[1], (int)h->eid[2], (int)h->eid[3]));
    const __m256 sigv = _mm256_castpd_ps(_mm256_loadu_pd(h->esig)), wv = _mm256_castpd_ps(_mm256_loadu_pd(h->ew));
#else
    /* each epoch's bound, and the lane's own taken by its id */
    VD sig[EPOCHS], w[EPOCHS];
    VU id[EPOCHS];
    UNROLL
    for (int e = 0; e < EPOCHS; e++) {
        sig[e] = L_(splat)(h->esig[e]);
        w[e] = L_(splat)(h->ew[e]);
        UNROLL
        for (int l = 0; l < LANES; l++)
            id[e][l] = h->eid[e];
    }
#endif
    size_t nk = 0;
    for (size_t j = 0; j < n; j += LANES) {
        VU ep;
        VF rf, sf;
        memcpy(&ep, h->epoch + i0 + j, sizeof ep);
        memcpy(&rf, h->reach + i0 + j, sizeof rf);
        memcpy(&sf, h->slack + i0 + j, sizeof sf);
        const VD base = __builtin_convertvector(rf, VD), slack = __builtin_convertvector(sf, VD);
        const VS live = ep != none;
#if LANES == 4
        const VU slot = ep & (EPOCHS - 1);
        const VU own = (VU)_mm_castps_si128(_mm_permutevar_ps(idv, (__m128i)slot));
        const VI alive = __builtin_convertvector(live & (ep == own), VI);
        const __m256i pick = (__m256i)(__builtin_convertvector(slot, VI) * (2 + (1LL << 33)) + (1LL << 32));  /* 2 slot, 2 slot + 1 */
        const VD b = (VD)_mm256_castps_pd(_mm256_permutevar8x32_ps(sigv, pick)) * base +
                     (VD)_mm256_castps_pd(_mm256_permutevar8x32_ps(wv, pick));
        const VD bound = (VD)(((VI)b & alive) | ((VI)inf & ~alive));
#else
        VD bound = inf;
        UNROLL
        for (int e = 0; e < EPOCHS; e++) {
            const VI m = __builtin_convertvector(live & (ep == id[e]), VI);
            const VD b = sig[e] * base + w[e];
            bound = (VD)(((VI)b & m) | ((VI)bound & ~m));
        }
#endif
        const VI sk = bound < slack;
#if LANES == 4
        /* the lanes kept, packed to the front by a permutation (whole vectors stored: keep and
         * kb have room for LANES - 1 more) */
        const int m = _mm256_movemask_pd(_mm256_castsi256_pd((__m256i)~sk));
        const __m256i perm = _mm256_load_si256((const __m256i *)pack_x4[m]);
        const __m256 kv = _mm256_permutevar8x32_ps(_mm256_castpd_ps((__m256d)bound), perm);
        _mm256_storeu_ps((float *)(kb + nk), kv);
        const __m128i lanes = _mm_load_si128((const __m128i *)pack_lane_x4[m]);
        _mm_storeu_si128((__m128i *)(keep + nk), _mm_add_epi32(_mm_set1_epi32((int)(i0 + j)), lanes));
        nk += (size_t)pack_count_x4[m];
#else
        UNROLL
        for (int l = 0; l < LANES; l++) {
            keep[nk] = (uint32_t)(i0 + j + (size_t)l);
            kb[nk] = bound[l];
            nk += sk[l] == 0;
        }
#endif
    }
    return nk;
}

/* The work items pk[0..np) of a chunk, each with its first nt (wnt) listed
 * triangles to test, LANES items at a time: the transform of the element,
 * the ray test of contact_tri_hit2 (tmax = s, nothing behind) on each of
 * its triangles, the least (t, face) of the hits as contact_tri_list2
 * keeps it (testing every triangle against s rather than against the
 * best so far gives the same winner: a triangle the shrinking bound would
 * reject is farther than the best), and the facing test of the winner.
 * multi = 0: every item has the one triangle first[i] (wnt not read).
 * The results to o's buffers from position at on (whole vectors), the
 * items marked W_DONE with their position. Returns how many it took (a
 * multiple of LANES); the rest are left as they were. */
static inline __attribute__((always_inline)) LANE_TARGET size_t
L_(hit_list)(const lane_rays *k, const size_t *pk, size_t np, size_t at, const lane_items *o, int multi)
{
    VD R[9], T[3];
    UNROLL
    for (int q = 0; q < 9; q++)
        R[q] = L_(splat)(k->R[q]);
    UNROLL
    for (int q = 0; q < 3; q++)
        T[q] = L_(splat)(k->T[q]);
    const VD zero = L_(splat)(0), one = L_(splat)(1), mone = L_(splat)(-1), neps = L_(splat)(-1e-9),
             heps = L_(splat)(1 + 1e-9), tm = L_(splat)(k->tmax_test), s = L_(splat)(k->s);
    const VI none = L_(spliti)(-1);
    /* o's pointers in locals: the byte stores may alias anything */
    unsigned char *const wmode = o->wmode;
    uint8_t *const wq = o->wq;
    const uint32_t *const wi = o->wi;
    const int *const wnt = o->wnt;
    long long *const okp = o->ok;
    uint32_t *const lip = o->li;
    double *const dst[8] = {o->r.u, o->r.A, o->r.C[0], o->r.C[1], o->r.C[2], o->r.n[0], o->r.n[1], o->r.n[2]};
    size_t q = 0;
    for (; q + LANES <= np; q += LANES) {
        const double *ep[LANES];
        const uint32_t *tl[LANES];
        VI nt;
        int ntmax = 1;
        UNROLL
        for (int l = 0; l < LANES; l++) {
            const size_t w = pk[q + (size_t)l], i = wi[w];
            ep[l] = k->elem + 8 * i;
            tl[l] = multi ? k->list + CERT_MAX * i : k->first + i;
            nt[l] = multi ? wnt[w] : 1;
            ntmax = multi && wnt[w] > ntmax ? wnt[w] : ntmax;
        }
        VD e[8];
        UNROLL
        for (size_t c = 0; c < 8; c += LANES)
            L_(load_cols)(ep, c, e + c);
        const VD C0 = R[0] * e[0] + R[1] * e[1] + R[2] * e[2] + T[0];
        const VD C1 = R[3] * e[0] + R[4] * e[1] + R[5] * e[2] + T[1];
        const VD C2 = R[6] * e[0] + R[7] * e[1] + R[8] * e[2] + T[2];
        const VD n0 = R[0] * e[3] + R[1] * e[4] + R[2] * e[5];
        const VD n1 = R[3] * e[3] + R[4] * e[4] + R[5] * e[5];
        const VD n2 = R[6] * e[3] + R[7] * e[4] + R[8] * e[5];
        const VD d0 = -n0, d1 = -n1, d2 = -n2;
        VD best = s;
        VI hit = none, li = none, fac = L_(spliti)(0);
        for (int j = 0; j < ntmax; j++) {
            const double *tp[LANES];
            VI tri, face;
            UNROLL
            for (int l = 0; l < LANES; l++) {
                const uint32_t t = tl[l][j < nt[l] ? j : 0];
                tri[l] = t;
                face[l] = multi ? (long long)k->face[t] : 0;
                tp[l] = k->ray + 12 * (size_t)t;
            }
            VD r[12];
            UNROLL
            for (size_t c = 0; c < 12; c += LANES)
                L_(load_cols)(tp, c, r + c);
            /* contact_tri_hit2: r = origin (3), normal (3), the two barycentric rows (3 + 3) */
            const VD s0 = C0 - r[0], s1 = C1 - r[1], s2 = C2 - r[2];
            const VD det = d0 * r[3] + d1 * r[4] + d2 * r[5];
            const VD tn = -(s0 * r[3] + s1 * r[4] + s2 * r[5]);
            const VI pos = det > zero;
            const VD sg = (VD)((pos & (VI)one) | (~pos & (VI)mone));
            const VD ad = sg * det, st = sg * tn;
            const VD q0 = ad * s0 + st * d0, q1 = ad * s1 + st * d1, q2 = ad * s2 + st * d2;
            const VD u = r[6] * q0 + r[7] * q1 + r[8] * q2;
            const VD v = r[9] * q0 + r[10] * q1 + r[11] * q2;
            const VD lo = neps * ad, hi = heps * ad;
            const VD tt = tn / det;
            const VI in = (st > zero) & (st <= ad * tm) & ~((u < lo) | (v < lo) | (u + v > hi)) & (tt > zero) &
                          (tt <= s) & (L_(spliti)(j) < nt);
            /* contact_hit2_add: the least (t, face) */
            const VI upd = in & (tt <= best) & ((tt < best) | (hit < 0) | (face < hit));
            best = (VD)((upd & (VI)tt) | (~upd & (VI)best));
            hit = (upd & face) | (~upd & hit);
            li = (upd & tri) | (~upd & li);
            /* facing (n_e . N < 0, N the triangle's normal, unnormalised: det = d . N = -n_e . N to the
             * bit), else C_e is outside the slave */
            fac = (upd & (det > zero)) | (~upd & fac);
        }
        const VI ok = (hit >= 0) & fac;
        const VD out[8] = {best, e[6], C0, C1, C2, n0, n1, n2};
        memcpy(okp + at + q, &ok, sizeof ok);
        UNROLL
        for (int c = 0; c < 8; c++)
            memcpy(dst[c] + at + q, &out[c], sizeof out[c]);
        UNROLL
        for (int l = 0; l < LANES; l++) {
            const size_t w = pk[q + (size_t)l];
            wmode[w] = W_DONE;
            wq[w] = (uint8_t)(at + q + (size_t)l);
            lip[at + q + (size_t)l] = (uint32_t)li[l];
        }
    }
    return q;
}

static LANE_TARGET size_t L_(hit_single)(const lane_rays *k, const size_t *pk, size_t np, size_t at,
                                         const lane_items *o)
{
    return L_(hit_list)(k, pk, np, at, o, 0);
}

static LANE_TARGET size_t L_(hit_multi)(const lane_rays *k, const size_t *pk, size_t np, size_t at,
                                        const lane_items *o)
{
    return L_(hit_list)(k, pk, np, at, o, 1);
}

/* -ln(1 - x) by the series of contact_neg_log1m_z (contact_law.h), the
 * same operations in each lane. */
static inline LANE_TARGET VD L_(neg_log1m_z)(VD z)
{
    VD w = z * z, w2 = w * w, w4 = w2 * w2, w8 = w4 * w4;
    VD q0 = 1 + w * (1.0 / 3), q1 = 1.0 / 5 + w * (1.0 / 7), q2 = 1.0 / 9 + w * (1.0 / 11), q3 = 1.0 / 13 + w * (1.0 / 15);
    VD q4 = 1.0 / 17 + w * (1.0 / 19), q5 = L_(splat)(1.0 / 21);
    VD r0 = q0 + q1 * w2, r1 = q2 + q3 * w2, r2 = q4 + q5 * w2;
    return 2 * z * ((r0 + r1 * w4) + r2 * w8);
}

/* -ln(1 - x) for 1/4 < x < 1 by contact_neg_log1m_big's operations
 * (contact_law.h) in each lane. */
static inline LANE_TARGET VD L_(neg_log1m_big)(VD x)
{
    const VI expo = L_(spliti)(0x7ff), mant = L_(spliti)(0x000fffffffffffffLL), one_bits = L_(spliti)(0x3ff0000000000000LL);
    const VD y = 1 - x;
    VI b = (VI)y;
    VI e = ((b >> 52) & expo) - 1023;
    VD m = (VD)((b & mant) | one_bits);
    const VI big = m > 1.41421356237309504880;      /* -1 where m > sqrt 2 */
    m = (VD)(((VI)(m * 0.5) & big) | ((VI)m & ~big));
    e = e - big;
    const VD de = __builtin_convertvector(e, VD);
    return 0 - (de * CONTACT_LN2_HI + (de * CONTACT_LN2_LO + L_(neg_log1m_z)((m - 1) / (m + 1))));
}

/* The forces of the active elements a[0..na) without friction (na a
 * multiple of SLOTS, padded with elements of zero area and penetration,
 * which add zeros), added to the slots; per element the tangent flag, and
 * F_n and C_k when fn is not NULL. */
static LANE_TARGET void L_(force_sum)(const lane_force *k, size_t na, const lane_active *a, double sum[SUM_N][SLOTS],
                                      int *tn, size_t *tangent, double *fn, double *const Ck[3])
{
    const VD lam = L_(splat)(k->lambda), sgn = L_(splat)(k->sign), damp = L_(splat)(k->damping), zero = L_(splat)(0);
    const VD ax = L_(splat)(k->a[0]), ay = L_(splat)(k->a[1]), az = L_(splat)(k->a[2]);
    const VD wx = L_(splat)(k->w[0]), wy = L_(splat)(k->w[1]), wz = L_(splat)(k->w[2]);
    const VD bx = L_(splat)(k->b[0]), by = L_(splat)(k->b[1]), bz = L_(splat)(k->b[2]);
    const VD rx0 = L_(splat)(k->ref[0]), ry0 = L_(splat)(k->ref[1]), rz0 = L_(splat)(k->ref[2]);
    const VD k2 = L_(splat)(2 * k->h * k->c), c2 = L_(splat)(k->c), h4 = L_(splat)(4 * k->h), h2 = L_(splat)(2 * k->h);
    const int series = k->nonlinear && k->tangent_fraction >= 0.25;
    for (size_t j0 = 0; j0 < na; j0 += SLOTS) {
        UNROLL
        for (size_t g = 0; g < SLOTS; g += LANES) {
            const size_t j = j0 + g;
            VD u = L_(load)(a->u + j), A = L_(load)(a->A + j), Fn;
            int all = series, within = series;
            UNROLL
            for (int l = 0; l < LANES; l++) {
                tn[j + (size_t)l] = 0;
                all &= u[l] <= 0.5 * k->h;
                /* before the tangent, and past 0.5 h also x > 1/4 (where rounding makes x = 1/4 the
                 * scalar law takes the series of x: that group goes one lane at a time) */
                const double x = u[l] / (2 * k->h);
                within &= x <= k->tangent_fraction && (u[l] <= 0.5 * k->h || x > 0.25);
            }
            if (all) {
                Fn = k2 * A * L_(neg_log1m_z)(u / (h4 - u));     /* contact_spring_force, every lane */
            } else if (within) {
                /* contact_spring_force, every lane before the tangent: the series or the big branch */
                const VI small = u <= L_(splat)(0.5 * k->h);
                const VD fs = L_(neg_log1m_z)(u / (h4 - u)), fb = L_(neg_log1m_big)(u / h2);
                Fn = k2 * A * (VD)(((VI)fs & small) | ((VI)fb & ~small));
            } else if (!k->nonlinear) {
                Fn = c2 * A * u;                                 /* eq. 3.48 */
            } else {
                for (int l = 0; l < LANES; l++) {
                    Fn[l] = contact_spring_force(1, k->c, k->h, k->tangent_fraction, A[l], u[l], &tn[j + (size_t)l]);
                    *tangent += (size_t)tn[j + (size_t)l];     /* padding: u = 0, never on the tangent */
                }
            }
            const VD C0 = L_(load)(a->C[0] + j), C1 = L_(load)(a->C[1] + j), C2 = L_(load)(a->C[2] + j);
            const VD n0 = L_(load)(a->n[0] + j), n1 = L_(load)(a->n[1] + j), n2 = L_(load)(a->n[2] + j);
            const VD lu = lam * u;
            const VD K0 = C0 - lu * n0, K1 = C1 - lu * n1, K2 = C2 - lu * n2;     /* eq. 3.45 */
            if (k->moving) {
                const VD x0 = K0 - bx, x1 = K1 - by, x2 = K2 - bz;
                const VD v0 = ax + wy * x2 - wz * x1, v1 = ay + wz * x0 - wx * x2, v2 = az + wx * x1 - wy * x0;
                const VD vn = v0 * n0 + v1 * n1 + v2 * n2;
                Fn += damp * A * vn;                             /* eq. 2.37 */
                Fn = (VD)((VI)Fn & (Fn > zero));                 /* eq. 2.38 */
            }
            const VD fx = sgn * (zero - Fn * n0), fy = sgn * (zero - Fn * n1), fz = sgn * (zero - Fn * n2);
            const VD rx = K0 - rx0, ry = K1 - ry0, rz = K2 - rz0;
            const VD add[SUM_N - 1] = {fx, fy, fz,                                           /* eq. 2.42 */
                                       ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx, /* eq. 2.41, 2.43 */
                                       Fn * K0, Fn * K1, Fn * K2, Fn, A, A * u};
            UNROLL
            for (int q = 0; q < SUM_N - 1; q++) {
                VD acc = L_(load)(sum[q] + g);
                acc += add[q];
                memcpy(sum[q] + g, &acc, sizeof acc);
            }
            VD mx = L_(load)(sum[SUM_N - 1] + g);
            const VI gt = u > mx;
            mx = (VD)(((VI)u & gt) | ((VI)mx & ~gt));
            memcpy(sum[SUM_N - 1] + g, &mx, sizeof mx);
            if (fn) {
                memcpy(fn + j, &Fn, sizeof Fn);
                memcpy(Ck[0] + j, &K0, sizeof K0);
                memcpy(Ck[1] + j, &K1, sizeof K1);
                memcpy(Ck[2] + j, &K2, sizeof K2);
            }
        }
    }
}

#undef VD
#undef VI
#undef UNROLL
#undef L_
#undef LANE_CAT
#undef LANE_CAT_
