#include "triple_index.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------ point sets */

typedef struct {
    uint64_t code;
    double d2;
    uint32_t i;
} cell_item;

static int cell_item_cmp(const void *a, const void *b)
{
    const cell_item *x = a, *y = b;
    if (x->code != y->code)
        return x->code < y->code ? -1 : 1;
    if (x->d2 != y->d2)
        return x->d2 < y->d2 ? -1 : 1;
    return x->i < y->i ? -1 : (x->i > y->i);
}

void tri_set_free(tri_set *s)
{
    free(s->p);
    free(s->nrm);
    free(s->start);
    free(s->nbr);
    memset(s, 0, sizeof *s);
}

/* Points of a grid of cell h over lo..: counting sort into cells. */
typedef struct {
    double lo[3], h;
    size_t n[3];
    size_t *start;      /* cells + 1 */
    uint32_t *item;
} pt_grid;

static size_t pt_cell(const pt_grid *g, const double *p, int a)
{
    double c = floor((p[a] - g->lo[a]) / g->h);
    if (!(c >= 0))
        return 0;
    if (c >= (double)g->n[a])
        return g->n[a] - 1;
    return (size_t)c;
}

static int pt_grid_build(pt_grid *g, const double *p, size_t n, double h)
{
    memset(g, 0, sizeof *g);
    double hi[3];
    for (int a = 0; a < 3; a++) {
        g->lo[a] = INFINITY;
        hi[a] = -INFINITY;
    }
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) {
            g->lo[a] = fmin(g->lo[a], p[3 * i + a]);
            hi[a] = fmax(hi[a], p[3 * i + a]);
        }
    if (n == 0)
        for (int a = 0; a < 3; a++)
            g->lo[a] = hi[a] = 0;
    g->h = h;
    size_t cells = 1;
    for (int a = 0; a < 3; a++) {
        g->n[a] = (size_t)floor((hi[a] - g->lo[a]) / h) + 1;
        if (g->n[a] > 4096)
            return -1;
        cells *= g->n[a];
    }
    g->start = calloc(cells + 1, sizeof *g->start);
    g->item = malloc((n ? n : 1) * sizeof *g->item);
    if (!g->start || !g->item)
        return -1;
    for (size_t i = 0; i < n; i++) {
        const double *q = p + 3 * i;
        size_t c = pt_cell(g, q, 0) + g->n[0] * (pt_cell(g, q, 1) + g->n[1] * pt_cell(g, q, 2));
        g->start[c + 1]++;
    }
    for (size_t c = 0; c < cells; c++)
        g->start[c + 1] += g->start[c];
    size_t *fill = malloc((cells ? cells : 1) * sizeof *fill);
    if (!fill)
        return -1;
    memcpy(fill, g->start, cells * sizeof *fill);
    for (size_t i = 0; i < n; i++) {
        const double *q = p + 3 * i;
        size_t c = pt_cell(g, q, 0) + g->n[0] * (pt_cell(g, q, 1) + g->n[1] * pt_cell(g, q, 2));
        g->item[fill[c]++] = (uint32_t)i;
    }
    free(fill);
    return 0;
}

static void pt_grid_free(pt_grid *g)
{
    free(g->start);
    free(g->item);
}

sd_status tri_subsample(const mesh *m, double spacing, double **pp, double **pn, size_t *count, sd_error *err)
{
    *pp = *pn = NULL;
    *count = 0;
    if (!m->vn)
        return sd_fail(err, SD_EFAIL, "subsample: the mesh has no vertex normals");
    if (!(spacing > 0))
        return sd_fail(err, SD_EUSAGE, "subsample: bad spacing %g", spacing);
    if (m->nv > UINT32_MAX)
        return sd_fail(err, SD_EDATA, "subsample: too many vertices");
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < m->nv; i++)
        for (int a = 0; a < 3; a++) {
            lo[a] = fmin(lo[a], m->v[3 * i + a]);
            hi[a] = fmax(hi[a], m->v[3 * i + a]);
        }
    uint64_t nc[3];
    for (int a = 0; a < 3; a++) {
        double c = m->nv ? floor((hi[a] - lo[a]) / spacing) + 1 : 1;
        if (c > 1e6)
            return sd_fail(err, SD_EDATA, "subsample: spacing %g mm too fine for the mesh's extent", spacing);
        nc[a] = (uint64_t)c;
    }
    cell_item *it = malloc((m->nv ? m->nv : 1) * sizeof *it);
    if (!it)
        return sd_fail(err, SD_EFAIL, "subsample: out of memory");
    size_t k = 0;
    for (size_t i = 0; i < m->nv; i++) {
        const double *n = m->vn + 3 * i;
        if (n[0] == 0 && n[1] == 0 && n[2] == 0)
            continue;
        uint64_t c[3];
        double d2 = 0;
        for (int a = 0; a < 3; a++) {
            double x = (m->v[3 * i + a] - lo[a]) / spacing;
            double f = floor(x);
            if (f >= (double)nc[a])
                f = (double)nc[a] - 1;
            c[a] = (uint64_t)f;
            d2 += (x - f - 0.5) * (x - f - 0.5);
        }
        it[k].code = c[0] + nc[0] * (c[1] + nc[1] * c[2]);
        it[k].d2 = d2;
        it[k].i = (uint32_t)i;
        k++;
    }
    qsort(it, k, sizeof *it, cell_item_cmp);
    size_t cells = 0;
    for (size_t a = 0; a < k; a++)
        if (a == 0 || it[a].code != it[a - 1].code)
            cells++;
    double *p = malloc((cells ? cells : 1) * 3 * sizeof *p);
    double *nr = malloc((cells ? cells : 1) * 3 * sizeof *nr);
    if (!p || !nr) {
        free(it);
        free(p);
        free(nr);
        return sd_fail(err, SD_EFAIL, "subsample: out of memory");
    }
    size_t n = 0;
    for (size_t a = 0; a < k;) {
        size_t b = a;
        double sum[3] = {0, 0, 0};
        while (b < k && it[b].code == it[a].code) {
            for (int c = 0; c < 3; c++)
                sum[c] += m->vn[3 * it[b].i + c];
            b++;
        }
        double len = sqrt(sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]);
        if (len > 0) {
            for (int c = 0; c < 3; c++) {
                p[3 * n + c] = m->v[3 * it[a].i + c];
                nr[3 * n + c] = sum[c] / len;
            }
            n++;
        }
        a = b;
    }
    free(it);
    *pp = p;
    *pn = nr;
    *count = n;
    return SD_OK;
}

sd_status tri_set_build(tri_set *s, const mesh *m, double spacing, double side_min, double side_max,
                        sd_error *err)
{
    memset(s, 0, sizeof *s);
    if (!(spacing > 0) || !(side_min >= 0) || !(side_max > side_min))
        return sd_fail(err, SD_EUSAGE, "triple set: bad spacing %g or side band [%g, %g]", spacing, side_min,
                       side_max);
    s->spacing = spacing;
    s->side_min = side_min;
    s->side_max = side_max;
    sd_status st = tri_subsample(m, spacing, &s->p, &s->nrm, &s->n, err);
    if (st)
        return st;
    size_t n = s->n;

    /* Band neighbours through a grid of cell side_max. */
    pt_grid g;
    if (pt_grid_build(&g, s->p, n, side_max)) {
        pt_grid_free(&g);
        tri_set_free(s);
        return sd_fail(err, SD_EFAIL, "triple set: out of memory (neighbour grid)");
    }
    s->start = malloc((n + 1) * sizeof *s->start);
    size_t cap = 1024, len = 0;
    s->nbr = malloc(cap * sizeof *s->nbr);
    if (!s->start || !s->nbr) {
        pt_grid_free(&g);
        tri_set_free(s);
        return sd_fail(err, SD_EFAIL, "triple set: out of memory");
    }
    double lo2 = side_min * side_min, hi2 = side_max * side_max;
    for (size_t i = 0; i < n; i++) {
        s->start[i] = len;
        const double *q = s->p + 3 * i;
        size_t c[3] = {pt_cell(&g, q, 0), pt_cell(&g, q, 1), pt_cell(&g, q, 2)};
        for (size_t z = c[2] ? c[2] - 1 : 0; z <= c[2] + 1 && z < g.n[2]; z++)
            for (size_t y = c[1] ? c[1] - 1 : 0; y <= c[1] + 1 && y < g.n[1]; y++)
                for (size_t x = c[0] ? c[0] - 1 : 0; x <= c[0] + 1 && x < g.n[0]; x++) {
                    size_t cell = x + g.n[0] * (y + g.n[1] * z);
                    for (size_t a = g.start[cell]; a < g.start[cell + 1]; a++) {
                        uint32_t j = g.item[a];
                        const double *r = s->p + 3 * j;
                        double dx = r[0] - q[0], dy = r[1] - q[1], dz = r[2] - q[2];
                        double d2 = dx * dx + dy * dy + dz * dz;
                        if (j == i || d2 < lo2 || d2 > hi2)
                            continue;
                        if (len == cap) {
                            cap *= 2;
                            uint32_t *nb = realloc(s->nbr, cap * sizeof *nb);
                            if (!nb) {
                                pt_grid_free(&g);
                                tri_set_free(s);
                                return sd_fail(err, SD_EFAIL, "triple set: out of memory (neighbours)");
                            }
                            s->nbr = nb;
                        }
                        s->nbr[len++] = j;
                    }
                }
    }
    s->start[n] = len;
    pt_grid_free(&g);
    return SD_OK;
}

/* ------------------------------------------------------------ triples */

static double dist3(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

/* Descriptor in the given corner order (no sorting). */
static int describe_order(const tri_set *s, const uint32_t v[3], tri_triple *t)
{
    const double *P[3] = {s->p + 3 * v[0], s->p + 3 * v[1], s->p + 3 * v[2]};
    double c[3], e1[3], e2[3], N[3];
    for (int a = 0; a < 3; a++) {
        c[a] = (P[0][a] + P[1][a] + P[2][a]) / 3.0;
        e1[a] = P[1][a] - P[0][a];
        e2[a] = P[2][a] - P[0][a];
    }
    N[0] = e1[1] * e2[2] - e1[2] * e2[1];
    N[1] = e1[2] * e2[0] - e1[0] * e2[2];
    N[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double nn = sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2]);
    if (!(nn > 0))
        return 0;
    for (int a = 0; a < 3; a++)
        N[a] /= nn;
    for (int k = 0; k < 3; k++) {
        double u[3], w[3];
        for (int a = 0; a < 3; a++)
            u[a] = P[k][a] - c[a];
        double un = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        if (!(un > 0))
            return 0;
        for (int a = 0; a < 3; a++)
            u[a] /= un;
        w[0] = N[1] * u[2] - N[2] * u[1];
        w[1] = N[2] * u[0] - N[0] * u[2];
        w[2] = N[0] * u[1] - N[1] * u[0];
        const double *n = s->nrm + 3 * v[k];
        t->v[k] = v[k];
        t->e[k] = (float)(n[0] * u[0] + n[1] * u[1] + n[2] * u[2]);
        t->f[k] = (float)(n[0] * w[0] + n[1] * w[1] + n[2] * w[2]);
        t->d[k] = (float)(n[0] * N[0] + n[1] * N[1] + n[2] * N[2]);
        t->l[k] = (float)dist3(P[(k + 1) % 3], P[(k + 2) % 3]);
    }
    return 1;
}

int tri_describe(const tri_set *s, uint32_t a, uint32_t b, uint32_t c, tri_triple *t)
{
    uint32_t v[3] = {a, b, c};
    double l[3] = {dist3(s->p + 3 * b, s->p + 3 * c), dist3(s->p + 3 * c, s->p + 3 * a),
                   dist3(s->p + 3 * a, s->p + 3 * b)};
    /* sort corners by their opposite side, descending (3 compare-swaps) */
#define TRI_SWAP(i, j)                                                                              \
    if (l[i] < l[j]) {                                                                              \
        double tl = l[i];                                                                           \
        l[i] = l[j];                                                                                \
        l[j] = tl;                                                                                  \
        uint32_t tv = v[i];                                                                         \
        v[i] = v[j];                                                                                \
        v[j] = tv;                                                                                  \
    }
    TRI_SWAP(0, 1)
    TRI_SWAP(1, 2)
    TRI_SWAP(0, 1)
#undef TRI_SWAP
    return describe_order(s, v, t);
}

/* One attempt with its random choices made up front. */
typedef struct {
    uint32_t i, j;
    const uint32_t *kk[6];
    int ok;
} sample_plan;

size_t tri_sample_batch(const tri_set *s, const tri_params *p, pose_rng *rng, size_t m, tri_triple *out)
{
    enum { NK = 6, MAXB = 64 };
    if (s->n < 3)
        return 0;
    double lo2 = s->side_min * s->side_min, hi2 = s->side_max * s->side_max;
    size_t r = 0;
    for (size_t base = 0; base < m; base += MAXB) {
        size_t b = m - base < MAXB ? m - base : MAXB;
        sample_plan pl[MAXB];
        for (size_t a = 0; a < b; a++) {
            uint32_t i = pose_rng_below(rng, (uint32_t)s->n);
            size_t cnt = s->start[i + 1] - s->start[i];
            pl[a].i = i;
            pl[a].ok = cnt >= 2;
            if (!pl[a].ok)
                continue;
            const uint32_t *nb = s->nbr + s->start[i];
            const uint32_t *jp = nb + pose_rng_below(rng, (uint32_t)cnt);
            TRI_PREFETCH(jp);
            pl[a].j = (uint32_t)(jp - s->nbr);
            for (int k = 0; k < NK; k++) {
                pl[a].kk[k] = nb + pose_rng_below(rng, (uint32_t)cnt);
                TRI_PREFETCH(pl[a].kk[k]);
            }
        }
        for (size_t a = 0; a < b; a++) {
            if (!pl[a].ok)
                continue;
            uint32_t i = pl[a].i, j = s->nbr[pl[a].j];
            const double *P0 = s->p + 3 * i, *P1 = s->p + 3 * j;
            for (int kt = 0; kt < NK; kt++) {
                uint32_t k = *pl[a].kk[kt];
                if (k == j)
                    continue;
                const double *P2 = s->p + 3 * k;
                double u[3], v[3], d2 = 0;
                for (int c = 0; c < 3; c++) {
                    u[c] = P1[c] - P0[c];
                    v[c] = P2[c] - P0[c];
                    d2 += (P2[c] - P1[c]) * (P2[c] - P1[c]);
                }
                if (d2 < lo2 || d2 > hi2)
                    continue;
                double x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2], z = u[0] * v[1] - u[1] * v[0];
                double cr = sqrt(x * x + y * y + z * z);
                double lmax2 = fmax(d2, fmax(u[0] * u[0] + u[1] * u[1] + u[2] * u[2], v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
                if (cr < p->min_height * lmax2)
                    continue;
                if (tri_describe(s, i, j, k, &out[r])) {
                    r++;
                    break;
                }
            }
        }
    }
    return r;
}

/* floor without a libm call (x86-64 baseline has no roundsd); |x| < 2^31 */
static inline int ifloor(double x)
{
    if (!(x > -2e9 && x < 2e9))
        return x > 0 ? 2000000000 : -2000000000;
    int i = (int)x;
    return i - (x < (double)i);
}

static int clampi(double x, int lo, int hi)
{
    int r = ifloor(x + 0.5);
    return r < lo ? lo : (r > hi ? hi : r);
}

void tri_key_make(const tri_triple *t, tri_key *k)
{
    memset(k, 0, sizeof *k);
    for (int a = 0; a < 3; a++)
        k->v[a] = t->v[a];
    for (int a = 0; a < 3; a++) {
        k->l[a] = (uint16_t)clampi(256.0 * t->l[a], 0, 65535);
        k->e[a] = (int8_t)clampi(127.0 * t->e[a], -127, 127);
        k->f[a] = (int8_t)clampi(127.0 * t->f[a], -127, 127);
        k->d[a] = (int8_t)clampi(127.0 * t->d[a], -127, 127);
    }
}

/* ------------------------------------------------------------ index */

static uint64_t bin_code(const tri_params *p, double side_min, const tri_triple *t)
{
    /* 9 fields of 7 bits: sides, e_k and f_k */
    uint64_t code = 0;
    double is = 1.0 / p->side_bin, in = 1.0 / p->normal_bin;
    for (int k = 0; k < 3; k++) {
        int x = ifloor((t->l[k] - side_min) * is);
        int y = ifloor((t->e[k] + 1.0) * in);
        int z = ifloor((t->f[k] + 1.0) * in);
        x = x < 0 ? 0 : (x > 127 ? 127 : x);
        y = y < 0 ? 0 : (y > 127 ? 127 : y);
        z = z < 0 ? 0 : (z > 127 ? 127 : z);
        code = (code << 21) | ((uint64_t)x << 14) | ((uint64_t)y << 7) | (uint64_t)z;
    }
    return code;
}

static size_t slot_of(uint64_t code, size_t nslots)
{
    return (size_t)((code * 0x9e3779b97f4a7c15ULL) >> 17) & (nslots - 1);
}

typedef struct {
    uint64_t code;
    uint32_t i;
} code_item;

void tri_index_free(tri_index *ix)
{
    free(ix->key);
    free(ix->slot);
    memset(ix, 0, sizeof *ix);
}

static const int PERM[6][3] = {{0, 1, 2}, {1, 0, 2}, {0, 2, 1}, {2, 1, 0}, {1, 2, 0}, {2, 0, 1}};

/* LSD radix sort of (code, i) pairs by code, 16 bits a pass; stable, so
 * equal codes keep the order of i. */
static int radix_sort(code_item *a, size_t n)
{
    code_item *b = malloc((n ? n : 1) * sizeof *b);
    size_t *cnt = malloc(65536 * sizeof *cnt);
    if (!b || !cnt) {
        free(b);
        free(cnt);
        return -1;
    }
    for (int pass = 0; pass < 4; pass++) {
        int sh = 16 * pass;
        memset(cnt, 0, 65536 * sizeof *cnt);
        for (size_t i = 0; i < n; i++)
            cnt[(a[i].code >> sh) & 0xffff]++;
        size_t sum = 0;
        for (size_t d = 0; d < 65536; d++) {
            size_t c = cnt[d];
            cnt[d] = sum;
            sum += c;
        }
        for (size_t i = 0; i < n; i++)
            b[cnt[(a[i].code >> sh) & 0xffff]++] = a[i];
        code_item *t = a;
        a = b;
        b = t;
    }
    /* four passes: the data is back in the caller's array */
    free(b);
    free(cnt);
    return 0;
}


sd_status tri_index_build(tri_index *ix, const tri_set *s, const tri_params *p, size_t count, uint64_t seed,
                          sd_error *err)
{
    memset(ix, 0, sizeof *ix);
    ix->par = *p;
    ix->side_min = s->side_min;
    if (count > (size_t)UINT32_MAX / 8)
        return sd_fail(err, SD_EUSAGE, "triple index: %zu triples are too many", count);
    size_t cap = count + count / 2 + 16, n = 0;
    tri_key *raw = malloc(cap * sizeof *raw);
    code_item *ci = malloc(cap * sizeof *ci);
    enum { B = 256 };
    tri_triple *batch = malloc(B * sizeof *batch);
    if (!raw || !ci || !batch) {
        free(raw);
        free(ci);
        free(batch);
        return sd_fail(err, SD_EFAIL, "triple index: out of memory");
    }
    pose_rng rng;
    pose_rng_seed(&rng, seed, 0xffffffffULL);
    size_t drawn = 0, got = 0;
    while (got < count && drawn < 4 * count + 1024) {
        size_t want = count - got < B ? count - got : B;
        size_t m = tri_sample_batch(s, p, &rng, want, batch);
        drawn += want;
        got += m;
        for (size_t k = 0; k < m; k++) {
            const tri_triple *t = &batch[k];
            /* the canonical order and every order canonical within side_tol */
            for (int q = 0; q < 6; q++) {
                const int *o = PERM[q];
                double l0 = t->l[o[0]], l1 = t->l[o[1]], l2 = t->l[o[2]];
                if (q > 0 && !(l0 >= l1 - p->side_tol && l1 >= l2 - p->side_tol))
                    continue;
                if (n == cap) {
                    cap *= 2;
                    tri_key *r2 = realloc(raw, cap * sizeof *r2);
                    code_item *c2 = r2 ? realloc(ci, cap * sizeof *c2) : NULL;
                    if (r2)
                        raw = r2;
                    if (c2)
                        ci = c2;
                    if (!r2 || !c2) {
                        free(raw);
                        free(ci);
                        free(batch);
                        return sd_fail(err, SD_EFAIL, "triple index: out of memory");
                    }
                }
                tri_triple u;
                if (q == 0)
                    u = *t;
                else {
                    uint32_t v[3] = {t->v[o[0]], t->v[o[1]], t->v[o[2]]};
                    if (!describe_order(s, v, &u))
                        continue;
                }
                tri_key_make(&u, &raw[n]);
                ci[n].code = bin_code(p, s->side_min, &u);
                ci[n].i = (uint32_t)n;
                n++;
            }
        }
    }
    free(batch);
    if (radix_sort(ci, n)) {
        free(raw);
        free(ci);
        return sd_fail(err, SD_EFAIL, "triple index: out of memory");
    }
    size_t bins = 0;
    for (size_t i = 0; i < n; i++)
        if (i == 0 || ci[i].code != ci[i - 1].code)
            bins++;
    size_t nslots = 16;
    while (nslots < 2 * bins)
        nslots *= 2;
    ix->key = malloc((n ? n : 1) * sizeof *ix->key);
    ix->slot = malloc(nslots * sizeof *ix->slot);
    if (!ix->key || !ix->slot) {
        free(raw);
        free(ci);
        tri_index_free(ix);
        return sd_fail(err, SD_EFAIL, "triple index: out of memory");
    }
    for (size_t i = 0; i < nslots; i++)
        ix->slot[i].code = UINT64_MAX;
    for (size_t i = 0; i < n; i++)
        ix->key[i] = raw[ci[i].i];
    ix->side_tol_q = clampi(256.0 * p->side_tol, 0, 65535);
    ix->normal_tol_q = clampi(127.0 * p->normal_tol, 0, 254);
    for (size_t i = 0; i < n;) {
        size_t j = i;
        while (j < n && ci[j].code == ci[i].code)
            j++;
        size_t sl = slot_of(ci[i].code, nslots);
        while (ix->slot[sl].code != UINT64_MAX)
            sl = (sl + 1) & (nslots - 1);
        ix->slot[sl].code = ci[i].code;
        ix->slot[sl].start = (uint32_t)i;
        ix->slot[sl].count = (uint32_t)(j - i);
        i = j;
    }
    free(raw);
    free(ci);
    ix->n = n;
    ix->nslots = nslots;
    ix->bins = bins;
    return SD_OK;
}

uint64_t tri_index_code(const tri_index *ix, const tri_triple *q) { return bin_code(&ix->par, ix->side_min, q); }

size_t tri_index_first_slot(const tri_index *ix, uint64_t code) { return ix->nslots ? slot_of(code, ix->nslots) : 0; }

size_t tri_index_probe(const tri_index *ix, uint64_t code, size_t sl, size_t *first)
{
    *first = 0;
    if (!ix->nslots)
        return 0;
    while (ix->slot[sl].code != UINT64_MAX) {
        if (ix->slot[sl].code == code) {
            *first = ix->slot[sl].start;
            return ix->slot[sl].count;
        }
        sl = (sl + 1) & (ix->nslots - 1);
    }
    return 0;
}
