/* Marching cubes 33 (Lewiner et al. 2003) on a float grid; see isosurface.h.
 *
 * Layout of the sweep. The grid is processed slab by slab (cells between
 * grid layers z and z+1). Per layer the signs (value > level) of the points
 * of the processed box are packed into 64-bit words per row, so that the
 * cells the surface passes through are found 64 at a time; only those are
 * visited. Vertex indices of the crossed edges live in per-layer tables
 * (x-edges and y-edges of the bottom and top layer, z-edges of the slab),
 * stamped with the vertex count at the start of the slab that may create
 * them, so the tables never need clearing.
 *
 * The decisions of the big switch (which tiling of a case) follow Lewiner's
 * published algorithm as ported in scikit-image's
 * _marching_cubes_lewiner_cy.pyx; the face test is written so that it is an
 * exact function of the face's four values (also at ties), which makes the
 * two cells sharing an ambiguous face agree. */
#include "isosurface.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "mc33_tables.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

/* 4 lanes of float / int32 (GCC/Clang vector extensions), for the scans:
 * -O2 does not vectorise loops of unknown length by itself. */
typedef float f32x4 __attribute__((vector_size(16)));
typedef int32_t i32x4 __attribute__((vector_size(16)));

static inline f32x4 ld4(const float *p)
{
    f32x4 v;
    memcpy(&v, p, sizeof v);
    return v;
}

#define NO_VERTEX UINT32_MAX

/* Edge e joins corners edge_lo[e] (the one with lower coordinates) and
 * edge_hi[e]; it runs along edge_axis[e] from the offset edge_off[e]. */
static const int edge_lo[12] = {0, 1, 3, 0, 4, 5, 7, 4, 0, 1, 2, 3};
static const int edge_hi[12] = {1, 2, 2, 3, 5, 6, 6, 7, 4, 5, 6, 7};
static const int edge_axis[12] = {0, 1, 0, 1, 0, 1, 0, 1, 2, 2, 2, 2};
static const int edge_off[12][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 0}, {0, 0, 1}, {1, 0, 1},
                                    {0, 1, 1}, {0, 0, 1}, {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
static const int corner_off[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                     {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};

/* The cube faces an edge lies on: bit 2a for the face at the lower end of
 * axis a, bit 2a+1 for the upper one. */
static const uint8_t edge_faces[13] = {
    1 << 2 | 1 << 4, 1 << 1 | 1 << 4, 1 << 3 | 1 << 4, 1 << 0 | 1 << 4,
    1 << 2 | 1 << 5, 1 << 1 | 1 << 5, 1 << 3 | 1 << 5, 1 << 0 | 1 << 5,
    1 << 0 | 1 << 2, 1 << 1 | 1 << 2, 1 << 1 | 1 << 3, 1 << 0 | 1 << 3, 0};

/* A triangle lying in a cube face (tilings 7.4.2, 10.1.2, 12.1.2, 13.5.2). */
typedef struct {
    uint64_t key;               /* the grid face */
    size_t tri;
    unsigned side;              /* 0: from the cell below the face, 1: above */
} flat_tri;

typedef struct {
    /* input */
    const float *d;
    size_t sx, sxy;             /* strides of d */
    double level;
    int level_is_float;         /* (float)level == level: compare in float */
    int tie_joined;             /* see test_face */
    const uint8_t *rowflag;     /* per row (y, z) of d: any point above the level; NULL: unknown */
    size_t sy;                  /* rows per slice of d (for rowflag) */
    long org[3];                /* index-space position of d's point (0,0,0) */
    /* processed box, in d's indices: points [b0, b1] */
    size_t b0[3], b1[3];
    size_t ax, ay;              /* points of the box along x and y */
    /* vertex tables (box-local), stamps */
    uint32_t *ex[2], *ey[2], *ez;
    int bot;                    /* which of ex/ey is the bottom layer */
    uint32_t base_bot, base_top;
    /* output */
    double *v;
    size_t nv, capv;
    uint32_t *f;
    size_t nf, capf;
    flat_tri *flat;
    size_t nflat, capflat;
    int oom;
    iso_info *info;
} mc_ctx;

typedef struct {
    size_t x, y, z;             /* in d's indices */
    double v[8];                /* corner values minus the level, Lewiner's order */
    uint32_t center;            /* interior vertex, NO_VERTEX until needed */
} mc_cell;

/* Make room for need elements of size elem in *p (capacity *cap, doubled
 * as needed); 0 on success, -1 when out of memory (then *p is kept). */
static int grow_ptr(void *pp, size_t *cap, size_t need, size_t elem)
{
    if (need <= *cap)
        return 0;
    size_t c = *cap ? *cap : 1024;
    while (c < need)
        c *= 2;
    void *old;
    memcpy(&old, pp, sizeof old);
    void *q = realloc(old, c * elem);
    if (!q)
        return -1;
    memcpy(pp, &q, sizeof q);
    *cap = c;
    return 0;
}

static uint32_t new_vertex(mc_ctx *m, double x, double y, double z)
{
    if (m->nv >= (size_t)UINT32_MAX - 1) {
        m->oom = 2;             /* vertex indices are 32-bit */
        return 0;
    }
    if (grow_ptr(&m->v, &m->capv, 3 * (m->nv + 1), sizeof *m->v) < 0) {
        m->oom = 1;
        return 0;
    }
    double *p = m->v + 3 * m->nv;
    p[0] = x + (double)m->org[0];
    p[1] = y + (double)m->org[1];
    p[2] = z + (double)m->org[2];
    return (uint32_t)m->nv++;
}

static double clamp_t(double t)
{
    if (!(t >= ISO_EDGE_EPS))
        return ISO_EDGE_EPS;
    if (t > 1.0 - ISO_EDGE_EPS)
        return 1.0 - ISO_EDGE_EPS;
    return t;
}

/* The cell's interior vertex: the corners weighted by 1/|value| (Lewiner),
 * kept strictly inside the cell so that no two cells share it. */
static uint32_t center_vertex(mc_ctx *m, mc_cell *c)
{
    if (c->center != NO_VERTEX)
        return c->center;
    double w, fx = 0, fy = 0, fz = 0, ff = 0;
    for (int i = 0; i < 8; i++) {
        w = 1.0 / (DBL_EPSILON + fabs(c->v[i]));
        fx += corner_off[i][0] * w;
        fy += corner_off[i][1] * w;
        fz += corner_off[i][2] * w;
        ff += w;
    }
    c->center = new_vertex(m, (double)c->x + clamp_t(fx / ff), (double)c->y + clamp_t(fy / ff),
                           (double)c->z + clamp_t(fz / ff));
    if (m->info)
        m->info->interior_vertices++;
    return c->center;
}

static uint32_t edge_vertex(mc_ctx *m, mc_cell *c, int e)
{
    if (e == 12)
        return center_vertex(m, c);
    size_t lx = c->x - m->b0[0] + (size_t)edge_off[e][0];
    size_t ly = c->y - m->b0[1] + (size_t)edge_off[e][1];
    size_t at = ly * m->ax + lx;
    uint32_t *slot, base;
    if (e < 4) {
        slot = (edge_axis[e] == 0 ? m->ex[m->bot] : m->ey[m->bot]) + at;
        base = m->base_bot;
    } else if (e < 8) {
        slot = (edge_axis[e] == 0 ? m->ex[!m->bot] : m->ey[!m->bot]) + at;
        base = m->base_top;
    } else {
        slot = m->ez + at;
        base = m->base_top;
    }
    if (*slot != NO_VERTEX && *slot >= base)
        return *slot;
    /* linear interpolation of the crossing (thesis §3.2.1): t from the lower corner */
    double a = fabs(c->v[edge_lo[e]]), b = fabs(c->v[edge_hi[e]]);
    double t = clamp_t(a / (a + b));
    double p[3] = {(double)c->x + edge_off[e][0], (double)c->y + edge_off[e][1], (double)c->z + edge_off[e][2]};
    p[edge_axis[e]] += t;
    uint32_t id = new_vertex(m, p[0], p[1], p[2]);
    *slot = id;
    return id;
}

/* Append nt triangles given as edge triples. Lewiner's tables wind them
 * clockwise seen from the lower values; we store them reversed. */
static void add_tris(mc_ctx *m, mc_cell *c, const int8_t *t, int nt)
{
    if (grow_ptr(&m->f, &m->capf, 3 * (m->nf + (size_t)nt), sizeof *m->f) < 0) {
        m->oom = 1;
        return;
    }
    for (int i = 0; i < nt; i++) {
        uint32_t a = edge_vertex(m, c, t[3 * i]);
        uint32_t b = edge_vertex(m, c, t[3 * i + 1]);
        uint32_t d = edge_vertex(m, c, t[3 * i + 2]);
        if (m->oom)
            return;
        uint32_t *f = m->f + 3 * m->nf;
        f[0] = a;
        f[1] = d;
        f[2] = b;
        int fb = edge_faces[t[3 * i]] & edge_faces[t[3 * i + 1]] & edge_faces[t[3 * i + 2]];
        if (fb) {
            int bit = __builtin_ctz((unsigned)fb), axis = bit / 2, upper = bit % 2;
            size_t p[3] = {c->x - m->b0[0], c->y - m->b0[1], c->z - m->b0[2]};
            p[axis] += (size_t)upper;
            if (grow_ptr(&m->flat, &m->capflat, m->nflat + 1, sizeof *m->flat) < 0) {
                m->oom = 1;
                return;
            }
            flat_tri *r = m->flat + m->nflat++;
            r->key = (((uint64_t)axis * (m->b1[2] + 2) + p[2]) * (m->ay + 1) + p[1]) * (m->ax + 1) + p[0];
            r->tri = m->nf;
            r->side = (unsigned)!upper;
        }
        m->nf++;
    }
}

static int flat_cmp(const void *a, const void *b)
{
    const flat_tri *x = a, *y = b;
    if (x->key != y->key)
        return x->key < y->key ? -1 : 1;
    return x->tri < y->tri ? -1 : x->tri > y->tri;
}

/* Lewiner's tunnel tilings (7.4.2, 10.1.2, 12.1.2, 13.5.2) close the
 * tunnel with a flat quad on each ambiguous face. When the cells on both
 * sides of a face do so, the two quads coincide (a non-manifold double
 * wall, which scikit-image leaves in place): remove both, so that the
 * tunnel runs on through the face. Returns the number of faces opened. */
static size_t open_double_walls(mc_ctx *m)
{
    if (!m->nflat)
        return 0;
    qsort(m->flat, m->nflat, sizeof *m->flat, flat_cmp);
    size_t opened = 0, removed = 0;
    for (size_t i = 0; i < m->nflat;) {
        size_t j = i;
        unsigned sides = 0;
        while (j < m->nflat && m->flat[j].key == m->flat[i].key)
            sides |= 1u << m->flat[j++].side;
        if (sides == 3) {
            for (size_t k = i; k < j; k++)
                m->f[3 * m->flat[k].tri] = NO_VERTEX;
            opened++;
            removed += j - i;
        }
        i = j;
    }
    if (removed) {
        size_t w = 0;
        for (size_t i = 0; i < m->nf; i++) {
            if (m->f[3 * i] == NO_VERTEX)
                continue;
            memmove(m->f + 3 * w, m->f + 3 * i, 3 * sizeof *m->f);
            w++;
        }
        m->nf = w;
    }
    return opened;
}

/* Face test (asymptotic decider). face in +-1..6 names a cube face and the
 * tiling wanted: Lewiner's test returns true for face > 0 when the corners
 * above the level are joined across the face (the bilinear interpolant's
 * saddle is above the level), for face < 0 when they are not. Joined means
 * |A||C| > |B||D| for the positive diagonal pair (A, C). Both cells sharing
 * a face compute the same two products, so they agree.
 *
 * At a tie (the saddle at the level, e.g. two blobs touching at an edge
 * after a box filter) the decision must be that of one perturbation of the
 * whole grid, or a cell may get face decisions no trilinear field has, and
 * a broken tiling: values v + delta (delta -> 0+) join the positive corners,
 * as scikit-image does, and are used when no grid value equals the level;
 * otherwise v - delta, under which values equal to the level are outside
 * as everywhere here, and the positive corners are not joined. */
static int test_face(mc_ctx *m, const mc_cell *c, int face)
{
    const double *v = c->v;
    double A, B, C, D;
    switch (face < 0 ? -face : face) {
    case 1: A = v[0]; B = v[4]; C = v[5]; D = v[1]; break;
    case 2: A = v[1]; B = v[5]; C = v[6]; D = v[2]; break;
    case 3: A = v[2]; B = v[6]; C = v[7]; D = v[3]; break;
    case 4: A = v[3]; B = v[7]; C = v[4]; D = v[0]; break;
    case 5: A = v[0]; B = v[3]; C = v[2]; D = v[1]; break;
    default: A = v[4]; B = v[7]; C = v[6]; D = v[5]; break;
    }
    if (m->info)
        m->info->face_tests++;
    double ac = A * C, bd = B * D, big = fabs(ac) > fabs(bd) ? fabs(ac) : fabs(bd);
    int joined;
    if (fabs(ac - bd) < DBL_EPSILON || fabs(ac - bd) <= 4 * DBL_EPSILON * big) {
        joined = m->tie_joined;
        if (m->info)
            m->info->face_ties++;
    } else {
        joined = A > 0.0 ? ac > bd : bd > ac;
    }
    return face > 0 ? joined : !joined;
}

/* Interior test of Lewiner et al. (cases 4, 6, 7, 10, 12, 13): the
 * trilinear interpolant restricted to a plane through the cell decides
 * whether the two components are joined by a tunnel. s is the table's
 * sign; edge (cases 6, 7, 12, 13) the reference edge of the tiling. */
static int test_interior(mc_ctx *m, const mc_cell *c, int cas, int edge, int s)
{
    const double *v = c->v;
    const double eps = DBL_EPSILON;   /* scikit-image's "FLT_EPSILON" is np.spacing(1.0) */
    double t, At = 0, Bt = 0, Ct = 0, Dt = 0, a, b;
    if (m->info)
        m->info->interior_tests++;
    if (cas == 4 || cas == 10) {
        a = (v[4] - v[0]) * (v[6] - v[2]) - (v[7] - v[3]) * (v[5] - v[1]);
        b = v[2] * (v[4] - v[0]) + v[0] * (v[6] - v[2]) - v[1] * (v[7] - v[3]) - v[3] * (v[5] - v[1]);
        t = -b / (2 * a + eps);
        if (t < 0 || t > 1)
            return s > 0;
        At = v[0] + (v[4] - v[0]) * t;
        Bt = v[3] + (v[7] - v[3]) * t;
        Ct = v[2] + (v[6] - v[2]) * t;
        Dt = v[1] + (v[5] - v[1]) * t;
    } else {
        /* (p, q): the edge's corners; the three parallel edges give B, C, D */
        static const int8_t ref[12][8] = {
            {0, 1, 3, 2, 7, 6, 4, 5}, {1, 2, 0, 3, 4, 7, 5, 6}, {2, 3, 1, 0, 5, 4, 6, 7}, {3, 0, 2, 1, 6, 5, 7, 4},
            {4, 5, 7, 6, 3, 2, 0, 1}, {5, 6, 4, 7, 0, 3, 1, 2}, {6, 7, 5, 4, 1, 0, 2, 3}, {7, 4, 6, 5, 2, 1, 3, 0},
            {0, 4, 3, 7, 2, 6, 1, 5}, {1, 5, 0, 4, 3, 7, 2, 6}, {2, 6, 1, 5, 0, 4, 3, 7}, {3, 7, 2, 6, 1, 5, 0, 4}};
        if (edge < 0 || edge > 11)
            return s < 0;   /* (cannot happen with the tables) */
        const int8_t *r = ref[edge];
        t = v[r[0]] / (v[r[0]] - v[r[1]] + eps);
        At = 0;
        Bt = v[r[2]] + (v[r[3]] - v[r[2]]) * t;
        Ct = v[r[4]] + (v[r[5]] - v[r[4]]) * t;
        Dt = v[r[6]] + (v[r[7]] - v[r[6]]) * t;
    }
    int test = (At >= 0) | (Bt >= 0) << 1 | (Ct >= 0) << 2 | (Dt >= 0) << 3;
    switch (test) {
    case 5: return At * Ct - Bt * Dt < eps ? s > 0 : 0;
    case 10: return At * Ct - Bt * Dt >= eps ? s > 0 : 0;
    case 7: case 11: case 13: case 14: case 15: return s < 0;
    default: return s > 0;
    }
}

#define TILE(tab, n) add_tris(m, c, tab[cfg], n)
#define TILE2(tab, sub, n) add_tris(m, c, tab[cfg][sub], n)

/* The big switch of Lewiner et al.: choose the tiling of case cas,
 * configuration cfg, from the face and interior tests. */
static void tile_cell(mc_ctx *m, mc_cell *c, int cas, int cfg)
{
    int sub = 0;
    switch (cas) {
    case 1: TILE(mc33_tiling1, 1); break;
    case 2: TILE(mc33_tiling2, 2); break;
    case 3:
        if (test_face(m, c, mc33_test3[cfg])) TILE(mc33_tiling3_2, 4);
        else TILE(mc33_tiling3_1, 2);
        break;
    case 4:
        if (test_interior(m, c, 4, -1, mc33_test4[cfg])) TILE(mc33_tiling4_1, 2);
        else TILE(mc33_tiling4_2, 6);
        break;
    case 5: TILE(mc33_tiling5, 3); break;
    case 6:
        if (test_face(m, c, mc33_test6[cfg][0])) TILE(mc33_tiling6_2, 5);
        else if (test_interior(m, c, 6, mc33_test6[cfg][2], mc33_test6[cfg][1])) TILE(mc33_tiling6_1_1, 3);
        else TILE(mc33_tiling6_1_2, 9);
        break;
    case 7:
        if (test_face(m, c, mc33_test7[cfg][0])) sub += 1;
        if (test_face(m, c, mc33_test7[cfg][1])) sub += 2;
        if (test_face(m, c, mc33_test7[cfg][2])) sub += 4;
        switch (sub) {
        case 0: TILE(mc33_tiling7_1, 3); break;
        case 1: TILE2(mc33_tiling7_2, 0, 5); break;
        case 2: TILE2(mc33_tiling7_2, 1, 5); break;
        case 3: TILE2(mc33_tiling7_3, 0, 9); break;
        case 4: TILE2(mc33_tiling7_2, 2, 5); break;
        case 5: TILE2(mc33_tiling7_3, 1, 9); break;
        case 6: TILE2(mc33_tiling7_3, 2, 9); break;
        default:
            if (test_interior(m, c, 7, mc33_test7[cfg][4], mc33_test7[cfg][3])) TILE(mc33_tiling7_4_2, 9);
            else TILE(mc33_tiling7_4_1, 5);
            break;
        }
        break;
    case 8: TILE(mc33_tiling8, 2); break;
    case 9: TILE(mc33_tiling9, 4); break;
    case 10:
        if (test_face(m, c, mc33_test10[cfg][0])) {
            if (test_face(m, c, mc33_test10[cfg][1])) TILE(mc33_tiling10_1_1c, 4);
            else TILE(mc33_tiling10_2, 8);
        } else {
            if (test_face(m, c, mc33_test10[cfg][1])) TILE(mc33_tiling10_2c, 8);
            else if (test_interior(m, c, 10, -1, mc33_test10[cfg][2])) TILE(mc33_tiling10_1_1, 4);
            else TILE(mc33_tiling10_1_2, 8);
        }
        break;
    case 11: TILE(mc33_tiling11, 4); break;
    case 12:
        if (test_face(m, c, mc33_test12[cfg][0])) {
            if (test_face(m, c, mc33_test12[cfg][1])) TILE(mc33_tiling12_1_1c, 4);
            else TILE(mc33_tiling12_2, 8);
        } else {
            if (test_face(m, c, mc33_test12[cfg][1])) TILE(mc33_tiling12_2c, 8);
            else if (test_interior(m, c, 12, mc33_test12[cfg][3], mc33_test12[cfg][2])) TILE(mc33_tiling12_1_1, 4);
            else TILE(mc33_tiling12_1_2, 8);
        }
        break;
    case 13:
        for (int i = 0; i < 6; i++)
            if (test_face(m, c, mc33_test13[cfg][i]))
                sub += 1 << i;
        sub = mc33_subconfig13[sub];
        if (sub < 0) {
            /* a combination of face decisions no trilinear field has;
             * cannot happen with exact decisions (see test_face) */
            if (m->info)
                m->info->impossible_cells++;
        } else if (sub == 0) TILE(mc33_tiling13_1, 4);
        else if (sub <= 6) TILE2(mc33_tiling13_2, sub - 1, 6);
        else if (sub <= 18) TILE2(mc33_tiling13_3, sub - 7, 10);
        else if (sub <= 22) TILE2(mc33_tiling13_4, sub - 19, 12);
        else if (sub <= 26) {
            int s5 = sub - 23;
            if (test_interior(m, c, 13, mc33_tiling13_5_1[cfg][s5][0], mc33_test13[cfg][6]))
                TILE2(mc33_tiling13_5_1, s5, 6);
            else
                TILE2(mc33_tiling13_5_2, s5, 10);
        } else if (sub <= 38) TILE2(mc33_tiling13_3c, sub - 27, 10);
        else if (sub <= 44) TILE2(mc33_tiling13_2c, sub - 39, 6);
        else TILE(mc33_tiling13_1c, 4);  /* 45 */
        break;
    case 14: TILE(mc33_tiling14, 4); break;
    default: break;
    }
}

/* Pack the signs of row (y, z) of the box, points b0[0]..b1[0], into words
 * (bit i: point b0[0] + i is above the level). */
static void row_bits(const mc_ctx *m, size_t y, size_t z, uint64_t *w, size_t nw)
{
    if (m->rowflag && !m->rowflag[z * m->sy + y]) {
        memset(w, 0, nw * sizeof *w);
        return;
    }
    const float *p = m->d + z * m->sxy + y * m->sx + m->b0[0];
    size_t n = m->ax;
    if (m->level_is_float) {
        const float g = (float)m->level;
        size_t k = 0;
#if defined(__SSE2__)
        const __m128 gv = _mm_set1_ps(g);
        for (; 64 * k + 64 <= n; k++) {
            const float *q = p + 64 * k;
            uint64_t bits = 0;
            for (int i = 0; i < 16; i++)
                bits |= (uint64_t)_mm_movemask_ps(_mm_cmpgt_ps(_mm_loadu_ps(q + 4 * i), gv)) << (4 * i);
            w[k] = bits;
        }
#endif
        for (; k < nw; k++) {
            uint64_t bits = 0;
            size_t i0 = 64 * k, i1 = i0 + 64 < n ? i0 + 64 : n;
            for (size_t i = i0; i < i1; i++)
                bits |= (uint64_t)(p[i] > g) << (i - i0);
            w[k] = bits;
        }
    } else {
        /* the comparison of the cell values, in double */
        const double gd = m->level;
        for (size_t k = 0; k < nw; k++) {
            uint64_t bits = 0;
            size_t i0 = 64 * k, i1 = i0 + 64 < n ? i0 + 64 : n;
            for (size_t i = i0; i < i1; i++)
                bits |= (uint64_t)((double)p[i] > gd) << (i - i0);
            w[k] = bits;
        }
    }
}

static void load_cell(const mc_ctx *m, mc_cell *c)
{
    const float *p = m->d + c->z * m->sxy + c->y * m->sx + c->x;
    const size_t sx = m->sx, sxy = m->sxy;
    const double g = m->level;
    c->v[0] = (double)p[0] - g;
    c->v[1] = (double)p[1] - g;
    c->v[2] = (double)p[sx + 1] - g;
    c->v[3] = (double)p[sx] - g;
    c->v[4] = (double)p[sxy] - g;
    c->v[5] = (double)p[sxy + 1] - g;
    c->v[6] = (double)p[sxy + sx + 1] - g;
    c->v[7] = (double)p[sxy + sx] - g;
    c->center = NO_VERTEX;
}

/* The sweep over the box of m (set up by the caller). */
static sd_status sweep(mc_ctx *m, sd_error *err)
{
    size_t ax = m->ax, ay = m->ay;
    size_t nw = (ax + 63) / 64;
    size_t ncell_x = ax - 1;
    uint64_t *bits[2] = {calloc(ay * nw + 1, sizeof(uint64_t)), calloc(ay * nw + 1, sizeof(uint64_t))};
    for (int i = 0; i < 2; i++) {
        m->ex[i] = malloc(ax * ay * sizeof(uint32_t));
        m->ey[i] = malloc(ax * ay * sizeof(uint32_t));
    }
    m->ez = malloc(ax * ay * sizeof(uint32_t));
    sd_status st = SD_OK;
    if (!bits[0] || !bits[1] || !m->ex[0] || !m->ex[1] || !m->ey[0] || !m->ey[1] || !m->ez) {
        st = sd_fail(err, SD_EFAIL, "isosurface: out of memory (%zu x %zu slab tables)", ax, ay);
        goto done;
    }
    for (int i = 0; i < 2; i++) {
        memset(m->ex[i], 0xff, ax * ay * sizeof(uint32_t));
        memset(m->ey[i], 0xff, ax * ay * sizeof(uint32_t));
    }
    memset(m->ez, 0xff, ax * ay * sizeof(uint32_t));
    /* the mask of valid cells in the last word */
    uint64_t lastmask = (ncell_x % 64) ? ((uint64_t)1 << (ncell_x % 64)) - 1 : ~(uint64_t)0;
    size_t ncw = (ncell_x + 63) / 64;

    int lb = 0;                 /* bits[lb] = bottom layer */
    for (size_t y = 0; y < ay; y++)
        row_bits(m, m->b0[1] + y, m->b0[2], bits[lb] + y * nw, nw);
    m->bot = 0;
    m->base_bot = 0;
    for (size_t z = m->b0[2]; z < m->b1[2]; z++) {
        uint64_t *B = bits[lb], *T = bits[!lb];
        for (size_t y = 0; y < ay; y++)
            row_bits(m, m->b0[1] + y, z + 1, T + y * nw, nw);
        m->base_top = (uint32_t)m->nv;
        for (size_t y = 0; y + 1 < ay; y++) {
            const uint64_t *r00 = B + y * nw, *r10 = B + (y + 1) * nw;
            const uint64_t *r01 = T + y * nw, *r11 = T + (y + 1) * nw;
            for (size_t k = 0; k < ncw; k++) {
                /* points where the four rows disagree, and x-edges of row 00 that cross */
                uint64_t d0 = (r00[k] ^ r10[k]) | (r00[k] ^ r01[k]) | (r00[k] ^ r11[k]);
                uint64_t d1 = 0, n00 = 0;
                if (k + 1 < nw) {
                    d1 = (r00[k + 1] ^ r10[k + 1]) | (r00[k + 1] ^ r01[k + 1]) | (r00[k + 1] ^ r11[k + 1]);
                    n00 = r00[k + 1];
                }
                uint64_t sh00 = (r00[k] >> 1) | (n00 << 63);
                uint64_t act = d0 | (d0 >> 1) | (d1 << 63) | (r00[k] ^ sh00);
                if (k + 1 == ncw)
                    act &= lastmask;
                while (act) {
                    int b = __builtin_ctzll(act);
                    act &= act - 1;
                    mc_cell c;
                    c.x = m->b0[0] + 64 * k + (size_t)b;
                    c.y = m->b0[1] + y;
                    c.z = z;
                    load_cell(m, &c);
                    int index = (c.v[0] > 0) | (c.v[1] > 0) << 1 | (c.v[2] > 0) << 2 | (c.v[3] > 0) << 3 |
                                (c.v[4] > 0) << 4 | (c.v[5] > 0) << 5 | (c.v[6] > 0) << 6 | (c.v[7] > 0) << 7;
                    int cas = mc33_cases[index][0];
                    if (cas > 0) {
                        if (m->info)
                            m->info->active_cells++;
                        tile_cell(m, &c, cas, mc33_cases[index][1]);
                        if (m->oom) {
                            st = m->oom == 2 ? sd_fail(err, SD_EFAIL, "isosurface: more than 2^32 - 2 vertices")
                                             : sd_fail(err, SD_EFAIL, "isosurface: out of memory (%zu vertices, "
                                                       "%zu faces)", m->nv, m->nf);
                            goto done;
                        }
                    }
                }
            }
        }
        /* the top layer becomes the bottom one */
        lb = !lb;
        m->bot = !m->bot;
        m->base_bot = m->base_top;
    }
done:
    free(bits[0]);
    free(bits[1]);
    for (int i = 0; i < 2; i++) {
        free(m->ex[i]);
        free(m->ey[i]);
        m->ex[i] = m->ey[i] = NULL;
    }
    free(m->ez);
    m->ez = NULL;
    return st;
}

/* Find the box of points above the level, count the points equal to it,
 * reject non-finite values; rowflag[z * ny + y]: row (y, z) has a point
 * above the level. */
static sd_status scan(const float *d, const size_t dim[3], double level, const char *name, size_t lo[3],
                      size_t hi[3], size_t *inside, size_t *equal, uint8_t *rowflag, sd_error *err)
{
    size_t nx = dim[0], ny = dim[1], nz = dim[2];
    size_t cnt = 0, eq = 0;
    lo[0] = lo[1] = lo[2] = SIZE_MAX;
    hi[0] = hi[1] = hi[2] = 0;
    float g = (float)level;
    int exact = (double)g == level;
    const f32x4 gv = {g, g, g, g}, zero = {0, 0, 0, 0};
    for (size_t z = 0; z < nz; z++)
        for (size_t y = 0; y < ny; y++) {
            const float *p = d + (z * ny + y) * nx;
            size_t c = 0, e = 0, bad = 0, x = 0;
            if (exact) {
                /* above, equal, non-finite (x - x is NaN) */
                i32x4 vc = {0}, ve = {0}, vb = {0};
                for (; x + 4 <= nx; x += 4) {
                    f32x4 v = ld4(p + x);
                    vc -= (i32x4)(v > gv);
                    ve -= (i32x4)(v == gv);
                    vb -= (i32x4)((v - v) != zero);
                }
                for (int k = 0; k < 4; k++) {
                    c += (size_t)vc[k];
                    e += (size_t)ve[k];
                    bad += (size_t)vb[k];
                }
                for (; x < nx; x++) {
                    c += p[x] > g;
                    e += p[x] == g;
                    bad += !(p[x] - p[x] == 0.0f);
                }
            } else {
                for (; x < nx; x++) {
                    c += (double)p[x] > level;
                    e += (double)p[x] == level;
                    bad += !(p[x] - p[x] == 0.0f);
                }
            }
            if (bad) {
                for (x = 0; x < nx; x++)
                    if (!isfinite(p[x]))
                        return sd_fail(err, SD_EDATA, "%s: non-finite value at voxel (%zu, %zu, %zu)", name, x, y, z);
            }
            eq += e;
            rowflag[z * ny + y] = c != 0;
            if (!c)
                continue;
            cnt += c;
            size_t first = 0, last = nx - 1;
#if defined(__SSE2__)
            if (exact) {
                const __m128 gs = _mm_set1_ps(g);
                while (first + 4 <= nx && !_mm_movemask_ps(_mm_cmpgt_ps(_mm_loadu_ps(p + first), gs)))
                    first += 4;
                while (last >= 3 && !_mm_movemask_ps(_mm_cmpgt_ps(_mm_loadu_ps(p + last - 3), gs)))
                    last -= 4;
            }
#endif
            while (!((double)p[first] > level))
                first++;
            while (!((double)p[last] > level))
                last--;
            if (first < lo[0]) lo[0] = first;
            if (last > hi[0]) hi[0] = last;
            if (y < lo[1]) lo[1] = y;
            if (y > hi[1]) hi[1] = y;
            if (z < lo[2]) lo[2] = z;
            if (z > hi[2]) hi[2] = z;
        }
    *inside = cnt;
    *equal = eq;
    return SD_OK;
}

static sd_status extract(const float *data, const size_t dim[3], double level, const char *name, mc_ctx *m,
                         iso_info *info, sd_error *err)
{
    size_t lo[3], hi[3], inside = 0, equal = 0;
    memset(m, 0, sizeof *m);
    m->info = info;
    if (!isfinite(level))
        return sd_fail(err, SD_EUSAGE, "%s: level must be finite", name);
    if (!dim[0] || !dim[1] || !dim[2])
        return sd_fail(err, SD_EDATA, "%s: empty volume", name);
    uint8_t *rowflag = malloc(dim[1] * dim[2]);
    if (!rowflag)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    sd_status s = scan(data, dim, level, name, lo, hi, &inside, &equal, rowflag, err);
    if (!s && !inside)
        s = sd_fail(err, SD_EDATA, "%s: no voxel above level %g", name, level);
    if (s) {
        free(rowflag);
        return s;
    }
    int pad = 0;
    for (int a = 0; a < 3; a++)
        if (lo[a] == 0 || hi[a] == dim[a] - 1)
            pad = 1;
    /* the box: the inside points and one layer around them */
    size_t box_dim[3];
    long org[3];
    float *copy = NULL;
    for (int a = 0; a < 3; a++) {
        org[a] = (long)lo[a] - 1;
        box_dim[a] = hi[a] - lo[a] + 3;
    }
    if (pad) {
        /* copy the box, with the fill value where it leaves the volume */
        size_t n = box_dim[0] * box_dim[1] * box_dim[2];
        copy = malloc(n * sizeof *copy);
        if (!copy) {
            free(rowflag);
            return sd_fail(err, SD_EFAIL, "%s: out of memory (padding)", name);
        }
        float fill = level > 0.0 ? 0.0f : (float)(level - 1.0);
        for (size_t z = 0; z < box_dim[2]; z++)
            for (size_t y = 0; y < box_dim[1]; y++) {
                float *q = copy + (z * box_dim[1] + y) * box_dim[0];
                long zz = org[2] + (long)z, yy = org[1] + (long)y;
                if (zz < 0 || yy < 0 || zz >= (long)dim[2] || yy >= (long)dim[1]) {
                    for (size_t x = 0; x < box_dim[0]; x++)
                        q[x] = fill;
                    continue;
                }
                const float *p = data + ((size_t)zz * dim[1] + (size_t)yy) * dim[0];
                for (size_t x = 0; x < box_dim[0]; x++) {
                    long xx = org[0] + (long)x;
                    q[x] = (xx < 0 || xx >= (long)dim[0]) ? fill : p[xx];
                }
            }
        m->d = copy;
        m->sx = box_dim[0];
        m->sxy = box_dim[0] * box_dim[1];
        for (int a = 0; a < 3; a++) {
            m->org[a] = org[a];
            m->b0[a] = 0;
            m->b1[a] = box_dim[a] - 1;
        }
    } else {
        m->d = data;
        m->sx = dim[0];
        m->sxy = dim[0] * dim[1];
        m->rowflag = rowflag;
        m->sy = dim[1];
        for (int a = 0; a < 3; a++) {
            m->org[a] = 0;
            m->b0[a] = lo[a] - 1;
            m->b1[a] = hi[a] + 1;
        }
    }
    m->level = level;
    m->level_is_float = (double)(float)level == level;
    m->tie_joined = equal == 0;
    m->ax = m->b1[0] - m->b0[0] + 1;
    m->ay = m->b1[1] - m->b0[1] + 1;
    if (info) {
        info->inside = inside;
        info->equal = equal;
        info->padded = pad;
        info->cells = (box_dim[0] - 1) * (box_dim[1] - 1) * (box_dim[2] - 1);
        for (int a = 0; a < 3; a++) {
            info->lo[a] = org[a];
            info->hi[a] = org[a] + (long)box_dim[a] - 1;
        }
    }
    s = sweep(m, err);
    free(copy);
    free(rowflag);
    m->rowflag = NULL;
    if (!s) {
        size_t opened = open_double_walls(m);
        if (info)
            info->double_walls = opened;
    }
    free(m->flat);
    m->flat = NULL;
    if (s) {
        free(m->v);
        free(m->f);
        m->v = NULL;
        m->f = NULL;
    }
    return s;
}

/* Hand the vertex and face arrays of m over to out (mesh_free frees them),
 * mapping vertices through affine (if not NULL) and reversing the winding
 * if reflect. */
static sd_status to_mesh(mc_ctx *m, const double *affine, int reflect, mesh *out, sd_error *err)
{
    (void)err;
    memset(out, 0, sizeof *out);
    if (affine) {
        const double *A = affine;
        for (size_t i = 0; i < m->nv; i++) {
            double *p = m->v + 3 * i, x = p[0], y = p[1], z = p[2];
            for (int r = 0; r < 3; r++)
                p[r] = A[4 * r] * x + A[4 * r + 1] * y + A[4 * r + 2] * z + A[4 * r + 3];
        }
    }
    if (reflect)
        for (size_t i = 0; i < m->nf; i++) {
            uint32_t t = m->f[3 * i + 1];
            m->f[3 * i + 1] = m->f[3 * i + 2];
            m->f[3 * i + 2] = t;
        }
    /* shrink to size (a failed shrink keeps the larger block) */
    double *v = m->nv ? realloc(m->v, 3 * m->nv * sizeof *v) : NULL;
    uint32_t *f = m->nf ? realloc(m->f, 3 * m->nf * sizeof *f) : NULL;
    out->v = v ? v : m->v;
    out->f = f ? f : m->f;
    out->nv = m->nv;
    out->nf = m->nf;
    m->v = NULL;
    m->f = NULL;
    return SD_OK;
}

sd_status iso_extract_grid(const float *data, const size_t dim[3], double level, const char *name, mesh *out,
                           iso_info *info, sd_error *err)
{
    mc_ctx m;
    if (info)
        memset(info, 0, sizeof *info);
    sd_status s = extract(data, dim, level, name, &m, info, err);
    if (s)
        return s;
    return to_mesh(&m, NULL, 0, out, err);
}

sd_status iso_extract(const volume *v, double level, const char *name, mesh *out, iso_info *info, sd_error *err)
{
    if (info)
        memset(info, 0, sizeof *info);
    const float *data = v->data;
    float *conv = NULL;
    size_t n = v->dim[0] * v->dim[1] * v->dim[2];
    if (v->type == VOLUME_LABEL) {
        conv = malloc((n ? n : 1) * sizeof *conv);
        if (!conv)
            return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
        const uint16_t *l = v->data;
        for (size_t i = 0; i < n; i++)
            conv[i] = (float)l[i];
        data = conv;
    } else if (v->type != VOLUME_FLOAT) {
        return sd_fail(err, SD_EDATA, "%s: unsupported volume type", name);
    }
    const double *A = v->affine;
    double det = A[0] * (A[5] * A[10] - A[6] * A[9]) - A[1] * (A[4] * A[10] - A[6] * A[8]) +
                 A[2] * (A[4] * A[9] - A[5] * A[8]);
    if (!isfinite(det) || det == 0.0) {
        free(conv);
        return sd_fail(err, SD_EDATA, "%s: singular affine", name);
    }
    mc_ctx m;
    sd_status s = extract(data, v->dim, level, name, &m, info, err);
    free(conv);
    if (s)
        return s;
    if (info)
        info->reflected = det < 0;
    return to_mesh(&m, v->affine, det < 0, out, err);
}
