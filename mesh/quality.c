#include "quality.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Running mean and sample SD (Welford: no cancellation for tiny spreads). */
typedef struct {
    double n, mean, m2;
} stat_acc;

static void stat_add(stat_acc *s, double x)
{
    s->n += 1;
    double d = x - s->mean;
    s->mean += d / s->n;
    s->m2 += d * (x - s->mean);
}

static double stat_mean(const stat_acc *s) { return s->n > 0 ? s->mean : 0; }

static double stat_sd(const stat_acc *s) { return s->n > 1 ? sqrt(fmax(0, s->m2 / (s->n - 1))) : 0; }

/* Weighted running mean and SD (West 1979): mean = sum w x / sum w,
 * SD^2 = sum w (x - mean)^2 / sum w * n / (n - 1). Zero weights count for
 * nothing. */
typedef struct {
    double n, w, mean, s;
} wstat_acc;

static void wstat_add(wstat_acc *a, double x, double w)
{
    if (!(w > 0))
        return;
    a->n += 1;
    a->w += w;
    double d = x - a->mean, r = d * w / a->w;
    a->mean += r;
    a->s += (a->w - w) * d * r;
}

static double wstat_sd(const wstat_acc *a)
{
    return a->n > 1 && a->w > 0 ? sqrt(fmax(0, a->s / a->w * a->n / (a->n - 1))) : 0;
}

/* Solve the symmetric n x n system N p = b (n <= 6) with the pseudo-inverse
 * of N (cyclic Jacobi eigen-decomposition; eigenvalues below 1e-10 of the
 * largest are dropped, giving the minimum-norm least-squares solution). */
#define FIT_MAX 6
static void solve_pinv(int n, double N[FIT_MAX][FIT_MAX], const double *b, double *p)
{
    double V[FIT_MAX][FIT_MAX] = {{0}};
    for (int i = 0; i < n; i++)
        V[i][i] = 1;
    for (int sweep = 0; sweep < 50; sweep++) {
        double off = 0, diag = 0;
        for (int i = 0; i < n; i++) {
            diag += N[i][i] * N[i][i];
            for (int j = i + 1; j < n; j++)
                off += N[i][j] * N[i][j];
        }
        if (off <= 1e-30 * diag || off < 1e-300)
            break;
        for (int i = 0; i < n; i++)
            for (int j = i + 1; j < n; j++) {
                if (fabs(N[i][j]) < 1e-300)
                    continue;
                double theta = (N[j][j] - N[i][i]) / (2 * N[i][j]);
                double t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                double c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < n; k++) {       /* N <- N J */
                    double x = N[k][i], y = N[k][j];
                    N[k][i] = c * x - s * y;
                    N[k][j] = s * x + c * y;
                }
                for (int k = 0; k < n; k++) {       /* N <- J^T N */
                    double x = N[i][k], y = N[j][k];
                    N[i][k] = c * x - s * y;
                    N[j][k] = s * x + c * y;
                }
                for (int k = 0; k < n; k++) {
                    double x = V[k][i], y = V[k][j];
                    V[k][i] = c * x - s * y;
                    V[k][j] = s * x + c * y;
                }
            }
    }
    double emax = 0;
    for (int i = 0; i < n; i++)
        emax = fmax(emax, fabs(N[i][i]));
    for (int k = 0; k < n; k++)
        p[k] = 0;
    if (!(emax > 0))
        return;
    for (int e = 0; e < n; e++) {
        double lam = N[e][e];
        if (!(lam > 1e-10 * emax))
            continue;
        double proj = 0;
        for (int k = 0; k < n; k++)
            proj += V[k][e] * b[k];
        for (int k = 0; k < n; k++)
            p[k] += V[k][e] * proj / lam;
    }
}

/* Accumulate the row (w * row | w * z) into the normal equations. */
static void add_row(int n, double N[FIT_MAX][FIT_MAX], double *rhs, const double *row, double z)
{
    for (int u = 0; u < n; u++) {
        rhs[u] += row[u] * z;
        for (int w = 0; w < n; w++)
            N[u][w] += row[u] * row[w];
    }
}

void quality_defaults(quality_params *p)
{
    p->curvature = QUALITY_CURVATURE_EDGE;
}

void quality_vertex_areas(const mesh *m, double *area)
{
    for (size_t i = 0; i < m->nv; i++)
        area[i] = 0;
    for (size_t t = 0; t < m->nf; t++) {
        const double *P0 = m->v + 3 * (size_t)m->f[3 * t], *P1 = m->v + 3 * (size_t)m->f[3 * t + 1],
                     *P2 = m->v + 3 * (size_t)m->f[3 * t + 2];
        double ab[3] = {P1[0] - P0[0], P1[1] - P0[1], P1[2] - P0[2]};
        double ac[3] = {P2[0] - P0[0], P2[1] - P0[1], P2[2] - P0[2]};
        double c[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
        double A = 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        for (int k = 0; k < 3; k++)
            area[m->f[3 * t + k]] += A / 3.0;
    }
}

/* Half-edge record for pairing the two faces of an edge. */
typedef struct {
    uint32_t a, b;          /* a < b */
    uint32_t face;
    int forward;            /* the face runs a -> b */
} half_edge;

static int half_edge_cmp(const void *x, const void *y)
{
    const half_edge *p = x, *q = y;
    if (p->a != q->a)
        return p->a < q->a ? -1 : 1;
    if (p->b != q->b)
        return p->b < q->b ? -1 : 1;
    return p->face < q->face ? -1 : p->face > q->face;
}

/* Edge-based (dihedral) mean curvature: H_i = sum over the edges e at v_i
 * of theta_e |e| / 4, divided by the vertex area A_i. Vertices on an edge
 * that is not shared by exactly two consistently oriented faces with
 * normals (a boundary, a non-manifold or degenerate edge) are skipped. */
static sd_status curvature_edges(const mesh *m, const double *area, double *H, unsigned char *ok, sd_error *err)
{
    size_t nh = 3 * m->nf;
    half_edge *h = malloc((nh ? nh : 1) * sizeof *h);
    unsigned char *bad = calloc(m->nv ? m->nv : 1, 1);
    if (!h || !bad) {
        free(h);
        free(bad);
        return sd_fail(err, SD_EFAIL, "quality: out of memory");
    }
    for (size_t t = 0; t < m->nf; t++)
        for (int k = 0; k < 3; k++) {
            uint32_t u = m->f[3 * t + k], w = m->f[3 * t + (k + 1) % 3];
            half_edge *e = h + 3 * t + (size_t)k;
            e->a = u < w ? u : w;
            e->b = u < w ? w : u;
            e->face = (uint32_t)t;
            e->forward = u < w;
        }
    qsort(h, nh, sizeof *h, half_edge_cmp);
    for (size_t i = 0; i < m->nv; i++)
        H[i] = 0;
    for (size_t k = 0; k < nh;) {
        size_t k1 = k + 1;
        while (k1 < nh && h[k1].a == h[k].a && h[k1].b == h[k].b)
            k1++;
        const half_edge *e1 = h + k, *e2 = h + k + 1;
        const double *n1 = m->fn + 3 * (size_t)e1->face, *n2 = k1 - k == 2 ? m->fn + 3 * (size_t)e2->face : NULL;
        if (k1 - k != 2 || e1->forward == e2->forward || (n1[0] == 0 && n1[1] == 0 && n1[2] == 0) ||
            (n2[0] == 0 && n2[1] == 0 && n2[2] == 0)) {
            bad[e1->a] = bad[e1->b] = 1;
            k = k1;
            continue;
        }
        /* signed dihedral angle, positive where the surface is convex:
         * with e along the edge as the first face runs it,
         * sin = (n1 x n2) . e, cos = n1 . n2 */
        const double *P = m->v + 3 * (size_t)e1->a, *Q = m->v + 3 * (size_t)e1->b;
        double e[3] = {Q[0] - P[0], Q[1] - P[1], Q[2] - P[2]};
        double len = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        if (!(len > 0)) {
            bad[e1->a] = bad[e1->b] = 1;
            k = k1;
            continue;
        }
        double sgn = e1->forward ? 1.0 : -1.0;
        double c[3] = {n1[1] * n2[2] - n1[2] * n2[1], n1[2] * n2[0] - n1[0] * n2[2], n1[0] * n2[1] - n1[1] * n2[0]};
        double sn = sgn * (c[0] * e[0] + c[1] * e[1] + c[2] * e[2]) / len;
        double cs = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2];
        double share = atan2(sn, cs) * len / 4;
        H[e1->a] += share;
        H[e1->b] += share;
        k = k1;
    }
    for (size_t i = 0; i < m->nv; i++) {
        int good = !bad[i] && area[i] > 0;
        /* convex is negative, as for the paraboloid fits in the frame z = n */
        H[i] = good ? -H[i] / area[i] : 0;
        if (ok)
            ok[i] = (unsigned char)good;
    }
    free(h);
    free(bad);
    return SD_OK;
}

sd_status quality_vertex_curvature(const mesh *m, const mesh_rings *r, quality_curvature est, double *H,
                                   unsigned char *ok, sd_error *err)
{
    if (!m->vn || !m->fn)
        return sd_fail(err, SD_EFAIL, "quality: mesh has no normals");
    if (est == QUALITY_CURVATURE_EDGE) {
        double *area = malloc((m->nv ? m->nv : 1) * sizeof *area);
        if (!area)
            return sd_fail(err, SD_EFAIL, "quality: out of memory");
        quality_vertex_areas(m, area);
        sd_status s = curvature_edges(m, area, H, ok, err);
        free(area);
        return s;
    }
    if (est != QUALITY_CURVATURE_PARABOLOID && est != QUALITY_CURVATURE_SPEC)
        return sd_fail(err, SD_EUSAGE, "quality: unknown curvature estimator");
    if (!r)
        return sd_fail(err, SD_EFAIL, "quality: the paraboloid fits need the vertex rings");
    /* QUALITY_CURVATURE_SPEC: unknowns p_a p_b p_c p_d (eq. 3.13);
     * QUALITY_CURVATURE_PARABOLOID: p_a p_b p_c p_e p_f p_d */
    int nu = est == QUALITY_CURVATURE_SPEC ? 4 : 6;
    for (size_t i = 0; i < m->nv; i++) {
        H[i] = 0;
        if (ok)
            ok[i] = 0;
        const double *n = m->vn + 3 * i, *vi = m->v + 3 * i;
        size_t b = r->start[i], e = r->start[i + 1];
        if (e - b < 3 || (n[0] == 0 && n[1] == 0 && n[2] == 0))
            continue;
        /* frame (eq. 3.16): z = n, x perpendicular to n, y = z x x */
        double ax[3] = {0, 0, 0};
        int k0 = fabs(n[0]) <= fabs(n[1]) ? (fabs(n[0]) <= fabs(n[2]) ? 0 : 2) : (fabs(n[1]) <= fabs(n[2]) ? 1 : 2);
        ax[k0] = 1;
        double d = ax[0] * n[0] + ax[1] * n[1] + ax[2] * n[2];
        double ex[3] = {ax[0] - d * n[0], ax[1] - d * n[1], ax[2] - d * n[2]};
        double len = sqrt(ex[0] * ex[0] + ex[1] * ex[1] + ex[2] * ex[2]);
        for (int k = 0; k < 3; k++)
            ex[k] /= len;
        double ey[3] = {n[1] * ex[2] - n[2] * ex[1], n[2] * ex[0] - n[0] * ex[2], n[0] * ex[1] - n[1] * ex[0]};
        double scale = 0;
        for (size_t k = b; k < e; k++) {
            const double *vj = m->v + 3 * (size_t)r->nbr[k];
            double dx = vj[0] - vi[0], dy = vj[1] - vi[1], dz = vj[2] - vi[2];
            scale += sqrt(dx * dx + dy * dy + dz * dz);
        }
        scale /= (double)(e - b);
        if (!(scale > 0))
            continue;
        /* normal equations of eq. 3.15; the vertex itself is the row
         * (0 ... 0 1 | 0) of the constant term */
        double N[FIT_MAX][FIT_MAX] = {{0}}, rhs[FIT_MAX] = {0};
        N[nu - 1][nu - 1] = 1;
        for (size_t k = b; k < e; k++) {
            const double *vj = m->v + 3 * (size_t)r->nbr[k];
            double q[3] = {(vj[0] - vi[0]) / scale, (vj[1] - vi[1]) / scale, (vj[2] - vi[2]) / scale};
            double x = q[0] * ex[0] + q[1] * ex[1] + q[2] * ex[2];
            double y = q[0] * ey[0] + q[1] * ey[1] + q[2] * ey[2];
            double z = q[0] * n[0] + q[1] * n[1] + q[2] * n[2];
            double r4[4] = {x * x, x * y, y * y, 1}, r6[6] = {x * x, x * y, y * y, x, y, 1};
            add_row(nu, N, rhs, nu == 4 ? r4 : r6, z);
        }
        double p[FIT_MAX];
        solve_pinv(nu, N, rhs, p);
        double h;
        if (est == QUALITY_CURVATURE_SPEC) {
            h = p[0] + p[2];                                        /* eq. 3.18 */
        } else {
            /* mean curvature of the graph z = f(x, y) at the origin:
             * f_xx = 2 p_a, f_xy = p_b, f_yy = 2 p_c, f_x = p_e, f_y = p_f;
             * = p_a + p_c when the gradient vanishes (eq. 3.18) */
            double fxx = 2 * p[0], fxy = p[1], fyy = 2 * p[2], fx = p[3], fy = p[4];
            double g = 1 + fx * fx + fy * fy;
            h = ((1 + fy * fy) * fxx - 2 * fx * fy * fxy + (1 + fx * fx) * fyy) / (2 * g * sqrt(g));
        }
        H[i] = h / scale;       /* back to 1/mm */
        if (ok)
            ok[i] = 1;
    }
    return SD_OK;
}

sd_status quality_compute(mesh *m, const double *pts, size_t npts, const quality_params *par, quality_report *q,
                          sd_error *err)
{
    memset(q, 0, sizeof *q);
    quality_params defaults;
    if (!par) {
        quality_defaults(&defaults);
        par = &defaults;
    }
    q->curvature_estimator = par->curvature;
    sd_status s;
    if (!m->vn && (s = mesh_compute_normals(m, err)))
        return s;
    q->vertices = m->nv;
    q->faces = m->nf;
    if ((s = mesh_topology_check(m, &q->topo, err)))
        return s;
    stat_acc area = {0}, ratio = {0}, curv = {0};
    wstat_acc wcurv = {0};
    for (size_t t = 0; t < m->nf; t++) {
        const double *P[3] = {m->v + 3 * (size_t)m->f[3 * t], m->v + 3 * (size_t)m->f[3 * t + 1],
                              m->v + 3 * (size_t)m->f[3 * t + 2]};
        double e[3];
        for (int k = 0; k < 3; k++) {
            const double *a = P[k], *b = P[(k + 1) % 3];
            e[k] = sqrt((b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1]) + (b[2] - a[2]) * (b[2] - a[2]));
        }
        double ab[3] = {P[1][0] - P[0][0], P[1][1] - P[0][1], P[1][2] - P[0][2]};
        double ac[3] = {P[2][0] - P[0][0], P[2][1] - P[0][1], P[2][2] - P[0][2]};
        double c[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
        double A = 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);     /* eq. 3.10 */
        stat_add(&area, A);
        q->area_total += A;
        double emin = fmin(e[0], fmin(e[1], e[2])), emax = fmax(e[0], fmax(e[1], e[2]));
        if (emin > 0)
            stat_add(&ratio, emax / emin);          /* eq. 3.9 inverted (SPEC §9) */
        else
            q->degenerate_faces++;
    }
    q->area_mean = stat_mean(&area);
    q->area_sd = stat_sd(&area);
    q->edge_ratio_mean = stat_mean(&ratio);
    q->edge_ratio_sd = stat_sd(&ratio);

    mesh_rings r = {0};
    double *H = malloc((m->nv ? m->nv : 1) * sizeof *H);
    double *va = calloc(m->nv ? m->nv : 1, sizeof *va);
    unsigned char *ok = malloc(m->nv ? m->nv : 1);
    if (!H || !ok || !va) {
        free(H);
        free(ok);
        free(va);
        return sd_fail(err, SD_EFAIL, "quality: out of memory");
    }
    if ((par->curvature != QUALITY_CURVATURE_EDGE && (s = mesh_rings_build(m, &r, err))) ||
        (s = quality_vertex_curvature(m, &r, par->curvature, H, ok, err))) {
        mesh_rings_free(&r);
        free(H);
        free(ok);
        free(va);
        return s;
    }
    quality_vertex_areas(m, va);
    for (size_t i = 0; i < m->nv; i++) {
        if (ok[i]) {
            stat_add(&curv, fabs(H[i]));
            wstat_add(&wcurv, fabs(H[i]), va[i]);
            q->curvature_vertices++;
        } else {
            q->curvature_skipped++;
        }
    }
    mesh_rings_free(&r);
    free(H);
    free(ok);
    free(va);
    if (par->curvature == QUALITY_CURVATURE_EDGE) {
        q->curvature_mean = wcurv.mean;
        q->curvature_sd = wstat_sd(&wcurv);
    } else {
        q->curvature_mean = stat_mean(&curv);
        q->curvature_sd = stat_sd(&curv);
    }
    if (pts && npts) {
        if ((s = correct_accuracy_eval(m, pts, npts, &q->accuracy, NULL, NULL, err)))
            return s;
        q->has_accuracy = 1;
    }
    return SD_OK;
}

const char *quality_curvature_name(quality_curvature c)
{
    return c == QUALITY_CURVATURE_EDGE ? "edge" : c == QUALITY_CURVATURE_PARABOLOID ? "paraboloid" : "spec";
}

int quality_curvature_parse(const char *s, quality_curvature *c)
{
    if (strcmp(s, "edge") == 0)
        *c = QUALITY_CURVATURE_EDGE;
    else if (strcmp(s, "paraboloid") == 0)
        *c = QUALITY_CURVATURE_PARABOLOID;
    else if (strcmp(s, "spec") == 0)
        *c = QUALITY_CURVATURE_SPEC;
    else
        return -1;
    return 0;
}

static json_t *num_or_null(int ok, double x) { return ok && isfinite(x) ? json_real(x) : json_null(); }

json_t *quality_to_json(const quality_report *q)
{
    json_t *o = json_object();
    const mesh_topology *t = &q->topo;
    json_object_set_new(o, "vertices", json_integer((json_int_t)q->vertices));
    json_object_set_new(o, "faces", json_integer((json_int_t)q->faces));
    json_object_set_new(o, "closed", json_boolean(t->closed));
    json_object_set_new(o, "oriented", json_boolean(t->oriented));
    json_object_set_new(o, "manifold", json_boolean(t->manifold));
    json_object_set_new(o, "components", json_integer((json_int_t)t->components));
    json_object_set_new(o, "edges", json_integer((json_int_t)t->edges));
    json_object_set_new(o, "boundary_edges", json_integer((json_int_t)t->boundary_edges));
    json_object_set_new(o, "nonmanifold_edges", json_integer((json_int_t)t->nonmanifold_edges));
    json_object_set_new(o, "genus", t->closed && t->manifold ? json_integer((json_int_t)t->genus) : json_null());
    json_object_set_new(o, "area_total", json_real(q->area_total));
    json_object_set_new(o, "area_mean", json_real(q->area_mean));
    json_object_set_new(o, "area_sd", json_real(q->area_sd));
    json_object_set_new(o, "edge_ratio_mean", json_real(q->edge_ratio_mean));
    json_object_set_new(o, "edge_ratio_sd", json_real(q->edge_ratio_sd));
    json_object_set_new(o, "degenerate_faces", json_integer((json_int_t)q->degenerate_faces));
    json_object_set_new(o, "curvature_mean", json_real(q->curvature_mean));
    json_object_set_new(o, "curvature_sd", json_real(q->curvature_sd));
    json_object_set_new(o, "curvature_vertices", json_integer((json_int_t)q->curvature_vertices));
    json_object_set_new(o, "curvature_estimator", json_string(quality_curvature_name(q->curvature_estimator)));
    int a = q->has_accuracy;
    json_object_set_new(o, "accuracy_points", a ? json_integer((json_int_t)q->accuracy.points) : json_null());
    json_object_set_new(o, "accuracy_mean", num_or_null(a, q->accuracy.mean_abs));
    json_object_set_new(o, "accuracy_sd", num_or_null(a, q->accuracy.sd_abs));
    json_object_set_new(o, "accuracy_signed_mean", num_or_null(a, q->accuracy.signed_mean));
    json_object_set_new(o, "accuracy_max", num_or_null(a, q->accuracy.max_abs));
    json_object_set_new(o, "volume", json_real(t->volume));
    json_object_set_new(o, "voxel_volume", num_or_null(q->has_voxels, q->voxel_volume));
    json_object_set_new(o, "label_voxels", q->has_voxels ? json_integer((json_int_t)q->label_voxels) : json_null());
    json_object_set_new(o, "volume_ratio",
                        num_or_null(q->has_voxels && q->voxel_volume > 0 && t->closed,
                                    q->voxel_volume > 0 ? t->volume / q->voxel_volume : 0));
    return o;
}
