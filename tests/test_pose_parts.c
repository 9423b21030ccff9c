/* The parts of saddle-pose (SPEC §4): the closed-form Kabsch of point
 * triples against the general least-squares rotation, the rigid invariance
 * of the triple descriptor (and that a mirror image does not match),
 * point-to-plane ICP recovering a known motion of a bumpy closed surface,
 * also when part of the moved surface is missing, and the refinement
 * against a label volume (pose_labels.h) recovering a known motion from the
 * bumpy bone voxelised on an oblique 0.99 x 0.52 x 0.52 mm grid, whole, cut
 * by the field of view, and with 5 % of its boundary voxels flipped. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "geom.h"
#include "icp.h"
#include "mesh.h"
#include "pose_cluster.h"
#include "pose_labels.h"
#include "pose_rng.h"
#include "rotation_average.h"
#include "triple_index.h"

#define PI 3.14159265358979323846

static mat3 random_rotation(pose_rng *g)
{
    double q[4];
    for (int k = 0; k < 4; k += 2) {
        double u = pose_rng_uniform(g), v = pose_rng_uniform(g), r = sqrt(-2.0 * log(1.0 - u));
        q[k] = r * cos(2 * PI * v);
        q[k + 1] = r * sin(2 * PI * v);
    }
    return quat_to_mat3(quat_normalize((quat){q[0], q[1], q[2], q[3]}));
}

static vec3 rnd_vec(pose_rng *g, double s)
{
    return vec3_make(s * (2 * pose_rng_uniform(g) - 1), s * (2 * pose_rng_uniform(g) - 1),
                     s * (2 * pose_rng_uniform(g) - 1));
}

static void test_kabsch(pose_rng *g)
{
    double worst_exact = 0, worst_ls = 0;
    for (int k = 0; k < 500; k++) {
        vec3 p[3], q[3];
        mat3 R = random_rotation(g);
        vec3 t = rnd_vec(g, 50);
        for (int j = 0; j < 3; j++) {
            p[j] = rnd_vec(g, 10);
            q[j] = vec3_add(mat3_apply(R, p[j]), t);
        }
        mat3 r;
        vec3 tt;
        CHECK(kabsch_triple(&p[0].x, &p[1].x, &p[2].x, &q[0].x, &q[1].x, &q[2].x, &r, &tt));
        worst_exact = fmax(worst_exact, fmax(rot_angdist(r, R), vec3_dist(tt, t)));
        /* with noise: the general solution maximises trace(R^T H) */
        for (int j = 0; j < 3; j++)
            q[j] = vec3_add(q[j], rnd_vec(g, 0.5));
        CHECK(kabsch_triple(&p[0].x, &p[1].x, &p[2].x, &q[0].x, &q[1].x, &q[2].x, &r, &tt));
        vec3 pc = vec3_scale(vec3_add(vec3_add(p[0], p[1]), p[2]), 1.0 / 3);
        vec3 qc = vec3_scale(vec3_add(vec3_add(q[0], q[1]), q[2]), 1.0 / 3);
        mat3 H = {{{0}}};
        for (int j = 0; j < 3; j++) {
            vec3 a = vec3_sub(p[j], pc), b = vec3_sub(q[j], qc);
            double av[3] = {a.x, a.y, a.z}, bv[3] = {b.x, b.y, b.z};
            for (int u = 0; u < 3; u++)
                for (int v = 0; v < 3; v++)
                    H.m[u][v] += bv[u] * av[v];
        }
        mat3 rg = mat3_orthonormalize(H);
        worst_ls = fmax(worst_ls, rot_angdist(r, rg));
        CHECK_NEAR(vec3_dist(tt, vec3_sub(qc, mat3_apply(r, pc))), 0.0, 1e-9);
    }
    printf("kabsch triples: exact motion to %.2g, noisy triples agree with the general solution to %.2g rad\n",
           worst_exact, worst_ls);
    CHECK(worst_exact < 1e-9);
    CHECK(worst_ls < 1e-7);
    vec3 a = {0, 0, 0}, b = {1, 0, 0}, c = {2, 0, 0};
    mat3 r;
    vec3 t;
    CHECK(!kabsch_triple(&a.x, &b.x, &c.x, &a.x, &b.x, &c.x, &r, &t));
}

static void test_descriptor(pose_rng *g)
{
    enum { N = 40 };
    double p[3 * N], n[3 * N], pm[3 * N], nm[3 * N], pr[3 * N], nr[3 * N];
    for (int i = 0; i < N; i++) {
        vec3 x = rnd_vec(g, 10), u = vec3_unit(rnd_vec(g, 1));
        memcpy(p + 3 * i, &x, sizeof x);
        memcpy(n + 3 * i, &u, sizeof u);
    }
    mat3 R = random_rotation(g);
    vec3 t = rnd_vec(g, 100);
    for (int i = 0; i < N; i++) {
        vec3 x = vec3_add(mat3_apply(R, vec3_make(p[3 * i], p[3 * i + 1], p[3 * i + 2])), t);
        vec3 u = mat3_apply(R, vec3_make(n[3 * i], n[3 * i + 1], n[3 * i + 2]));
        memcpy(pm + 3 * i, &x, sizeof x);
        memcpy(nm + 3 * i, &u, sizeof u);
        /* mirror x -> -x */
        pr[3 * i] = -p[3 * i];
        pr[3 * i + 1] = p[3 * i + 1];
        pr[3 * i + 2] = p[3 * i + 2];
        nr[3 * i] = -n[3 * i];
        nr[3 * i + 1] = n[3 * i + 1];
        nr[3 * i + 2] = n[3 * i + 2];
    }
    tri_set a = {.n = N, .p = p, .nrm = n}, b = {.n = N, .p = pm, .nrm = nm}, m = {.n = N, .p = pr, .nrm = nr};
    double worst = 0;
    int mirror_differs = 0, tested = 0;
    for (int k = 0; k < 300; k++) {
        uint32_t i = pose_rng_below(g, N), j = pose_rng_below(g, N), l = pose_rng_below(g, N);
        if (i == j || j == l || i == l)
            continue;
        tri_triple ta, tb, tm;
        if (!tri_describe(&a, i, j, l, &ta))
            continue;
        CHECK(tri_describe(&b, l, i, j, &tb));      /* corner order does not matter */
        CHECK(tri_describe(&m, i, j, l, &tm));
        tested++;
        for (int c = 0; c < 3; c++) {
            CHECK(ta.v[c] == tb.v[c]);
            worst = fmax(worst, fabs(ta.l[c] - tb.l[c]));
            worst = fmax(worst, fabs(ta.e[c] - tb.e[c]) + fabs(ta.f[c] - tb.f[c]) + fabs(ta.d[c] - tb.d[c]));
        }
        double dm = 0;
        for (int c = 0; c < 3; c++)
            dm += fabs(ta.f[c] - tm.f[c]) + fabs(ta.d[c] - tm.d[c]);
        mirror_differs += dm > 1e-3;
    }
    printf("descriptor: %d triples, rigid invariance to %.2g, the mirror image differs in %d\n", tested, worst,
           mirror_differs);
    CHECK(tested > 200);
    CHECK(worst < 1e-4);                /* float storage */
    CHECK(mirror_differs > 0.95 * tested);
}

/* The bumpy bone's radius factor: the surface is r(th, ph) times the unit
 * sphere, scaled by (9, 7, 12). */
static double bumpy_r(double th, double ph)
{
    return 1 + 0.15 * sin(3 * ph) * sin(2 * th) + 0.1 * cos(5 * th + ph);
}

/* Inside the bumpy bone: the scaled point's radius below r at its angles. */
static int bumpy_inside(vec3 x)
{
    vec3 s = vec3_make(x.x / 9, x.y / 7, x.z / 12);
    double rho = vec3_norm(s);
    if (rho == 0)
        return 1;
    return rho < bumpy_r(acos(s.z / rho), atan2(s.y, s.x));
}

/* A closed, bumpy, asymmetric surface: a lat-long grid of an ellipsoid with
 * bumps, poles as single vertices. */
static void bumpy(mesh *m, int nu, int nv)
{
    sd_error e;
    size_t nvert = (size_t)nu * (size_t)(nv - 1) + 2, nface = 2 * (size_t)nu * (size_t)(nv - 1);
    mesh_alloc(m, nvert, nface, &e);
    size_t k = 0;
    for (int j = 1; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            double th = PI * j / nv, ph = 2 * PI * i / nu;
            double r = bumpy_r(th, ph);
            m->v[3 * k] = 9 * r * sin(th) * cos(ph);
            m->v[3 * k + 1] = 7 * r * sin(th) * sin(ph);
            m->v[3 * k + 2] = 12 * r * cos(th);
            k++;
        }
    size_t top = k++, bot = k++;
    m->v[3 * top] = m->v[3 * top + 1] = 0;
    m->v[3 * top + 2] = 12 * (1 + 0.1);
    m->v[3 * bot] = m->v[3 * bot + 1] = 0;
    m->v[3 * bot + 2] = -12 * (1 + 0.1 * cos(5 * PI));
    size_t f = 0;
#define V(j, i) ((uint32_t)((j - 1) * nu + ((i) % nu)))
    for (int i = 0; i < nu; i++) {
        uint32_t *F = m->f + 3 * f++;
        F[0] = (uint32_t)top;
        F[1] = V(1, i);
        F[2] = V(1, i + 1);
    }
    for (int j = 1; j < nv - 1; j++)
        for (int i = 0; i < nu; i++) {
            uint32_t *F = m->f + 3 * f++;
            F[0] = V(j, i);
            F[1] = V(j + 1, i);
            F[2] = V(j + 1, i + 1);
            F = m->f + 3 * f++;
            F[0] = V(j, i);
            F[1] = V(j + 1, i + 1);
            F[2] = V(j, i + 1);
        }
    for (int i = 0; i < nu; i++) {
        uint32_t *F = m->f + 3 * f++;
        F[0] = (uint32_t)bot;
        F[1] = V(nv - 1, i + 1);
        F[2] = V(nv - 1, i);
    }
#undef V
    m->nf = f;
    mesh_compute_normals(m, &e);
}

/* The bumpy bone at a tessellation and its ICP target. */
static void bumpy_target(mesh *ref, icp_target *tg, int nu, int nv)
{
    sd_error e;
    *ref = (mesh){0};
    bumpy(ref, nu, nv);
    CHECK(icp_target_build(tg, ref, &e) == SD_OK);
}

static void test_icp(pose_rng *g)
{
    mesh ref;
    sd_error e;
    icp_target tg;
    bumpy_target(&ref, &tg, 160, 120);
    /* the detail: the same surface tessellated differently, moved by the
     * inverse of (R, t) */
    mesh det = {0};
    bumpy(&det, 101, 77);
    mat3 R = mat3_mul(mat3_rot_z(0.05), mat3_rot_x(-0.04));
    vec3 t = vec3_make(0.6, -0.4, 0.3);
    for (int variant = 0; variant < 2; variant++) {
        size_t np = 0;
        double *p = malloc(det.nv * 3 * sizeof *p), *n = malloc(det.nv * 3 * sizeof *n);
        for (size_t i = 0; i < det.nv; i++) {
            vec3 x = vec3_make(det.v[3 * i], det.v[3 * i + 1], det.v[3 * i + 2]);
            if (variant == 1 && x.z > 4)        /* a cut field of view: the top is missing */
                continue;
            vec3 xd = mat3_apply(mat3_transpose(R), vec3_sub(x, t));
            vec3 nd = mat3_apply(mat3_transpose(R), vec3_make(det.vn[3 * i], det.vn[3 * i + 1], det.vn[3 * i + 2]));
            memcpy(p + 3 * np, &xd, sizeof xd);
            memcpy(n + 3 * np, &nd, sizeof nd);
            np++;
        }
        icp_source src = {p, n, np};
        icp_params ip;
        icp_defaults(&ip);
        icp_result r;
        CHECK(icp_run(&tg, &src, &ip, mat3_identity(), vec3_make(0, 0, 0), &r, &e) == SD_OK);
        printf("icp %s: %d iterations, rotation error %.2g rad, translation error %.2g mm, rms %.2g, overlap %.3f\n",
               variant ? "cut" : "whole", r.iterations, rot_angdist(r.r, R), vec3_dist(r.t, t), r.rms, r.overlap);
        CHECK(r.converged);
        /* the two tessellations differ by up to ~0.03 mm */
        CHECK(rot_angdist(r.r, R) < 2e-4);
        CHECK(vec3_dist(r.t, t) < 5e-3);
        CHECK(r.overlap > 0.99);
        CHECK(r.eig[0] > 0);
        free(p);
        free(n);
    }
    (void)g;
    icp_target_free(&tg);
    mesh_free(&ref);
    mesh_free(&det);
}


/* pose_labels.h against a known motion: the detail image holds the bumpy
 * bone moved by the inverse of (R, t), labelled at its voxel centres on an
 * oblique 0.99 x 0.52 x 0.52 mm grid; the reference is its fine
 * tessellation. From a start 0.3 deg and 0.1 mm off, the refinement must
 * land near (R, t), to what the soft count of wrong-side voxels leaves: its
 * optimum is not exactly the truth (started there it moves away by the same
 * amount), as the lattice's offsets near the surface are not uniform patch
 * by patch. Variants: the grid cut at 60 % of the bone's height
 * (a field of view that ends inside the bone), and 5 % of the boundary
 * voxels flipped (segmentation noise: the cut leaves them out). */
static void test_label_fit(pose_rng *g)
{
    mesh ref;
    sd_error e;
    icp_target tg;
    bumpy_target(&ref, &tg, 400, 300);
    mat3 R = mat3_mul(mat3_rot_z(0.3), mat3_rot_x(-0.2));
    vec3 t = vec3_make(4.0, -3.0, 2.0);
    mat3 Q = mat3_mul(mat3_rot_y(0.25), mat3_rot_z(-0.15));    /* the grid's axes */
    const double vox[3] = {0.99, 0.52, 0.52};
    for (int variant = 0; variant < 3; variant++) {
        /* the bone's extent in grid coordinates (detail x_d = R^T (x - t)) */
        double lo[3] = {1e30, 1e30, 1e30}, hi[3] = {-1e30, -1e30, -1e30};
        for (size_t i = 0; i < ref.nv; i++) {
            vec3 xd = mat3_apply(mat3_transpose(R), vec3_sub(vec3_make(ref.v[3 * i], ref.v[3 * i + 1], ref.v[3 * i + 2]), t));
            vec3 q = mat3_apply(mat3_transpose(Q), xd);
            double a[3] = {q.x, q.y, q.z};
            for (int k = 0; k < 3; k++) {
                lo[k] = fmin(lo[k], a[k] - 3);
                hi[k] = fmax(hi[k], a[k] + 3);
            }
        }
        if (variant == 1)
            hi[2] = lo[2] + 0.6 * (hi[2] - lo[2]);
        size_t dim[3];
        double aff[16] = {0};
        for (int k = 0; k < 3; k++)
            dim[k] = (size_t)ceil((hi[k] - lo[k]) / vox[k]);
        vec3 o = mat3_apply(Q, vec3_make(lo[0], lo[1], lo[2]));
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++)
                aff[4 * r + k] = Q.m[r][k] * vox[k];
            aff[4 * r + 3] = (&o.x)[r];
        }
        aff[15] = 1;
        volume lab;
        CHECK(volume_create(&lab, dim, VOLUME_LABEL, aff, &e) == SD_OK);
        uint16_t *d = lab.data;
        for (size_t k = 0; k < dim[2]; k++)
            for (size_t j = 0; j < dim[1]; j++)
                for (size_t i = 0; i < dim[0]; i++) {
                    double x[3];
                    volume_to_mm(&lab, (double)i, (double)j, (double)k, x);
                    vec3 xr = vec3_add(mat3_apply(R, vec3_make(x[0], x[1], x[2])), t);
                    d[volume_index(&lab, i, j, k)] = (uint16_t)(bumpy_inside(xr) ? 2 : 0);
                }
        size_t flipped = 0;
        if (variant == 2) {
            /* flip 5 % of the voxels that have a neighbour of the other kind */
            uint16_t *copy = malloc(volume_count(&lab) * sizeof *copy);
            memcpy(copy, d, volume_count(&lab) * sizeof *copy);
            for (size_t k = 1; k + 1 < dim[2]; k++)
                for (size_t j = 1; j + 1 < dim[1]; j++)
                    for (size_t i = 1; i + 1 < dim[0]; i++) {
                        size_t c = volume_index(&lab, i, j, k);
                        int b = copy[c] != copy[c - 1] || copy[c] != copy[c + 1] ||
                                copy[c] != copy[volume_index(&lab, i, j - 1, k)] ||
                                copy[c] != copy[volume_index(&lab, i, j + 1, k)] ||
                                copy[c] != copy[volume_index(&lab, i, j, k - 1)] ||
                                copy[c] != copy[volume_index(&lab, i, j, k + 1)];
                        if (b && pose_rng_uniform(g) < 0.05) {
                            d[c] = (uint16_t)(copy[c] ? 0 : 2);
                            flipped++;
                        }
                    }
            free(copy);
        }
        xform truth = xform_make(R, t);
        xform start = xform_make(mat3_mul(mat3_axis_angle(vec3_make(0.3, 1, -0.5), 0.3 * PI / 180), R),
                                 vec3_add(t, vec3_make(0.06, -0.05, 0.06)));
        label_fit_params lp;
        label_fit_defaults(&lp);
        label_fit_result lr;
        CHECK(label_fit_refine(&lab, 2, &tg, start, &lp, &lr, &e) == SD_OK);
        /* errors at the bone's centre (the detail image's origin of the bone: -R^T t) */
        vec3 c = mat3_apply(mat3_transpose(R), vec3_scale(t, -1));
        double a0 = rot_angdist(xform_rot(start), R) * 180 / PI, a1 = rot_angdist(xform_rot(lr.pose), R) * 180 / PI;
        double d0 = vec3_dist(xform_point(start, c), xform_point(truth, c));
        double d1 = vec3_dist(xform_point(lr.pose, c), xform_point(truth, c));
        static const char *names[] = {"whole", "cut at 60 %", "5 % of the boundary flipped"};
        printf("label fit (%s, %zu x %zu x %zu voxels%s): %zu boundary voxels, %zu used, %zu wrong side, %zu outliers, "
               "%d steps; start %.3f deg %.4f mm -> %.4f deg %.5f mm from the truth\n",
               names[variant], dim[0], dim[1], dim[2], variant == 2 ? ", flipped" : "", lr.boundary_voxels, lr.used,
               lr.wrong_side, lr.outliers, lr.steps, a0, d0, a1, d1);
        if (variant == 2)
            printf("  %zu voxels flipped\n", flipped);
        CHECK(lr.converged);
        CHECK(lr.used > 1000);
        /* measured: 0.036 / 0.066 / 0.093 deg and 0.0040 / 0.0046 / 0.0029 mm (with tau down to
         * 0.075 voxel and the cut at 0.3: 0.072 / 0.125 / 0.101 deg; the soft count's optimum is
         * not exactly at the truth: the voxel lattice's offsets near the surface are not uniform
         * patch by patch; starting at the truth ends at the same place) */
        static const double tol_deg[3] = {0.055, 0.1, 0.13}, tol_mm[3] = {0.006, 0.007, 0.0045};
        CHECK(a1 < tol_deg[variant]);
        CHECK(d1 < tol_mm[variant]);
        CHECK(variant != 2 || lr.outliers > flipped / 2);
        CHECK(variant == 2 || lr.outliers == 0);
        volume_free(&lab);
    }
    /* too few boundary voxels: an error, not a pose */
    {
        size_t dim[3] = {8, 8, 8};
        volume lab;
        CHECK(volume_create(&lab, dim, VOLUME_LABEL, NULL, &e) == SD_OK);
        ((uint16_t *)lab.data)[volume_index(&lab, 4, 4, 4)] = 2;
        label_fit_params lp;
        label_fit_defaults(&lp);
        label_fit_result lr;
        CHECK(label_fit_refine(&lab, 2, &tg, xform_identity(), &lp, &lr, &e) == SD_EDATA);
        printf("tiny label: %s\n", e.msg);
        volume_free(&lab);
    }
    icp_target_free(&tg);
    mesh_free(&ref);
}

int main(void)
{
    pose_rng g;
    pose_rng_seed(&g, 7, 0);
    test_kabsch(&g);
    test_descriptor(&g);
    test_icp(&g);
    test_label_fit(&g);
    return check_done("test_pose_parts");
}
