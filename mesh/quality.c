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

/* Solve the symmetric 4x4 system N p = b with the pseudo-inverse of N
 * (cyclic Jacobi eigen-decomposition; eigenvalues below 1e-10 of the
 * largest are dropped, giving the minimum-norm least-squares solution). */
static void solve4_pinv(double N[4][4], const double b[4], double p[4])
{
    double V[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};
    for (int sweep = 0; sweep < 50; sweep++) {
        double off = 0;
        for (int i = 0; i < 4; i++)
            for (int j = i + 1; j < 4; j++)
                off += N[i][j] * N[i][j];
        if (off < 1e-30)
            break;
        for (int i = 0; i < 4; i++)
            for (int j = i + 1; j < 4; j++) {
                if (fabs(N[i][j]) < 1e-300)
                    continue;
                double theta = (N[j][j] - N[i][i]) / (2 * N[i][j]);
                double t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                double c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < 4; k++) {       /* N <- N J */
                    double a = N[k][i], d = N[k][j];
                    N[k][i] = c * a - s * d;
                    N[k][j] = s * a + c * d;
                }
                for (int k = 0; k < 4; k++) {       /* N <- J^T N */
                    double a = N[i][k], d = N[j][k];
                    N[i][k] = c * a - s * d;
                    N[j][k] = s * a + c * d;
                }
                for (int k = 0; k < 4; k++) {
                    double a = V[k][i], d = V[k][j];
                    V[k][i] = c * a - s * d;
                    V[k][j] = s * a + c * d;
                }
            }
    }
    double emax = 0;
    for (int i = 0; i < 4; i++)
        emax = fmax(emax, fabs(N[i][i]));
    for (int k = 0; k < 4; k++)
        p[k] = 0;
    if (!(emax > 0))
        return;
    for (int e = 0; e < 4; e++) {
        double lam = N[e][e];
        if (!(lam > 1e-10 * emax))
            continue;
        double proj = 0;
        for (int k = 0; k < 4; k++)
            proj += V[k][e] * b[k];
        for (int k = 0; k < 4; k++)
            p[k] += V[k][e] * proj / lam;
    }
}

sd_status quality_vertex_curvature(const mesh *m, const mesh_rings *r, double *H, unsigned char *ok,
                                   sd_error *err)
{
    if (!m->vn)
        return sd_fail(err, SD_EFAIL, "quality: mesh has no vertex normals");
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
        /* normal equations of eq. 3.15; the vertex itself is the row (0 0 0 1 | 0) */
        double N[4][4] = {{0}}, rhs[4] = {0};
        N[3][3] = 1;
        for (size_t k = b; k < e; k++) {
            const double *vj = m->v + 3 * (size_t)r->nbr[k];
            double q[3] = {(vj[0] - vi[0]) / scale, (vj[1] - vi[1]) / scale, (vj[2] - vi[2]) / scale};
            double x = q[0] * ex[0] + q[1] * ex[1] + q[2] * ex[2];
            double y = q[0] * ey[0] + q[1] * ey[1] + q[2] * ey[2];
            double z = q[0] * n[0] + q[1] * n[1] + q[2] * n[2];
            double row[4] = {x * x, x * y, y * y, 1};
            for (int u = 0; u < 4; u++) {
                rhs[u] += row[u] * z;
                for (int w = 0; w < 4; w++)
                    N[u][w] += row[u] * row[w];
            }
        }
        double p[4];
        solve4_pinv(N, rhs, p);
        H[i] = (p[0] + p[2]) / scale;       /* eq. 3.18, back to 1/mm */
        if (ok)
            ok[i] = 1;
    }
    return SD_OK;
}

sd_status quality_compute(mesh *m, const double *pts, size_t npts, quality_report *q, sd_error *err)
{
    memset(q, 0, sizeof *q);
    sd_status s;
    if (!m->vn && (s = mesh_compute_normals(m, err)))
        return s;
    q->vertices = m->nv;
    q->faces = m->nf;
    if ((s = mesh_topology_check(m, &q->topo, err)))
        return s;
    stat_acc area = {0}, ratio = {0}, curv = {0};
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
    unsigned char *ok = malloc(m->nv ? m->nv : 1);
    if (!H || !ok) {
        free(H);
        free(ok);
        return sd_fail(err, SD_EFAIL, "quality: out of memory");
    }
    if ((s = mesh_rings_build(m, &r, err)) || (s = quality_vertex_curvature(m, &r, H, ok, err))) {
        mesh_rings_free(&r);
        free(H);
        free(ok);
        return s;
    }
    for (size_t i = 0; i < m->nv; i++) {
        if (ok[i]) {
            stat_add(&curv, fabs(H[i]));
            q->curvature_vertices++;
        } else {
            q->curvature_skipped++;
        }
    }
    mesh_rings_free(&r);
    free(H);
    free(ok);
    q->curvature_mean = stat_mean(&curv);
    q->curvature_sd = stat_sd(&curv);
    if (pts && npts) {
        if ((s = correct_accuracy_eval(m, pts, npts, &q->accuracy, NULL, NULL, err)))
            return s;
        q->has_accuracy = 1;
    }
    return SD_OK;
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
