#include "contact.h"

#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "contact_bvh.h"
#include "contact_law.h"
#include "contact_rim.h"
#include "tables.h"
#include "worker.h"

struct contact_surface {
    size_t nf;              /* faces of the mesh */
    size_t ne;              /* elements: faces of nonzero area */
    double *elem;           /* 8 per element: centroid, unit normal, area, r_e = max |V_i - C_e| (body frame) */
    double *off;            /* 9 per element: its vertices relative to the centroid, V_i - C_e */
    double rmax;            /* largest r_e */
    uint32_t *elem_face;    /* mesh face of each element */
    double *fn;             /* 3 per mesh face: unit normal (zero for a degenerate face) */
    double *tfn;            /* 3 per tree triangle (leaf order): its unit normal, fn of its face */
    double lo[3], hi[3];    /* box of the element centroids */
    double *rim_tri;        /* 3 per tree triangle (leaf order): its vertices' distances from the rim */
    double *rim_min;        /* per tree triangle: the least of those three */
    double *rim_elem;       /* per element: the mean of its vertices' distances from the rim */
    contact_bvh bvh;
};

sd_status contact_params_load(const json_t *constants, const char *where, contact_params *p, sd_error *err)
{
    double E, nu;
    sd_status s;
    memset(p, 0, sizeof *p);
    if ((s = constants_value(constants, "contact", "layer_thickness", "mm", &p->h, where, err)) ||
        (s = constants_value(constants, "contact", "youngs_modulus", "MPa", &E, where, err)) ||
        (s = constants_value(constants, "contact", "poisson_ratio", "1", &nu, where, err)) ||
        (s = constants_value(constants, "contact", "contact_point_lambda", "1", &p->lambda, where, err)) ||
        (s = constants_value(constants, "contact", "tangent_continuation", "1", &p->tangent_fraction, where, err)) ||
        (s = constants_value(constants, "contact", "damping", "N s/mm^3", &p->damping, where, err)) ||
        (s = constants_value(constants, "contact", "friction_coefficient", "1", &p->mu, where, err)) ||
        (s = constants_value(constants, "contact", "friction_regularisation_velocity", "mm/s", &p->vbar, where, err)))
        return s;
    if (!(p->h > 0) || !(E > 0) || !(nu > -1 && nu < 0.5))
        return sd_fail(err, SD_EDATA, "%s: contact: need h > 0, E > 0 and -1 < nu < 0.5", where);
    p->c = contact_layer_stiffness(E, nu, p->h);
    p->search_distance = 4 * p->h;
    const json_t *sec = json_object_get(constants, "contact");
    if (json_object_get(sec, "search_distance") &&
        (s = constants_value(constants, "contact", "search_distance", "mm", &p->search_distance, where, err)))
        return s;
    if (json_object_get(sec, "rim_fade") &&
        (s = constants_value(constants, "contact", "rim_fade", "mm", &p->rim_fade, where, err)))
        return s;
    p->nonlinear = 1;
    p->mode = CONTACT_TWO_PASS;
    sd_error e;
    if (contact_params_check(p, &e))
        return sd_fail(err, SD_EDATA, "%s: contact: %s", where, e.msg);
    return SD_OK;
}

sd_status contact_params_check(const contact_params *p, sd_error *err)
{
    if (!(p->h > 0 && isfinite(p->h)))
        return sd_fail(err, SD_EUSAGE, "layer thickness h must be positive");
    if (!(p->c > 0 && isfinite(p->c)))
        return sd_fail(err, SD_EUSAGE, "layer stiffness c must be positive");
    if (!(p->lambda >= 0 && p->lambda <= 1))
        return sd_fail(err, SD_EUSAGE, "contact point lambda must be in [0, 1]");
    if (!(p->tangent_fraction > 0 && p->tangent_fraction < 1))
        return sd_fail(err, SD_EUSAGE, "tangent fraction must be in (0, 1)");
    if (!(p->damping >= 0 && isfinite(p->damping)))
        return sd_fail(err, SD_EUSAGE, "damping must be >= 0");
    if (!(p->mu >= 0 && isfinite(p->mu)))
        return sd_fail(err, SD_EUSAGE, "friction coefficient must be >= 0");
    if (!(p->vbar > 0 && isfinite(p->vbar)))
        return sd_fail(err, SD_EUSAGE, "friction regularisation velocity must be positive");
    if (!(p->search_distance > 0 && isfinite(p->search_distance)))
        return sd_fail(err, SD_EUSAGE, "search distance must be positive");
    if (!(p->rim_fade >= 0 && isfinite(p->rim_fade)))
        return sd_fail(err, SD_EUSAGE, "rim fade must be >= 0 mm");
    if (p->partial_elements != 0 && p->partial_elements != 1)
        return sd_fail(err, SD_EUSAGE, "partial_elements must be 0 or 1");
    if (p->lanes != 0 && p->lanes != 2 && p->lanes != 4)
        return sd_fail(err, SD_EUSAGE, "lanes must be 0, 2 or 4");
    if (p->mode != CONTACT_TWO_PASS && p->mode != CONTACT_MC1_MASTER && p->mode != CONTACT_TZ_MASTER)
        return sd_fail(err, SD_EUSAGE, "unknown contact mode");
    return SD_OK;
}

void contact_surface_free(contact_surface *s)
{
    if (!s)
        return;
    free(s->elem);
    free(s->off);
    free(s->elem_face);
    free(s->fn);
    free(s->tfn);
    free(s->rim_tri);
    free(s->rim_elem);
    free(s->rim_min);
    contact_bvh_free(&s->bvh);
    free(s);
}

size_t contact_surface_faces(const contact_surface *s)
{
    return s->nf;
}

sd_status contact_surface_new(const mesh *m, const char *name, contact_surface **out, sd_error *err)
{
    *out = NULL;
    if (m->nf == 0)
        return sd_fail(err, SD_EDATA, "%s: the mesh has no faces", name);
    for (size_t i = 0; i < 3 * m->nv; i++)
        if (!isfinite(m->v[i]))
            return sd_fail(err, SD_EDATA, "%s: vertex %zu has a non-finite coordinate", name, i / 3);
    for (size_t i = 0; i < 3 * m->nf; i++)
        if (m->f[i] >= m->nv)
            return sd_fail(err, SD_EDATA, "%s: face %zu refers to vertex %u of %zu", name, i / 3, m->f[i], m->nv);
    contact_surface *s = calloc(1, sizeof *s);
    if (!s)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    s->nf = m->nf;
    s->elem = malloc(8 * m->nf * sizeof *s->elem);
    s->off = malloc(9 * m->nf * sizeof *s->off);
    s->elem_face = malloc(m->nf * sizeof *s->elem_face);
    s->fn = calloc(3 * m->nf, sizeof *s->fn);
    s->rim_elem = malloc(m->nf * sizeof *s->rim_elem);
    double *rim = malloc(m->nv * sizeof *rim);
    if (!s->elem || !s->off || !s->elem_face || !s->fn || !s->rim_elem || !rim) {
        free(rim);
        contact_surface_free(s);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    for (int k = 0; k < 3; k++) {
        s->lo[k] = INFINITY;
        s->hi[k] = -INFINITY;
    }
    sd_status st = contact_bvh_build(m, name, &s->bvh, err);
    if (!st)
        st = contact_rim_distance(m, name, rim, err);
    if (st) {
        free(rim);
        contact_surface_free(s);
        return st;
    }
    /* Elements in the order of the tree's leaves (the faces of nonzero
     * area, spatially sorted): consecutive rays are coherent, so the other
     * surface's tree and the cache stay warm in the processor's caches. */
    for (size_t j = 0; j < s->bvh.ntris; j++) {
        uint32_t f = s->bvh.face[j];
        const double *a = m->v + 3 * (size_t)m->f[3 * (size_t)f], *b = m->v + 3 * (size_t)m->f[3 * (size_t)f + 1],
                     *c = m->v + 3 * (size_t)m->f[3 * (size_t)f + 2];
        vec3 e1 = vec3_make(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
        vec3 e2 = vec3_make(c[0] - a[0], c[1] - a[1], c[2] - a[2]);
        vec3 cr = vec3_cross(e1, e2);           /* eq. 3.3 */
        double len = vec3_norm(cr);
        if (!(len > 0))
            continue;
        double *e = s->elem + 8 * s->ne, *o = s->off + 9 * s->ne, r2 = 0;
        for (int k = 0; k < 3; k++)
            e[k] = (a[k] + b[k] + c[k]) / 3;
        e[3] = cr.x / len;
        e[4] = cr.y / len;
        e[5] = cr.z / len;
        e[6] = 0.5 * len;
        for (int q = 0; q < 3; q++) {
            const double *v = q == 0 ? a : q == 1 ? b : c;
            double d2 = 0;
            for (int k = 0; k < 3; k++) {
                o[3 * q + k] = v[k] - e[k];
                d2 += o[3 * q + k] * o[3 * q + k];
            }
            r2 = d2 > r2 ? d2 : r2;
        }
        e[7] = sqrt(r2);
        s->rmax = e[7] > s->rmax ? e[7] : s->rmax;
        memcpy(s->fn + 3 * (size_t)f, e + 3, 3 * sizeof(double));
        for (int k = 0; k < 3; k++) {
            if (e[k] < s->lo[k])
                s->lo[k] = e[k];
            if (e[k] > s->hi[k])
                s->hi[k] = e[k];
        }
        s->rim_elem[s->ne] = (rim[m->f[3 * (size_t)f]] + rim[m->f[3 * (size_t)f + 1]] + rim[m->f[3 * (size_t)f + 2]]) / 3;
        s->elem_face[s->ne++] = f;
    }
    if (s->ne == 0) {
        free(rim);
        contact_surface_free(s);
        return sd_fail(err, SD_EDATA, "%s: every face has zero area", name);
    }
    s->tfn = malloc(3 * s->bvh.ntris * sizeof *s->tfn);
    s->rim_tri = malloc(3 * s->bvh.ntris * sizeof *s->rim_tri);
    s->rim_min = malloc(s->bvh.ntris * sizeof *s->rim_min);
    if (!s->tfn || !s->rim_tri || !s->rim_min) {
        free(rim);
        contact_surface_free(s);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    for (size_t j = 0; j < s->bvh.ntris; j++) {
        const uint32_t *fv = m->f + 3 * (size_t)s->bvh.face[j];
        memcpy(s->tfn + 3 * j, s->fn + 3 * (size_t)s->bvh.face[j], 3 * sizeof(double));
        for (int q = 0; q < 3; q++)
            s->rim_tri[3 * j + q] = rim[fv[q]];
        s->rim_min[j] = fmin(fmin(rim[fv[0]], rim[fv[1]]), rim[fv[2]]);
    }
    free(rim);
    *out = s;
    return SD_OK;
}

/* The kinematics of one pass, all in the slave frame. */
typedef struct {
    mat3 R;                 /* slave <- master: x_S = R x_M + t */
    double t[3];
    vec3 a, w, b;           /* master velocity relative to the slave at x: a + w x (x - b) */
    vec3 ref;               /* moment reference: the MC1 frame origin */
    double sign;            /* force on MC1 = sign * force on the master */
} pass_kin;

typedef struct {
    size_t active, tangent;
    double area, max_pen, pen_area, fn;
    vec3 F, M, cop_num;     /* on MC1, slave frame; cop_num = sum F_n C_k */
    size_t warm, cold;      /* elements answered from the cache, and renewed */
} pass_sums;

/* b's sums added to a's: a pass is summed unit by unit (UNIT elements,
 * run_unit), always in the units' order, so that one thread and the
 * two of contact_cache_set_threads give the same bits. */
static void sums_add(pass_sums *a, const pass_sums *b)
{
    a->active += b->active;
    a->tangent += b->tangent;
    a->area += b->area;
    a->max_pen = b->max_pen > a->max_pen ? b->max_pen : a->max_pen;
    a->pen_area += b->pen_area;
    a->fn += b->fn;
    a->F = vec3_add(a->F, b->F);
    a->M = vec3_add(a->M, b->M);
    a->cop_num = vec3_add(a->cop_num, b->cop_num);
    a->warm += b->warm;
    a->cold += b->cold;
}

/* Can any master ray reach the slave? Box of the master's centroids,
 * grown by the longest reach g of a ray (either way), moved into the
 * slave frame. */
static int pass_may_touch(const contact_surface *Ms, const contact_surface *S, const pass_kin *k, double g)
{
    if (S->bvh.ntris == 0)
        return 0;
    double c[3], h[3];
    for (int i = 0; i < 3; i++) {
        c[i] = 0.5 * (Ms->lo[i] + Ms->hi[i]);
        h[i] = 0.5 * (Ms->hi[i] - Ms->lo[i]) + g;
    }
    for (int i = 0; i < 3; i++) {
        double ci = k->R.m[i][0] * c[0] + k->R.m[i][1] * c[1] + k->R.m[i][2] * c[2] + k->t[i];
        double hi = fabs(k->R.m[i][0]) * h[0] + fabs(k->R.m[i][1]) * h[1] + fabs(k->R.m[i][2]) * h[2];
        if (ci + hi < S->bvh.lo[i] || ci - hi > S->bvh.hi[i])
            return 0;
    }
    return 1;
}

/* The cache of one pass. A certificate (made at some pose) lists the
 * slave triangles within the radius r of its element's ray segment, with
 * a lower bound lb of each one's distance from that segment, and holds
 * while the segment has moved by M < r since; only the triangles with
 * lb <= M then need a test, and none while M < lb[0] (an element near
 * the slave but out of contact costs no test). M is bounded through an
 * epoch, a pose from which the cache counts the motion of the rays: a
 * point p of element i's segment moves by at most sigma reach_i + |w|
 * from there (epoch_motion; reach_i bounds |p - c| over the segment), and
 * M <= m0 + that bound now, m0 being
 * the bound when the certificate was made. A new epoch starts when the
 * newest has seen a motion of r / EPOCHS; EPOCHS are alive at a time, so
 * that certificates stay valid until their own bound runs out (renewed
 * gradually, not all at once), and m0 is small. What is checked for
 * every element (epoch, reach, slack: one array each, read LANES at a
 * time) is apart from the rest of a certificate (read only for elements
 * near the slave). */
enum { CERT_MAX = 16, EPOCHS = 4 };
typedef struct {
    float m0;               /* M <= m0 + the element's bound in its epoch (rounded up) */
    int32_t n;              /* slave triangles (leaf order) that may come within the radius of the
                             * ray's segment, behind and ahead; -1: more than CERT_MAX, search the tree */
} cert_head;

typedef struct {
    uint32_t id;            /* 0: not alive */
    mat3 R0;
    double t0[3];
    double orth;            /* max |R0^T R0 - I| */
} epoch;

typedef struct {
    epoch ep[EPOCHS];       /* epoch ids are EPOCHS n + their slot */
    int cur;                /* the newest epoch */
    uint32_t next_id;
    double search, back;    /* the segments the certificates cover: ahead, most behind */
    size_t ne;
    uint32_t *epoch;        /* per element: the id of its certificate's epoch (0: none) */
    float *reach;           /* per element: the largest |p - c| over its segment in the master frame (c: the
                             * master box's centre; rounded up), for the search and back below */
    double reach_max;       /* the largest of them */
    float *slack;           /* per element: min(r, lb[0]) - m0 rounded down (-inf: the list overflowed):
                             * while the epoch's bound of the element's motion stays below it, no triangle
                             * can meet the ray, and the rest need not be read */
    cert_head *head;
    uint32_t *list;         /* CERT_MAX per element */
    uint32_t *first;        /* per element: list[0]; and lb[0], lb[1] (below): what a warm pass reads of
                             * most certificates, apart from the rest (fewer cache lines) */
    float *lb0, *lb1;
    float *lb;              /* CERT_MAX per element, ascending with list (rounded down): triangle list[k]
                             * needs a test only once the motion M may reach lb[k]; below lb[0] the
                             * element needs no test at all */
} pass_cache;

struct contact_cache {
    double radius;
    pass_cache pass[2];
    pass_sums *units;           /* the units' sums when two threads share an evaluation */
    size_t nunits;
    size_t warm[2], cold[2];    /* per pass */
    worker *helper;             /* takes units beside the caller (contact_cache_set_threads) */
};

/* The motion of the master's rays (in the slave frame) between the epoch
 * pose and k: a point p of a ray segment moves by (R - R0)(p - c) + w, w
 * = (R - R0) c + t - t0, with c the centre of the master's box, so by at
 * most sigma |p - c| + |w|, sigma = ||R - R0||_2. For rotations sigma =
 * ||R0^T R - I||_2 = 2 sin(theta/2) = sqrt(3 - tr R0^T R) (grown a
 * little for rounding); for anything less orthogonal, the Frobenius
 * norm, a bound for every matrix. */
typedef struct {
    double sigma, w;
} motion;

/* max |R^T R - I|: how far R is from a rotation */
static double orth_error(const mat3 *R)
{
    double orth = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            double g = -(double)(i == j);
            for (int l = 0; l < 3; l++)
                g += R->m[l][i] * R->m[l][j];
            orth = fabs(g) > orth ? fabs(g) : orth;
        }
    return orth;
}

/* orth: orth_error(&k->R) */
static motion epoch_motion(const contact_surface *Ms, const epoch *ep, const pass_kin *k, double orth)
{
    double c[3], fro = 0, w[3], tr = 0;
    for (int i = 0; i < 3; i++)
        c[i] = 0.5 * (Ms->lo[i] + Ms->hi[i]);
    for (int i = 0; i < 3; i++) {
        w[i] = k->t[i] - ep->t0[i];
        for (int j = 0; j < 3; j++) {
            double e = k->R.m[i][j] - ep->R0.m[i][j];
            fro += e * e;
            w[i] += e * c[j];
            tr += ep->R0.m[i][j] * k->R.m[i][j];
        }
    }
    double sig = sqrt(fro);
    if (orth < 1e-12 && ep->orth < 1e-12) {
        double rot = sqrt(fmax(0, 3 - tr) + 1e-13) + 1e-12;
        sig = rot < sig ? rot : sig;
    }
    return (motion){sig, sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])};
}

static float float_up(double v)
{
    float f = (float)v;
    return (double)f < v ? nextafterf(f, INFINITY) : f;
}

static float float_down(double v)
{
    float f = (float)v;
    return (double)f > v ? nextafterf(f, -INFINITY) : f;
}

/* The part of a triangle where an affine penetration is positive: vertex
 * offsets o (9, from the centroid), vertex values u, area A. Returns the
 * integral U of max(0, u) over the triangle and sets *Ap (area of the
 * part) and P (its pressure centroid, the u-weighted mean point, relative
 * to the centroid). On a triangle with vertex values w_i, the integral of
 * u is A (w_0 + w_1 + w_2)/3 and that of x u is A/12 (sum w_i X_i +
 * (sum w_i)(sum X_i)); one positive vertex a: the part is the triangle
 * of a and the zeros on its two edges; two: the whole less the negative
 * triangle at the third. 0 when no vertex is positive. */
static inline double positive_part(const double *o, const double u[3], double A, double *Ap, double P[3])
{
    int pos = (u[0] > 0) + (u[1] > 0) + (u[2] > 0);
    if (pos == 0)
        return 0;
    double full = u[0] + u[1] + u[2];
    if (pos == 3) {
        *Ap = A;
        for (int k = 0; k < 3; k++)
            P[k] = (u[0] * o[k] + u[1] * o[3 + k] + u[2] * o[6 + k]) / (4 * full);
        return A * full / 3;
    }
    /* the odd vertex: the one positive (pos 1) or the one not (pos 2) */
    int a = pos == 1 ? (u[0] > 0 ? 0 : u[1] > 0 ? 1 : 2) : (u[0] <= 0 ? 0 : u[1] <= 0 ? 1 : 2);
    int b = (a + 1) % 3, c = (a + 2) % 3;
    double db = u[a] - u[b], dc = u[a] - u[c], q = 1 / (db * dc);
    double sb = u[a] * dc * q, sc = u[a] * db * q;                  /* zeros on the edges a-b, a-c */
    double As = A * sb * sc, Us = As * u[a] * (1.0 / 3), G[3];       /* the small triangle at a */
    for (int k = 0; k < 3; k++) {
        double oa = o[3 * a + k], qb = oa + sb * (o[3 * b + k] - oa), qc = oa + sc * (o[3 * c + k] - oa);
        G[k] = 0.25 * (2 * oa + qb + qc);                           /* its pressure centroid */
    }
    if (pos == 1) {
        *Ap = As;
        memcpy(P, G, sizeof G);
        return Us;
    }
    double U = A * full * (1.0 / 3) - Us, iU = 1 / U;
    *Ap = A - As;
    for (int k = 0; k < 3; k++)
        P[k] = (A * (1.0 / 12) * (u[0] * o[k] + u[1] * o[3 + k] + u[2] * o[6 + k]) - Us * G[k]) * iU;
    return U;
}

/* What the data-parallel loops of contact_lanes.h read and write. */
enum { W_LIST, W_TREE, W_RENEW, W_PLAIN, W_DONE };     /* a work item's test: see run_pass_body */
enum { SLOTS = 4, SUM_N = 13, LANES_MAX = 4 };     /* sums: F, M, sum F_n C_k (3 each), F_n, area, A u; then max u */
typedef struct {
    double R[9], T[3];      /* slave <- master */
    double s, tmax_test;    /* the search distance; tmax of the ray test */
    const double *elem, *ray;
    const uint32_t *first;  /* the certificates' first listed triangles */
    const uint32_t *list;   /* and their lists (CERT_MAX per element) */
    const uint32_t *face;   /* the slave tree's mesh face of each leaf-order triangle */
} lane_rays;
typedef struct {
    double *u, *A, *C[3], *n[3];    /* per active element (or work item): u, A_k, C_e, n_e (slave frame) */
} lane_active;
typedef struct {
    const uint32_t *wi;     /* a chunk's work items: their elements */
    const int *wnt;         /* and how many of their listed triangles to test */
    unsigned char *wmode;   /* set to W_DONE */
    uint8_t *wq;            /* per item: where its results are in the buffers below */
    long long *ok;          /* the buffers, in whole lanes: active (-1) or not (0), */
    uint32_t *li;           /* the slave triangle (leaf order) hit, */
    lane_active r;          /* and u, A_k, C_e, n_e */
} lane_items;
typedef struct {
    const uint32_t *epoch;  /* pass_cache's arrays */
    const float *reach, *slack;
    uint32_t eid[EPOCHS];   /* the live epochs' ids (0: none) and bounds of the motion since */
    double esig[EPOCHS], ew[EPOCHS];
} lane_heads;
typedef struct {
    int nonlinear, moving;
    double c, h, tangent_fraction, lambda, damping, sign;
    double a[3], w[3], b[3], ref[3];    /* pass_kin's velocity field and moment reference */
} lane_force;

#define LANES 2
#define LANE_TARGET
#include "contact_lanes.h"
#undef LANES
#undef LANE_TARGET
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define CONTACT_AVX2 1
#define LANES 4
#define LANE_TARGET __attribute__((target("avx2")))
#include "contact_lanes.h"
#undef LANES
#undef LANE_TARGET
#endif

/* The lanes a pass uses: p->lanes if this processor has them, else the
 * widest it has. */
static int pass_lanes(const contact_params *p)
{
#ifdef CONTACT_AVX2
    if (p->lanes != 2 && __builtin_cpu_supports("avx2"))
        return 4;
#else
    (void)p;
#endif
    return 2;
}

/* Does a master element of normal n face the slave triangle of ray record
 * r (its normal, unnormalised, at r + 3)? */
static inline int facing(const double n[3], const double *r)
{
    return n[0] * r[3] + n[1] * r[4] + n[2] * r[5] < 0;
}

/* c active elements' quantities from src at j to dst at na (c a constant
 * where it is called, so that the copies are inlined). */
static inline __attribute__((always_inline)) void active_take(const lane_active *dst, size_t na,
                                                             const lane_active *src, size_t j, size_t c)
{
    /* the pointers first, in registers (a memcpy may alias anything in memory) */
    double *const u = dst->u + na, *const A = dst->A + na, *const C0 = dst->C[0] + na, *const C1 = dst->C[1] + na,
                  *const C2 = dst->C[2] + na, *const n0 = dst->n[0] + na, *const n1 = dst->n[1] + na,
                  *const n2 = dst->n[2] + na;
    const double *const su = src->u + j, *const sA = src->A + j, *const sC0 = src->C[0] + j,
                 *const sC1 = src->C[1] + j, *const sC2 = src->C[2] + j, *const sn0 = src->n[0] + j,
                 *const sn1 = src->n[1] + j, *const sn2 = src->n[2] + j;
    const size_t b = c * sizeof *u;
    memcpy(u, su, b);
    memcpy(A, sA, b);
    memcpy(C0, sC0, b);
    memcpy(C1, sC1, b);
    memcpy(C2, sC2, b);
    memcpy(n0, sn0, b);
    memcpy(n1, sn1, b);
    memcpy(n2, sn2, b);
}

/* An active element's details (contact_elements). */
static void element_active(contact_element *E, int tangent, double u, double fn, const double Ck[3], double A,
                           int partial)
{
    E->active = 1;
    E->tangent = tangent;
    E->u = u;
    E->fn = fn;
    memcpy(E->point, Ck, sizeof E->point);
    E->area = A;
    E->partial = partial;
}

/* The body of a pass; inlined into run_pass_fast (no details: the hot
 * path) and run_pass_el (per-element details), so that the compiler can
 * drop what the hot path does not need. */
/* The pass's cache at this pose, before its elements are run (on one or
 * two threads): forget certificates made for other rays, and start a new
 * epoch here once the newest has seen a motion of r / EPOCHS. NULL: no
 * cache for this pass. */
static pass_cache *pass_cache_at(const contact_surface *Ms, const contact_params *p, const pass_kin *k,
                                 contact_cache *cache, int which)
{
    if (!cache || cache->pass[which].ne != Ms->ne)
        return NULL;
    pass_cache *pc = &cache->pass[which];
    const double s = p->search_distance, back = p->partial_elements ? Ms->rmax : 0, r = cache->radius;
    if (pc->search != s || pc->back != back) {
        for (int e = 0; e < EPOCHS; e++)
            pc->ep[e].id = 0;       /* other rays: nothing holds */
        /* each segment's reach from c, from L behind its centroid to s ahead (L: its own reach
         * behind with partial elements, else 0): the larger at its two ends, since the distance
         * from c is convex along a segment */
        for (size_t e = 0; e < Ms->ne; e++) {
            const double *el = Ms->elem + 8 * e, L = p->partial_elements ? el[7] : 0;
            double a2 = 0, b2 = 0;
            for (int k = 0; k < 3; k++) {
                const double x = el[k] - 0.5 * (Ms->lo[k] + Ms->hi[k]);
                a2 += (x + L * el[3 + k]) * (x + L * el[3 + k]);
                b2 += (x - s * el[3 + k]) * (x - s * el[3 + k]);
            }
            pc->reach[e] = float_up(sqrt(a2 > b2 ? a2 : b2) * (1 + 1e-12));
        }
        pc->reach_max = 0;
        for (size_t e = 0; e < Ms->ne; e++)
            pc->reach_max = pc->reach[e] > pc->reach_max ? pc->reach[e] : pc->reach_max;
    }
    const double orth = orth_error(&k->R);
    double Dcur = INFINITY;
    if (pc->ep[pc->cur].id) {
        const motion m = epoch_motion(Ms, &pc->ep[pc->cur], k, orth);
        Dcur = m.sigma * pc->reach_max + m.w;       /* the most any ray has moved */
    }
    if (!(Dcur < r / EPOCHS)) {
        /* a new epoch at this pose in place of the oldest */
        int e = pc->ep[pc->cur].id ? (pc->cur + 1) % EPOCHS : pc->cur;
        if (++pc->next_id >= UINT32_MAX / EPOCHS)
            pc->next_id = 1;
        pc->ep[e].id = EPOCHS * pc->next_id + (uint32_t)e;
        pc->ep[e].R0 = k->R;
        memcpy(pc->ep[e].t0, k->t, sizeof pc->ep[e].t0);
        pc->ep[e].orth = orth;
        pc->cur = e;
        pc->search = s;
        pc->back = back;
    }
    return pc;
}

/* A pass runs its elements in chunks (of whole lanes); the threads share
 * them in units of a few chunks. */
enum { CHUNK = 128, UNIT = 2 * CHUNK };

/* One pass at one pose, what all its elements share: the master and
 * slave, the kinematics, the cache as pass_cache_at left it (read only
 * but for the certificates of the elements being run), the motion since
 * each live epoch, and whether any ray can reach the slave. */
typedef struct {
    const contact_surface *Ms, *S;
    const pass_kin *k;
    pass_cache *pc;
    double r;
    motion mo[EPOCHS];
    int touch;
} pass_at;

/* The body of a pass over its elements [e0, e1) (e0 a multiple of CHUNK). */
static inline __attribute__((always_inline)) void
run_pass_body(const contact_surface *Ms, const contact_surface *S, const contact_params *p, const pass_kin *k,
              pass_sums *o, contact_element *el, pass_cache *pc, double r, const motion *mo, int touch, size_t e0,
              size_t e1)
{
    memset(o, 0, sizeof *o);
    if (el) {
        for (size_t f = 0; f < Ms->nf; f++) {
            memset(&el[f], 0, sizeof el[f]);
            el[f].slave_face = -1;
        }
    }
    const double s = p->search_distance;
    const int partial = p->partial_elements;
    if (!el && !touch)
        return;
    const double R00 = k->R.m[0][0], R01 = k->R.m[0][1], R02 = k->R.m[0][2], R10 = k->R.m[1][0], R11 = k->R.m[1][1],
                 R12 = k->R.m[1][2], R20 = k->R.m[2][0], R21 = k->R.m[2][1], R22 = k->R.m[2][2];
    const double T0 = k->t[0], T1 = k->t[1], T2 = k->t[2];
    const double lam = p->lambda, xt = p->tangent_fraction, pc_ = p->c, ph = p->h, damp = p->damping, mu = p->mu,
                 vbar = p->vbar, fade = p->rim_fade;
    const int nonlin = p->nonlinear;
    const int moving = damp > 0 || mu > 0;
    const double ax = k->a.x, ay = k->a.y, az = k->a.z, wx = k->w.x, wy = k->w.y, wz = k->w.z, bx = k->b.x,
                 by = k->b.y, bz = k->b.z, refx = k->ref.x, refy = k->ref.y, refz = k->ref.z, sg = k->sign;
    const double *elem = Ms->elem, *tfn = S->tfn, *ray = S->bvh.ray;
    /* In chunks: first find the active elements (the ray queries), then
     * their forces; two short loops keep more independent work in flight.
     * The active elements go to arrays (one per quantity, padded to whole
     * slots), which the force loop without friction takes in lanes. */
    size_t ai[CHUNK + SLOTS];
    uint32_t ali[CHUNK + SLOTS];    /* the slave triangle (leaf order) each active element's ray hit */
    int apart[CHUNK + SLOTS];
    double au[CHUNK + SLOTS], aA[CHUNK + SLOTS], aC[3][CHUNK + SLOTS], an[3][CHUNK + SLOTS];
    double F[3] = {0, 0, 0}, M[3] = {0, 0, 0}, cop[3] = {0, 0, 0}, fn_sum = 0, area = 0, pen_area = 0, max_pen = 0;
    double sum[SUM_N][SLOTS] = {{0}};     /* the force loop's slots without friction */
    const int lanes = pass_lanes(p);
    const lane_rays lr = {{R00, R01, R02, R10, R11, R12, R20, R21, R22}, {T0, T1, T2}, s, s * (1 + 1e-12),
                          Ms->elem, S->bvh.ray, pc ? pc->first : NULL, pc ? pc->list : NULL, S->bvh.face};
    lane_active act = {au, aA, {aC[0], aC[1], aC[2]}, {an[0], an[1], an[2]}};
    const lane_force lf = {nonlin, moving, pc_, ph, xt, lam, damp, sg, {ax, ay, az}, {wx, wy, wz}, {bx, by, bz},
                           {refx, refy, refz}};
    size_t active = 0, tangent = 0, nwarm = 0, ncold = 0;
    /* a chunk's results of hit_single and hit_multi (in whole vectors), per item at wq */
    uint8_t wq[CHUNK];
    _Static_assert(CHUNK <= 256, "wq holds a chunk's positions");
    long long sok[CHUNK];
    uint32_t sli[CHUNK];
    double su[CHUNK], sA[CHUNK], sC[3][CHUNK], sn[3][CHUNK];
    /* the certificates' arrays, the live epochs' ids and motion bounds */
    lane_heads lh = {0};
    if (pc) {
        lh = (lane_heads){.epoch = pc->epoch, .reach = pc->reach, .slack = pc->slack};
        for (int e = 0; e < EPOCHS; e++) {
            lh.eid[e] = pc->ep[e].id;
            lh.esig[e] = mo[e].sigma;
            lh.ew[e] = mo[e].w;
        }
    }
    /* Per chunk: (1) from the certificates (head_keep in lanes, then one by
     * one), the elements that need a test at all and what test: the first nt
     * triangles of the list, a tree search under a valid certificate (its
     * list overflowed), a new certificate, or (no cache) a tree search; (2)
     * the elements with listed triangles to test in lanes, those with one
     * (hit_single) and those with more (hit_multi): each lane the scalar
     * arithmetic of the transform and of contact_tri_hit2, so the same
     * bits; (3) the others one by one; (4) the active ones in element order
     * to the force loop's arrays. */
    for (size_t i0 = e0; i0 < e1; i0 += CHUNK) {
        size_t i1 = i0 + CHUNK < e1 ? i0 + CHUNK : e1, na = 0;
        uint32_t wi[CHUNK], wli[CHUNK];
        int wnt[CHUNK];
        unsigned char wmode[CHUNK], wok[CHUNK];
        /* the results of work item w go to the lanes' buffers (at wq[w]) or,
         * tested one by one, to the force loop's arrays at w; then to their
         * place among the active ones (na <= w) */
        size_t nw = 0, pk[CHUNK], np = 0;     /* pk: the items with one listed triangle to test */
        size_t pm[CHUNK], nm = 0;             /* pm: those with more */
        if (pc) {
            /* the elements that the cheap bound of the motion since their certificates leaves,
             * with that bound (the arrays are padded to whole lanes with elements it always
             * leaves: dropped from the end) */
            uint32_t keep[CHUNK + LANES_MAX];     /* CHUNK is whole lanes: nv <= CHUNK */
            double kb[CHUNK + LANES_MAX];
            size_t nv = (i1 - i0 + (size_t)lanes - 1) / (size_t)lanes * (size_t)lanes, nk;
#ifdef CONTACT_AVX2
            if (lanes == 4)
                nk = head_keep_x4(&lh, i0, nv, keep, kb);
            else
#endif
                nk = head_keep_x2(&lh, i0, nv, keep, kb);
            while (nk > 0 && keep[nk - 1] >= i1)
                nk--;
            nwarm += (i1 - i0) - nk;
            /* without branches on the data, as far as it goes: which elements need a test is
             * as good as random to a predictor (pc's arrays in locals: the byte stores may alias) */
            const cert_head *const head = pc->head;
            const float *const lb0 = pc->lb0, *const lb1 = pc->lb1, *const lbs = pc->lb;
            for (size_t x = 0; x < nk; x++) {
                const size_t i = keep[x];
                const cert_head *fc = &head[i];
                const double Mb = fc->m0 + kb[x];
                const int valid = Mb < r;       /* else the epoch is gone, or the motion beyond the radius */
                const int listed = valid && fc->n >= 0;     /* else the list overflowed: the tree */
                /* the first nt listed triangles may be within reach (lb is +inf past the list) */
                int nt = (lb0[i] <= Mb) + (lb1[i] <= Mb);
                if (nt == 2 && listed) {
                    const float *lb = lbs + CERT_MAX * i;
                    while (nt < CERT_MAX && lb[nt] <= Mb)
                        nt++;
                }
                nt = listed ? nt : 0;
                nwarm += (size_t)valid;
                wi[nw] = (uint32_t)i;
                wnt[nw] = nt;
                wmode[nw] = (unsigned char)(listed ? W_LIST : valid ? W_TREE : W_RENEW);
                pk[np] = nw;            /* the items with one listed triangle: for the lanes (below) */
                np += (size_t)(listed && nt == 1);
                pm[nm] = nw;
                nm += (size_t)(listed && nt > 1);
                nw += (size_t)!(listed && nt == 0);     /* none within reach: inactive */
            }
        } else {
            for (size_t i = i0; i < i1; i++) {
                wi[nw] = (uint32_t)i;
                wnt[nw] = 0;
                wmode[nw++] = W_PLAIN;
            }
        }
        const int singles = pc && !partial;     /* the lanes run (and W_DONE items exist) */
        const lane_items it = {wi, wnt, wmode, wq, sok, sli, {su, sA, {sC[0], sC[1], sC[2]}, {sn[0], sn[1], sn[2]}}};
        if (singles) {
            size_t q = 0;
#ifdef CONTACT_AVX2
            if (lanes == 4)
                q = hit_single_x4(&lr, pk, np, 0, &it);
#endif
            q += hit_single_x2(&lr, pk + q, np - q, q, &it);   /* an odd one left: the scalar test */
            size_t qm = 0;
#ifdef CONTACT_AVX2
            if (lanes == 4)
                qm = hit_multi_x4(&lr, pm, nm, q, &it);
#endif
            hit_multi_x2(&lr, pm + qm, nm - qm, q + qm, &it);
        }
        for (size_t w = 0; w < nw; w++) {
            const int mode = wmode[w];
            if (mode == W_DONE)
                continue;
            wok[w] = 0;
            const size_t i = wi[w];
            const int nt = wnt[w];
            const double *e = elem + 8 * i;
            const double L = partial ? e[7] : 0;
            double C[3], n[3], d[3];
            C[0] = R00 * e[0] + R01 * e[1] + R02 * e[2] + T0;
            C[1] = R10 * e[0] + R11 * e[1] + R12 * e[2] + T1;
            C[2] = R20 * e[0] + R21 * e[1] + R22 * e[2] + T2;
            n[0] = R00 * e[3] + R01 * e[4] + R02 * e[5];
            n[1] = R10 * e[3] + R11 * e[4] + R12 * e[5];
            n[2] = R20 * e[3] + R21 * e[4] + R22 * e[5];
            d[0] = -n[0];
            d[1] = -n[1];
            d[2] = -n[2];
            contact_hit2 h = {s, -L, -1, -1, UINT32_MAX, UINT32_MAX};
            if (mode == W_LIST) {
                contact_tri_list2(&S->bvh, pc->list + CERT_MAX * i, nt, C, d, &h);
            } else if (mode == W_RENEW) {
                cert_head *fc = &pc->head[i];
                ncold++;
                uint32_t x[CERT_MAX];
                double lb[CERT_MAX];
                /* the whole segment, from L behind the centroid to s ahead */
                double ob[3] = {C[0] - L * d[0], C[1] - L * d[1], C[2] - L * d[2]};
                int nx = contact_bvh_near_lb(&S->bvh, ob, d, s + L, r, x, lb, CERT_MAX);
                pc->epoch[i] = pc->ep[pc->cur].id;
                fc->m0 = float_up(mo[pc->cur].sigma * pc->reach[i] + mo[pc->cur].w);
                fc->n = nx;
                pc->slack[i] = -INFINITY;
                if (nx >= 0) {
                    /* only a triangle that the segment meets can be hit, and its bound is below
                     * zero (near_lb's margins cover the hit test's tolerances) */
                    uint32_t xm[CERT_MAX];
                    int nm = 0;
                    for (int q = 0; q < nx; q++) {
                        xm[nm] = x[q];
                        nm += lb[q] <= 0;
                    }
                    contact_tri_list2(&S->bvh, xm, nm, C, d, &h);
                    /* the hits first: later tests then stop at their distances (the order never
                     * changes the answer, the least (t, face) ahead and greatest behind) */
                    int q0 = 0;
                    for (int w = 0; w < 2; w++) {
                        uint32_t want = w ? h.lback : h.li;
                        for (int q = q0; q < nx && (w ? h.hback : h.hit) >= 0; q++)
                            if (x[q] == want) {
                                double l = lb[q];
                                x[q] = x[q0];
                                lb[q] = lb[q0];
                                x[q0] = want;
                                lb[q0++] = l;
                                break;
                            }
                    }
                    /* ascending lower bounds (stable: the hits stay first among equals); a
                     * triangle then needs a test only once the motion since this pose may reach it */
                    uint32_t *lx = pc->list + CERT_MAX * i;
                    float *th = pc->lb + CERT_MAX * i;
                    for (int q = 0; q < nx; q++) {
                        float f = float_down(lb[q]);
                        int j = q;
                        for (; j > 0 && th[j - 1] > f; j--) {
                            th[j] = th[j - 1];
                            lx[j] = lx[j - 1];
                        }
                        th[j] = f;
                        lx[j] = x[q];
                    }
                    for (int q = nx; q < CERT_MAX; q++)
                        th[q] = INFINITY;   /* never within reach */
                    pc->first[i] = nx > 0 ? lx[0] : 0;
                    pc->lb0[i] = th[0];
                    pc->lb1[i] = th[1];
                    pc->slack[i] = float_down((nx > 0 && th[0] < r ? th[0] : r) - (double)fc->m0);
                } else {
                    contact_bvh_ray2(&S->bvh, C, d, &h);
                }
            } else {
                contact_bvh_ray2(&S->bvh, C, d, &h);    /* W_TREE, W_PLAIN */
            }
            if (el) {
                contact_element *E = &el[Ms->elem_face[i]];
                memcpy(E->origin, C, sizeof C);
                memcpy(E->dir, d, sizeof d);
                E->slave_face = h.hit;
                E->t = h.hit >= 0 ? h.best : 0;
            }
            /* the slave triangle that decides: the hit ahead if it faces the master (SPEC), else
             * (partial elements) the nearest behind if it faces, the centroid then outside.
             * Facing: n_e . N < 0 with N the triangle's normal in its ray record (the edges' cross
             * product, the unit normal's direction), as hit_single tests it */
            uint32_t li = h.li;
            double u = h.best;
            if (!(h.hit >= 0 && facing(n, ray + 12 * (size_t)li))) {
                if (!partial || h.hback < 0 || !facing(n, ray + 12 * (size_t)h.lback))
                    continue;   /* not facing: C_e is outside the slave */
                li = h.lback;
                u = h.bback;
            }
            wli[w] = li;
            const double *nf = tfn + 3 * (size_t)li;
            const double cs = n[0] * nf[0] + n[1] * nf[1] + n[2] * nf[2];     /* cos of the angle, negated */
            double A = e[6];
            int part = 0;
            /* |u_i - u| <= r_e tan(theta), cos theta = -cs: all three vertices penetrate when
             * u >= r_e tan(theta), none when u <= -r_e tan(theta); else look */
            const int near_edge = (u <= 0 || partial) && u * u * cs * cs < e[7] * e[7] * (1 - cs * cs);
            if (u <= 0 && !near_edge)
                continue;
            if (partial && near_edge) {
                /* n_f in the master frame; u_i = u + o_i . n_f / (n_e . n_f) */
                double m0 = R00 * nf[0] + R10 * nf[1] + R20 * nf[2], m1 = R01 * nf[0] + R11 * nf[1] + R21 * nf[2],
                       m2 = R02 * nf[0] + R12 * nf[1] + R22 * nf[2];
                const double *ov = Ms->off + 9 * i, ics = 1 / cs;
                double ui[3];
                for (int q = 0; q < 3; q++)
                    ui[q] = u + (ov[3 * q] * m0 + ov[3 * q + 1] * m1 + ov[3 * q + 2] * m2) * ics;
                if (u <= 0 || ui[0] < 0 || ui[1] < 0 || ui[2] < 0) {
                    double Ap, P[3], U = positive_part(ov, ui, A, &Ap, P);
                    if (!(U > 0 && Ap > 0))
                        continue;
                    A = Ap;
                    u = U / Ap;
                    C[0] += R00 * P[0] + R01 * P[1] + R02 * P[2];
                    C[1] += R10 * P[0] + R11 * P[1] + R12 * P[2];
                    C[2] += R20 * P[0] + R21 * P[1] + R22 * P[2];
                    part = 1;
                }
            }
            wok[w] = 1;
            apart[w] = part;
            au[w] = u;
            aA[w] = A;
            for (int q = 0; q < 3; q++) {
                aC[q][w] = C[q];
                an[q][w] = n[q];
            }
        }
        for (size_t w = 0; w < nw; w++) {
            if (singles && wmode[w] == W_DONE) {
                const size_t j = wq[w];
                /* mostly a run of active items from the lanes, at consecutive positions: by four */
                uint32_t modes;
                _Static_assert(sizeof modes == 4, "four items' modes in one word");
                size_t c = 4;
                if (!(w + 4 <= nw && (memcpy(&modes, wmode + w, 4), modes == W_DONE * 0x01010101u) &&
                      wq[w + 3] == j + 3 && wq[w + 1] == j + 1 && wq[w + 2] == j + 2 &&
                      (sok[j] & sok[j + 1] & sok[j + 2] & sok[j + 3]))) {
                    if (!sok[j])
                        continue;
                    c = 1;
                }
                for (size_t l = 0; l < c; l++) {
                    ai[na + l] = wi[w + l];
                    ali[na + l] = sli[j + l];
                    apart[na + l] = 0;
                }
                if (c == 4)
                    active_take(&act, na, &it.r, j, 4);
                else
                    active_take(&act, na, &it.r, j, 1);
                na += c;
                w += c - 1;
                continue;
            }
            if (!wok[w])
                continue;
            ai[na] = wi[w];
            ali[na] = wli[w];
            if (na < w) {
                apart[na] = apart[w];
                active_take(&act, na, &act, w, 1);
            }
            na++;
        }
        if (fade > 0) {
            /* the rim fade (contact.h): A_k times the weights of the master centroid's and the
             * hit's distances from their rims; the hit's interpolated over its triangle from the
             * vertices' (capped at the fade width, where the weight is 1 anyway) */
            size_t k = 0;
            for (size_t j = 0; j < na; j++) {
                const double dm = Ms->rim_elem[ai[j]];
                if (dm < fade || S->rim_min[ali[j]] < fade) {     /* else the weight is 1 */
                    const double *rr = ray + 12 * (size_t)ali[j], *dv = S->rim_tri + 3 * (size_t)ali[j];
                    double q[3];
                    for (int c = 0; c < 3; c++)
                        q[c] = aC[c][j] - au[j] * an[c][j] - rr[c];     /* the hit C_e - u n_e, from v0 */
                    double b1 = rr[6] * q[0] + rr[7] * q[1] + rr[8] * q[2],
                           b2 = rr[9] * q[0] + rr[10] * q[1] + rr[11] * q[2];
                    double d0 = dv[0] < fade ? dv[0] : fade, d1 = dv[1] < fade ? dv[1] : fade,
                           d2 = dv[2] < fade ? dv[2] : fade;
                    double wgt = contact_rim_weight((1 - b1 - b2) * d0 + b1 * d1 + b2 * d2, fade) *
                                 contact_rim_weight(dm, fade);
                    if (!(wgt > 0))
                        continue;
                    aA[j] *= wgt;
                }
                if (k < j) {
                    ai[k] = ai[j];
                    apart[k] = apart[j];
                    au[k] = au[j];
                    aA[k] = aA[j];
                    for (int c = 0; c < 3; c++) {
                        aC[c][k] = aC[c][j];
                        an[c][k] = an[c][j];
                    }
                }
                k++;
            }
            na = k;
        }
        int tn[CHUNK + SLOTS];
        if (!(mu > 0)) {
            /* no friction: the lanes; padded with elements that add zeros */
            size_t nz = (na + SLOTS - 1) / SLOTS * SLOTS;
            for (size_t j = na; j < nz; j++) {
                au[j] = aA[j] = 0;
                for (int q = 0; q < 3; q++)
                    aC[q][j] = an[q][j] = 0;
            }
            double efn[CHUNK + SLOTS], eK[3][CHUNK + SLOTS], *const eKp[3] = {eK[0], eK[1], eK[2]};
#ifdef CONTACT_AVX2
            if (lanes == 4)
                force_sum_x4(&lf, nz, &act, sum, tn, &tangent, el ? efn : NULL, eKp);
            else
#endif
                force_sum_x2(&lf, nz, &act, sum, tn, &tangent, el ? efn : NULL, eKp);
            if (el)
                for (size_t j = 0; j < na; j++) {
                    const double Ck[3] = {eK[0][j], eK[1][j], eK[2][j]};
                    element_active(&el[Ms->elem_face[ai[j]]], tn[j], au[j], efn[j], Ck, aA[j], apart[j]);
                }
            active += na;
            continue;
        }
        for (size_t j = 0; j < na; j++) {
            const double u = au[j], A = aA[j], C[3] = {aC[0][j], aC[1][j], aC[2][j]},
                         n[3] = {an[0][j], an[1][j], an[2][j]};
            int tan;
            double Fn = contact_spring_force(nonlin, pc_, ph, xt, A, u, &tan);
            tangent += (size_t)tan;
            double Ck[3] = {C[0] - lam * u * n[0], C[1] - lam * u * n[1], C[2] - lam * u * n[2]};   /* eq. 3.45 */
            double fm[3] = {0, 0, 0};   /* friction on the master */
            if (moving) {
                double x[3] = {Ck[0] - bx, Ck[1] - by, Ck[2] - bz};
                double v[3] = {ax + wy * x[2] - wz * x[1], ay + wz * x[0] - wx * x[2], az + wx * x[1] - wy * x[0]};
                double vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
                Fn += damp * A * vn;               /* eq. 2.37: du/dt = v . n_e (v: master rel. slave) */
                Fn = Fn > 0 ? Fn : 0;              /* eq. 2.38 */
                if (mu > 0) {
                    double vt[3] = {v[0] - vn * n[0], v[1] - vn * n[1], v[2] - vn * n[2]};
                    double sp = sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2]);
                    if (sp > 0) {
                        double g = -contact_friction_force(mu, Fn, sp, vbar) / sp;   /* eq. 2.39 */
                        for (int q = 0; q < 3; q++)
                            fm[q] = g * vt[q];
                    }
                }
            }
            double fx = sg * (fm[0] - Fn * n[0]), fy = sg * (fm[1] - Fn * n[1]), fz = sg * (fm[2] - Fn * n[2]);
            double rx = Ck[0] - refx, ry = Ck[1] - refy, rz = Ck[2] - refz;
            F[0] += fx;                                                      /* eq. 2.42 */
            F[1] += fy;
            F[2] += fz;
            M[0] += ry * fz - rz * fy;                                       /* eq. 2.41, 2.43 */
            M[1] += rz * fx - rx * fz;
            M[2] += rx * fy - ry * fx;
            cop[0] += Fn * Ck[0];
            cop[1] += Fn * Ck[1];
            cop[2] += Fn * Ck[2];
            fn_sum += Fn;
            area += A;
            pen_area += A * u;
            max_pen = u > max_pen ? u : max_pen;
            if (el)
                element_active(&el[Ms->elem_face[ai[j]]], tan, u, Fn, Ck, A, apart[j]);
        }
        active += na;
    }
    o->warm = nwarm;
    o->cold = ncold;
    /* the slots (zero with friction, which runs on the scalar sums), in a fixed order */
    double tot[SUM_N - 1];
    for (int q = 0; q < SUM_N - 1; q++)
        tot[q] = (sum[q][0] + sum[q][1]) + (sum[q][2] + sum[q][3]);
    for (int q = 0; q < 3; q++) {
        F[q] += tot[q];
        M[q] += tot[3 + q];
        cop[q] += tot[6 + q];
    }
    fn_sum += tot[9];
    area += tot[10];
    pen_area += tot[11];
    for (int l = 0; l < SLOTS; l++)
        max_pen = sum[SUM_N - 1][l] > max_pen ? sum[SUM_N - 1][l] : max_pen;
    o->F = vec3_make(F[0], F[1], F[2]);
    o->M = vec3_make(M[0], M[1], M[2]);
    o->cop_num = vec3_make(cop[0], cop[1], cop[2]);
    o->fn = fn_sum;
    o->active = active;
    o->tangent = tangent;
    o->area = area;
    o->pen_area = pen_area;
    o->max_pen = max_pen;
}

static void run_pass_fast(const pass_at *a, const contact_params *p, pass_sums *o, size_t e0, size_t e1)
{
    run_pass_body(a->Ms, a->S, p, a->k, o, NULL, a->pc, a->r, a->mo, a->touch, e0, e1);
}

static void run_pass_el(const contact_surface *Ms, const contact_surface *S, const contact_params *p, const pass_kin *k,
                        pass_sums *o, contact_element *el)
{
    run_pass_body(Ms, S, p, k, o, el, NULL, 0, NULL, 1, 0, Ms->ne);
}

sd_status contact_cache_new(const contact_surface *mc1, const contact_surface *tz, double radius, contact_cache **out,
                            sd_error *err)
{
    *out = NULL;
    if (!(radius > 0 && isfinite(radius)))
        return sd_fail(err, SD_EUSAGE, "contact cache radius must be positive");
    contact_cache *c = calloc(1, sizeof *c);
    if (!c)
        return sd_fail(err, SD_EFAIL, "out of memory for the contact cache");
    c->radius = radius;
    const contact_surface *masters[2] = {mc1, tz};
    c->nunits = (mc1->ne + UNIT - 1) / UNIT + (tz->ne + UNIT - 1) / UNIT;
    c->units = malloc((c->nunits ? c->nunits : 1) * sizeof *c->units);
    if (!c->units) {
        free(c);
        return sd_fail(err, SD_EFAIL, "out of memory for the contact cache");
    }
    for (int i = 0; i < 2; i++) {
        c->pass[i].ne = masters[i]->ne;
        c->pass[i].head = calloc(masters[i]->ne, sizeof *c->pass[i].head);
        /* padded to whole lanes: no epoch, so head_keep always leaves them */
        const size_t np = (masters[i]->ne + LANES_MAX - 1) / LANES_MAX * LANES_MAX;
        c->pass[i].epoch = calloc(np, sizeof *c->pass[i].epoch);
        c->pass[i].reach = calloc(np, sizeof *c->pass[i].reach);
        c->pass[i].slack = calloc(np, sizeof *c->pass[i].slack);
        c->pass[i].list = malloc(CERT_MAX * masters[i]->ne * sizeof *c->pass[i].list);
        c->pass[i].lb = malloc(CERT_MAX * masters[i]->ne * sizeof *c->pass[i].lb);
        c->pass[i].first = calloc(masters[i]->ne, sizeof *c->pass[i].first);
        c->pass[i].lb0 = malloc(masters[i]->ne * sizeof *c->pass[i].lb0);
        c->pass[i].lb1 = malloc(masters[i]->ne * sizeof *c->pass[i].lb1);
        if (!c->pass[i].head || !c->pass[i].epoch || !c->pass[i].reach || !c->pass[i].slack || !c->pass[i].list ||
            !c->pass[i].lb || !c->pass[i].first || !c->pass[i].lb0 || !c->pass[i].lb1) {
            contact_cache_free(c);
            return sd_fail(err, SD_EFAIL, "out of memory for the contact cache");
        }
        for (size_t e = 0; e < masters[i]->ne; e++)
            c->pass[i].lb0[e] = c->pass[i].lb1[e] = INFINITY;     /* read (not used) before a first certificate */
        c->pass[i].search = NAN;    /* the reaches are set for the first pass's rays */
    }
    *out = c;
    return SD_OK;
}

void contact_cache_free(contact_cache *c)
{
    if (!c)
        return;
    worker_free(c->helper);
    free(c->units);
    for (int i = 0; i < 2; i++) {
        free(c->pass[i].head);
        free(c->pass[i].epoch);
        free(c->pass[i].reach);
        free(c->pass[i].slack);
        free(c->pass[i].list);
        free(c->pass[i].lb);
        free(c->pass[i].first);
        free(c->pass[i].lb0);
        free(c->pass[i].lb1);
    }
    free(c);
}

sd_status contact_cache_set_threads(contact_cache *c, int threads, sd_error *err)
{
    if (threads < 1 || threads > 2)
        return sd_fail(err, SD_EUSAGE, "contact threads must be 1 or 2, not %d", threads);
    if (threads == 1) {
        worker_free(c->helper);
        c->helper = NULL;
        return SD_OK;
    }
    return c->helper ? SD_OK : worker_new(&c->helper, err);
}

void contact_cache_stats(const contact_cache *c, size_t *warm, size_t *cold)
{
    *warm = c->warm[0] + c->warm[1];
    *cold = c->cold[0] + c->cold[1];
}

static void kinematics(const contact_motion *m, int mc1_master, pass_kin *k)
{
    mat3 R = xform_rot(m->pose);
    vec3 t = xform_trans(m->pose);
    if (mc1_master) {       /* slave TZ: the ground frame */
        k->R = R;
        k->t[0] = t.x;
        k->t[1] = t.y;
        k->t[2] = t.z;
        k->a = m->v;
        k->w = mat3_apply(R, m->w);
        k->b = t;
        k->ref = t;
        k->sign = 1;
    } else {                /* slave MC1: TZ seen from MC1 moves with -R^T v - w x x */
        mat3 Rt = mat3_transpose(R);
        vec3 ti = vec3_scale(mat3_apply(Rt, t), -1);
        k->R = Rt;
        k->t[0] = ti.x;
        k->t[1] = ti.y;
        k->t[2] = ti.z;
        k->a = vec3_scale(mat3_apply(Rt, m->v), -1);
        k->w = vec3_scale(m->w, -1);
        k->b = vec3_make(0, 0, 0);
        k->ref = vec3_make(0, 0, 0);
        k->sign = -1;
    }
}

/* Pass sums in the slave frame -> TZ frame (in place). */
static void sums_to_tz(pass_sums *o, int slave_is_tz, const contact_motion *m)
{
    if (slave_is_tz)
        return;
    mat3 R = xform_rot(m->pose);
    vec3 t = xform_trans(m->pose);
    o->F = mat3_apply(R, o->F);
    o->M = mat3_apply(R, o->M);
    o->cop_num = vec3_axpy(o->fn, t, mat3_apply(R, o->cop_num));
}

static void finish(const pass_sums *a, const pass_sums *b, const contact_motion *m, contact_result *r)
{
    /* a alone, or the two-pass mean of a and b */
    memset(r, 0, sizeof *r);
    double w = b ? 0.5 : 1;
    r->active = a->active + (b ? b->active : 0);
    r->tangent = a->tangent + (b ? b->tangent : 0);
    double area = a->area + (b ? b->area : 0), pen = a->pen_area + (b ? b->pen_area : 0);
    double fn = a->fn + (b ? b->fn : 0);
    r->area = w * area;
    r->normal_force = w * fn;
    r->max_pen = b && b->max_pen > a->max_pen ? b->max_pen : a->max_pen;
    r->mean_pen = area > 0 ? pen / area : 0;
    r->force = vec3_scale(b ? vec3_add(a->F, b->F) : a->F, w);
    r->moment = vec3_scale(b ? vec3_add(a->M, b->M) : a->M, w);
    vec3 cn = b ? vec3_add(a->cop_num, b->cop_num) : a->cop_num;
    r->cop = fn > 0 ? vec3_scale(cn, 1 / fn) : vec3_make(0, 0, 0);
    mat3 Rt = mat3_transpose(xform_rot(m->pose));
    r->force_mc1 = mat3_apply(Rt, r->force);
    r->moment_mc1 = mat3_apply(Rt, r->moment);
}

/* The pass at this pose: its cache brought to this pose (pass_cache_at),
 * the epochs' motions, whether it can touch. */
static void pass_at_pose(pass_at *a, const contact_surface *Ms, const contact_surface *S, const contact_params *p,
                         const pass_kin *k, contact_cache *cache, int which)
{
    memset(a, 0, sizeof *a);
    a->Ms = Ms;
    a->S = S;
    a->k = k;
    a->pc = pass_cache_at(Ms, p, k, cache, which);
    a->r = a->pc ? cache->radius : 0;
    if (a->pc) {
        const double orth = orth_error(&k->R);
        for (int e = 0; e < EPOCHS; e++)
            a->mo[e] = a->pc->ep[e].id ? epoch_motion(Ms, &a->pc->ep[e], k, orth) : (motion){INFINITY, INFINITY};
    }
    a->touch = pass_may_touch(Ms, S, k, p->search_distance + (p->partial_elements ? Ms->rmax : 0));
}

/* The units of both passes (pass 0's first), claimed by the caller from
 * the front and, with a helper, by the helper from the back, until they
 * meet: each unit mostly keeps to one thread (and its certificates to one
 * core's cache), and the meeting point follows the work. Each unit writes
 * its own sums and its elements' certificates only, so who runs which
 * never changes the result. */
typedef struct {
    const contact_params *p;
    const pass_at *at[2];
    size_t nunit[2], total;
    _Atomic uint64_t span;  /* the units not yet claimed: front << 32 | back (one past) */
    pass_sums *us;          /* per unit */
} eval_job;

/* Unit v of a pass: its elements [v UNIT, (v + 1) UNIT). */
static void run_unit(const pass_at *a, const contact_params *p, size_t v, pass_sums *o)
{
    const size_t e0 = v * UNIT;
    run_pass_fast(a, p, o, e0, e0 + UNIT < a->Ms->ne ? e0 + UNIT : a->Ms->ne);
}

static void eval_unit(const eval_job *j, size_t u)
{
    const int i = u >= j->nunit[0];
    run_unit(j->at[i], j->p, i ? u - j->nunit[0] : u, &j->us[u]);
}

/* from_back 0: the caller's side, 1: the helper's */
static void eval_claim(eval_job *j, int from_back)
{
    uint64_t sp = atomic_load_explicit(&j->span, memory_order_relaxed);
    for (;;) {
        const uint64_t lo = sp >> 32, hi = sp & 0xffffffffu;
        if (lo >= hi)
            return;
        const uint64_t next = from_back ? (lo << 32 | (hi - 1)) : ((lo + 1) << 32 | hi);
        if (atomic_compare_exchange_weak_explicit(&j->span, &sp, next, memory_order_relaxed, memory_order_relaxed))
            eval_unit(j, (size_t)(from_back ? hi - 1 : lo));
    }
}

static void eval_helper(void *arg)
{
    eval_claim(arg, 1);
}

void contact_eval(const contact_surface *mc1, const contact_surface *tz, const contact_params *p,
                  const contact_motion *m, contact_cache *cache, contact_result *total, contact_result pass[2])
{
    pass_sums s[2];
    memset(s, 0, sizeof s);
    const int run[2] = {p->mode != CONTACT_TZ_MASTER, p->mode != CONTACT_MC1_MASTER};
    const contact_surface *master[2] = {mc1, tz}, *slave[2] = {tz, mc1};
    pass_kin k[2];
    pass_at at[2];
    eval_job job = {.p = p};
    for (int i = 0; i < 2; i++)
        if (run[i]) {
            kinematics(m, i == 0, &k[i]);
            pass_at_pose(&at[i], master[i], slave[i], p, &k[i], cache, i);
            job.at[i] = &at[i];
            job.nunit[i] = (master[i]->ne + UNIT - 1) / UNIT;
        }
    job.total = job.nunit[0] + job.nunit[1];
    if (cache && cache->helper && job.total > 1 && job.total <= cache->nunits) {
        /* both threads claim units until they meet; then the sums in the units' order */
        atomic_init(&job.span, (uint64_t)0 << 32 | job.total);
        job.us = cache->units;
        worker_post(cache->helper, eval_helper, &job);
        eval_claim(&job, 0);
        worker_wait(cache->helper);
    }
    for (int i = 0; i < 2; i++)
        for (size_t v = 0; v < job.nunit[i]; v++) {
            pass_sums o;
            if (job.us)
                o = job.us[i ? job.nunit[0] + v : v];
            else
                run_unit(&at[i], p, v, &o);
            if (v == 0)
                s[i] = o;
            else
                sums_add(&s[i], &o);
        }
    for (int i = 0; i < 2; i++)
        if (run[i]) {
            if (cache) {
                cache->warm[i] += s[i].warm;
                cache->cold[i] += s[i].cold;
            }
            sums_to_tz(&s[i], i == 0, m);
        }
    if (run[0] && run[1])
        finish(&s[0], &s[1], m, total);
    else
        finish(run[0] ? &s[0] : &s[1], NULL, m, total);
    if (pass) {
        for (int i = 0; i < 2; i++) {
            if (run[i])
                finish(&s[i], NULL, m, &pass[i]);
            else
                memset(&pass[i], 0, sizeof pass[i]);
        }
    }
}

void contact_elements(const contact_surface *mc1, const contact_surface *tz, const contact_params *p,
                      const contact_motion *m, int mc1_master, contact_element *el)
{
    pass_kin k;
    pass_sums s;
    kinematics(m, mc1_master, &k);
    run_pass_el(mc1_master ? mc1 : tz, mc1_master ? tz : mc1, p, &k, &s, el);
}
