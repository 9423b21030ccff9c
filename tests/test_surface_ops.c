/* Surface operations of SPEC §3 steps 5-9 on meshes whose answers are known
 * by hand: spatial index vs brute force, dilation exactly along the normals,
 * Laplacian smoothing (explicit, Taubin, implicit) against hand values,
 * crop to one open patch, quality numbers of the octahedron and icosahedron
 * and the curvature of a sphere; explicit smoothing speed on 200k vertices. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "check.h"
#include "correct.h"
#include "crop.h"
#include "dilate.h"
#include "laplace.h"
#include "mesh.h"
#include "quality.h"
#include "slice.h"
#include "spatial_grid.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---- mesh builders ---- */

static void must(sd_status s, const sd_error *e)
{
    if (s) {
        fprintf(stderr, "unexpected failure: %s\n", e->msg);
        exit(1);
    }
}

static void make_octahedron(mesh *m, double r)
{
    sd_error e;
    must(mesh_alloc(m, 6, 8, &e), &e);
    const double v[18] = {r, 0, 0, -r, 0, 0, 0, r, 0, 0, -r, 0, 0, 0, r, 0, 0, -r};
    const uint32_t f[24] = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
    memcpy(m->v, v, sizeof v);
    memcpy(m->f, f, sizeof f);
}

static void make_icosahedron(mesh *m, double r)
{
    sd_error e;
    must(mesh_alloc(m, 12, 20, &e), &e);
    const double t = (1 + sqrt(5.0)) / 2;
    const double v[36] = {-1, t, 0, 1, t, 0, -1, -t, 0, 1, -t, 0, 0, -1, t, 0, 1, t,
                          0, -1, -t, 0, 1, -t, t, 0, -1, t, 0, 1, -t, 0, -1, -t, 0, 1};
    const uint32_t f[60] = {0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4,
                            11, 10, 2, 10, 7, 6, 7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8,
                            3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1};
    double s = r / sqrt(1 + t * t);
    for (int i = 0; i < 36; i++)
        m->v[i] = v[i] * s;
    memcpy(m->f, f, sizeof f);
}

/* Loop-free midpoint subdivision projected onto the sphere of radius r. */
static void subdivide_sphere(mesh *m, double r)
{
    sd_error e;
    size_t nv = m->nv, nf = m->nf, ne = nv + nf;   /* E = V + F - 2 for a sphere */
    mesh o;
    must(mesh_alloc(&o, nv + ne, 4 * nf, &e), &e);
    memcpy(o.v, m->v, 3 * nv * sizeof(double));
    /* open-addressing map edge -> new vertex */
    size_t cap = 1;
    while (cap < 4 * ne)
        cap <<= 1;
    uint64_t *key = malloc(cap * sizeof *key);
    uint32_t *val = malloc(cap * sizeof *val);
    for (size_t k = 0; k < cap; k++)
        key[k] = UINT64_MAX;
    size_t next = nv;
    for (size_t t = 0; t < nf; t++) {
        uint32_t c[3], mid[3];
        memcpy(c, m->f + 3 * t, sizeof c);
        for (int k = 0; k < 3; k++) {
            uint32_t a = c[k], b = c[(k + 1) % 3];
            uint64_t kk = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
            size_t h = (size_t)((kk * 0x9E3779B97F4A7C15ull) >> 20) & (cap - 1);
            while (key[h] != UINT64_MAX && key[h] != kk)
                h = (h + 1) & (cap - 1);
            if (key[h] == UINT64_MAX) {
                key[h] = kk;
                val[h] = (uint32_t)next;
                double *p = o.v + 3 * next, len = 0;
                for (int d = 0; d < 3; d++) {
                    p[d] = 0.5 * (m->v[3 * a + d] + m->v[3 * b + d]);
                    len += p[d] * p[d];
                }
                len = sqrt(len);
                for (int d = 0; d < 3; d++)
                    p[d] *= r / len;
                next++;
            }
            mid[k] = val[h];
        }
        uint32_t nf4[12] = {c[0], mid[0], mid[2], mid[0], c[1], mid[1], mid[2], mid[1], c[2], mid[0], mid[1], mid[2]};
        memcpy(o.f + 12 * t, nf4, sizeof nf4);
    }
    o.nv = next;
    free(key);
    free(val);
    mesh_free(m);
    *m = o;
}

static void make_icosphere(mesh *m, double r, int levels)
{
    make_icosahedron(m, r);
    for (int k = 0; k < levels; k++)
        subdivide_sphere(m, r);
}

/* A flat square sheet z = z0 of n x n quads (2 triangles each), centred at
 * (cx, cy), side L; normals +z. */
static void make_sheet(mesh *m, double cx, double cy, double z0, double L, int n)
{
    sd_error e;
    must(mesh_alloc(m, (size_t)(n + 1) * (n + 1), (size_t)2 * n * n, &e), &e);
    for (int j = 0; j <= n; j++)
        for (int i = 0; i <= n; i++) {
            double *p = m->v + 3 * (size_t)(j * (n + 1) + i);
            p[0] = cx - L / 2 + L * i / n;
            p[1] = cy - L / 2 + L * j / n;
            p[2] = z0;
        }
    size_t q = 0;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            uint32_t a = (uint32_t)(j * (n + 1) + i), b = a + 1, c = a + (uint32_t)n + 1, d = c + 1;
            uint32_t t[6] = {a, b, d, a, d, c};
            memcpy(m->f + 6 * q, t, sizeof t);
            q++;
        }
}

/* A torus grid of nu x nw vertices (radii R, r). */
static void make_torus(mesh *m, double R, double r, int nu, int nw)
{
    sd_error e;
    must(mesh_alloc(m, (size_t)nu * nw, (size_t)2 * nu * nw, &e), &e);
    for (int j = 0; j < nw; j++)
        for (int i = 0; i < nu; i++) {
            double u = 2 * M_PI * i / nu, w = 2 * M_PI * j / nw;
            double *p = m->v + 3 * (size_t)(j * nu + i);
            p[0] = (R + r * cos(w)) * cos(u);
            p[1] = (R + r * cos(w)) * sin(u);
            p[2] = r * sin(w);
        }
    size_t q = 0;
    for (int j = 0; j < nw; j++)
        for (int i = 0; i < nu; i++) {
            uint32_t a = (uint32_t)(j * nu + i), b = (uint32_t)(j * nu + (i + 1) % nu);
            uint32_t c = (uint32_t)(((j + 1) % nw) * nu + i), d = (uint32_t)(((j + 1) % nw) * nu + (i + 1) % nu);
            uint32_t t[6] = {a, b, d, a, d, c};
            memcpy(m->f + 6 * q, t, sizeof t);
            q++;
        }
}

static uint64_t rng_state = 88172645463325252ull;
static double urand(void)       /* xorshift64, uniform in [0, 1) */
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

static void radial_noise(mesh *m, double amp)
{
    for (size_t i = 0; i < m->nv; i++) {
        double *p = m->v + 3 * i, len = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        double f = 1 + amp * (2 * urand() - 1) / len;
        for (int d = 0; d < 3; d++)
            p[d] *= f;
    }
}

static double enclosed_volume(const mesh *m)
{
    mesh_topology t;
    sd_error e;
    must(mesh_topology_check(m, &t, &e), &e);
    return t.volume;
}

static double mean_radius(const mesh *m)
{
    double s = 0;
    for (size_t i = 0; i < m->nv; i++) {
        const double *p = m->v + 3 * i;
        s += sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    }
    return s / (double)m->nv;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- tests ---- */

static void test_spatial_grid(void)
{
    sd_error e;
    enum { N = 3000, Q = 400 };
    double *pts = malloc(3 * N * sizeof *pts);
    for (int i = 0; i < N; i++) {      /* points on a sphere shell plus a cluster */
        double u = urand() * 2 - 1, a = urand() * 2 * M_PI, s = sqrt(1 - u * u);
        double r = i % 10 ? 10 : 0.1;
        pts[3 * i] = r * s * cos(a);
        pts[3 * i + 1] = r * s * sin(a) * 0.5;
        pts[3 * i + 2] = r * u + 3;
    }
    sgrid g;
    must(sgrid_build_points(&g, pts, N, &e), &e);
    int bad = 0;
    for (int q = 0; q < Q; q++) {
        double x[3] = {40 * urand() - 20, 40 * urand() - 20, 40 * urand() - 17};
        double d2;
        size_t got = sgrid_nearest_point(&g, x, INFINITY, &d2);
        size_t want = 0;
        double best = INFINITY;
        for (int i = 0; i < N; i++) {
            double dx = pts[3 * i] - x[0], dy = pts[3 * i + 1] - x[1], dz = pts[3 * i + 2] - x[2];
            double dd = dx * dx + dy * dy + dz * dz;
            if (dd < best) {
                best = dd;
                want = (size_t)i;
            }
        }
        bad += got != want || d2 != best;
        /* bounded query */
        size_t lim = sgrid_nearest_point(&g, x, 1.0, &d2);
        bad += (best <= 1.0) ? lim != want : lim != SIZE_MAX;
    }
    CHECK(bad == 0);
    sgrid_free(&g);
    free(pts);

    /* triangles: nearest point vs brute force on a noisy icosphere */
    mesh m;
    make_icosphere(&m, 5, 3);
    radial_noise(&m, 0.3);
    must(sgrid_build_triangles(&g, m.v, m.nv, m.f, m.nf, &e), &e);
    bad = 0;
    double maxerr = 0;
    for (int q = 0; q < Q; q++) {
        double x[3] = {16 * urand() - 8, 16 * urand() - 8, 16 * urand() - 8}, d, cl[3];
        size_t got = sgrid_nearest_triangle(&g, x, INFINITY, &d, cl);
        double best = INFINITY;
        for (size_t t = 0; t < m.nf; t++) {
            double dd = point_triangle_dist2(x, m.v + 3 * m.f[3 * t], m.v + 3 * m.f[3 * t + 1], m.v + 3 * m.f[3 * t + 2],
                                             NULL);
            if (dd < best)
                best = dd;
        }
        bad += got == SIZE_MAX;
        maxerr = fmax(maxerr, fabs(d - sqrt(best)));
        double cd = sqrt((cl[0] - x[0]) * (cl[0] - x[0]) + (cl[1] - x[1]) * (cl[1] - x[1]) + (cl[2] - x[2]) * (cl[2] - x[2]));
        maxerr = fmax(maxerr, fabs(cd - d));
    }
    CHECK(bad == 0);
    CHECK_NEAR(maxerr, 0, 1e-12);
    sgrid_free(&g);
    mesh_free(&m);

    /* point-triangle distance by hand: unit right triangle in z = 0 */
    const double A[3] = {0, 0, 0}, B[3] = {1, 0, 0}, C[3] = {0, 1, 0};
    const double p1[3] = {0.25, 0.25, 2}, p2[3] = {2, 2, 0}, p3[3] = {-1, -1, 1}, p4[3] = {0.5, -3, 4};
    double cl[3];
    CHECK_NEAR(point_triangle_dist2(p1, A, B, C, cl), 4, 1e-15);
    CHECK_NEAR(point_triangle_dist2(p2, A, B, C, cl), 2 * 1.5 * 1.5, 1e-15);   /* to (0.5, 0.5, 0) */
    CHECK_NEAR(cl[0], 0.5, 1e-15);
    CHECK_NEAR(point_triangle_dist2(p3, A, B, C, cl), 3, 1e-15);
    CHECK_NEAR(point_triangle_dist2(p4, A, B, C, cl), 25, 1e-15);
    const double D1[3] = {0, 0, 0}, D2[3] = {1, 0, 0}, D3[3] = {2, 0, 0};          /* degenerate */
    const double p5[3] = {1.5, 1, 0};
    CHECK_NEAR(point_triangle_dist2(p5, D1, D2, D3, cl), 1, 1e-15);
}

static void test_dilation(void)
{
    sd_error e;
    mesh m, ref;
    make_icosphere(&m, 10, 3);
    radial_noise(&m, 0.5);                 /* not a sphere any more */
    must(mesh_copy(&m, &ref, &e), &e);
    must(mesh_compute_normals(&ref, &e), &e);
    dilate_params p = {.thickness = 1.2, .smooth_iterations = 0};
    dilate_report rep;
    must(dilate_mesh(&m, &p, &rep, &e), &e);
    double worst_len = 0, worst_dir = 0;
    for (size_t i = 0; i < m.nv; i++) {
        double d[3], len = 0, along = 0;
        for (int a = 0; a < 3; a++) {
            d[a] = m.v[3 * i + a] - ref.v[3 * i + a];
            len += d[a] * d[a];
            along += d[a] * ref.vn[3 * i + a];
        }
        len = sqrt(len);
        worst_len = fmax(worst_len, fabs(len - 1.2));
        worst_dir = fmax(worst_dir, fabs(along - 1.2));
    }
    CHECK_NEAR(worst_len, 0, 1e-9);
    CHECK_NEAR(worst_dir, 0, 1e-9);
    CHECK(rep.moved == m.nv && rep.unmoved == 0);
    CHECK(rep.volume_after > rep.volume_before);
    /* with one smoothing iteration the default pipeline still grows the bone */
    mesh m2;
    must(mesh_copy(&ref, &m2, &e), &e);
    dilate_defaults(&p);
    CHECK_NEAR(p.thickness, 1.2, 0);
    CHECK(p.smooth_iterations == 1);
    must(dilate_mesh(&m2, &p, &rep, &e), &e);
    CHECK(rep.volume_after > rep.volume_before);
    mesh_free(&m);
    mesh_free(&m2);
    mesh_free(&ref);
}

static void test_laplace_hand(void)
{
    sd_error e;
    mesh m;
    laplace_params p;
    /* octahedron with the top vertex moved to z = 2: by hand (eq. 3.21,
     * lambda = 1) top and bottom go to the mean of their rings (0,0,0), and
     * (1,0,0) to the mean of (0,+-1,0), (0,0,2), (0,0,-1) = (0, 0, 0.25) */
    make_octahedron(&m, 1);
    m.v[3 * 4 + 2] = 2;
    laplace_defaults(&p, LAPLACE_EXPLICIT);
    CHECK_NEAR(p.lambda, 1, 0);
    CHECK(p.iterations == 1);
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    const double want1[18] = {0, 0, 0.25, 0, 0, 0.25, 0, 0, 0.25, 0, 0, 0.25, 0, 0, 0, 0, 0, 0};
    double worst = 0;
    for (int i = 0; i < 18; i++)
        worst = fmax(worst, fabs(m.v[i] - want1[i]));
    CHECK_NEAR(worst, 0, 1e-15);
    mesh_free(&m);

    /* lambda = 0.5: halfway to those targets */
    make_octahedron(&m, 1);
    m.v[3 * 4 + 2] = 2;
    p.lambda = 0.5;
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    const double want2[18] = {0.5, 0, 0.125, -0.5, 0, 0.125, 0, 0.5, 0.125, 0, -0.5, 0.125, 0, 0, 1, 0, 0, -0.5};
    worst = 0;
    for (int i = 0; i < 18; i++)
        worst = fmax(worst, fabs(m.v[i] - want2[i]));
    CHECK_NEAR(worst, 0, 1e-15);
    mesh_free(&m);

    /* Taubin on the regular octahedron: L x = -x at every vertex, so one
     * iteration scales by (1 - lambda)(1 - mu) */
    make_octahedron(&m, 1);
    laplace_defaults(&p, LAPLACE_TAUBIN);
    CHECK_NEAR(p.lambda, 0.5, 0);
    CHECK_NEAR(p.mu, -0.53, 0);
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    CHECK_NEAR(m.v[0], 0.5 * 1.53, 1e-15);
    CHECK_NEAR(m.v[3 * 4 + 2], 0.5 * 1.53, 1e-15);
    mesh_free(&m);

    /* implicit: (I - lambda L) x' = x with L x = -x gives x' = x / (1 + lambda) */
    make_octahedron(&m, 1);
    laplace_defaults(&p, LAPLACE_IMPLICIT);
    p.lambda = 0.7;
    p.iterations = 2;
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    CHECK_NEAR(m.v[0], 1 / (1.7 * 1.7), 1e-12);
    CHECK_NEAR(m.v[3 * 5 + 2], -1 / (1.7 * 1.7), 1e-12);
    mesh_free(&m);

    /* implicit on the perturbed octahedron: the solution satisfies
     * x' - lambda L x' = x (check the residual by an explicit step) */
    make_octahedron(&m, 1);
    m.v[3 * 4 + 2] = 2;
    mesh x0;
    must(mesh_copy(&m, &x0, &e), &e);
    p.iterations = 1;
    p.lambda = 0.8;
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    mesh_rings r;
    must(mesh_rings_build(&m, &r, &e), &e);
    double y[18];
    laplace_step(&r, m.v, y, -0.8);        /* x' - 0.8 L x' */
    worst = 0;
    for (int i = 0; i < 18; i++)
        worst = fmax(worst, fabs(y[i] - x0.v[i]));
    CHECK_NEAR(worst, 0, 1e-12);
    mesh_rings_free(&r);
    mesh_free(&m);
    mesh_free(&x0);

    /* zero iterations leave the mesh alone; bad parameters are refused */
    make_octahedron(&m, 1);
    laplace_defaults(&p, LAPLACE_EXPLICIT);
    p.iterations = 0;
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    CHECK_NEAR(m.v[0], 1, 0);
    p.iterations = 1;
    p.lambda = -1;
    CHECK(laplace_smooth(&m, NULL, &p, &e) == SD_EUSAGE);
    laplace_defaults(&p, LAPLACE_TAUBIN);
    p.mu = 0.3;
    CHECK(laplace_smooth(&m, NULL, &p, &e) == SD_EUSAGE);
    mesh_free(&m);
}

static void test_laplace_variants(void)
{
    sd_error e;
    mesh base;
    make_icosphere(&base, 10, 4);
    radial_noise(&base, 0.2);
    double v0 = enclosed_volume(&base);

    /* Taubin keeps the volume far better than explicit smoothing */
    mesh a, b;
    must(mesh_copy(&base, &a, &e), &e);
    must(mesh_copy(&base, &b, &e), &e);
    laplace_params p;
    laplace_defaults(&p, LAPLACE_EXPLICIT);
    p.iterations = 10;
    must(laplace_smooth(&a, NULL, &p, &e), &e);
    laplace_defaults(&p, LAPLACE_TAUBIN);
    p.iterations = 10;
    must(laplace_smooth(&b, NULL, &p, &e), &e);
    double loss_exp = fabs(enclosed_volume(&a) - v0) / v0, loss_tau = fabs(enclosed_volume(&b) - v0) / v0;
    printf("volume change after 10 iterations: explicit %.4f %%, taubin %.4f %%\n", 100 * loss_exp, 100 * loss_tau);
    CHECK(loss_tau < 0.2 * loss_exp);
    /* both smooth: the radial noise goes down */
    mesh_free(&a);
    mesh_free(&b);

    /* implicit vs explicit for small lambda: equal to first order,
     * (I - lambda L)^-1 = I + lambda L + O(lambda^2) */
    double lam[2] = {1e-2, 1e-3}, diff[2], step[2];
    for (int k = 0; k < 2; k++) {
        must(mesh_copy(&base, &a, &e), &e);
        must(mesh_copy(&base, &b, &e), &e);
        laplace_defaults(&p, LAPLACE_EXPLICIT);
        p.lambda = lam[k];
        must(laplace_smooth(&a, NULL, &p, &e), &e);
        laplace_defaults(&p, LAPLACE_IMPLICIT);
        p.lambda = lam[k];
        must(laplace_smooth(&b, NULL, &p, &e), &e);
        diff[k] = step[k] = 0;
        for (size_t i = 0; i < 3 * base.nv; i++) {
            diff[k] = fmax(diff[k], fabs(a.v[i] - b.v[i]));
            step[k] = fmax(step[k], fabs(a.v[i] - base.v[i]));
        }
        mesh_free(&a);
        mesh_free(&b);
    }
    printf("implicit vs explicit: lambda 1e-2: diff %.3g (step %.3g); lambda 1e-3: diff %.3g (step %.3g)\n", diff[0],
           step[0], diff[1], step[1]);
    CHECK(diff[0] < 0.05 * step[0]);
    CHECK(diff[1] < 0.005 * step[1]);
    CHECK(diff[1] < 0.02 * diff[0]);            /* quadratic: ratio ~ 1/100 */
    CHECK(diff[1] > 0.005 * diff[0]);
    mesh_free(&base);
}

static void test_laplace_speed(void)
{
    sd_error e;
    mesh m;
    make_torus(&m, 30, 10, 500, 400);        /* 200 000 vertices */
    mesh_rings r;
    must(mesh_rings_build(&m, &r, &e), &e);
    double *tmp = malloc(3 * m.nv * sizeof *tmp);
    laplace_step(&r, m.v, tmp, 1.0);          /* warm up */
    int iters = 20;
    double t0 = now_s();
    for (int k = 0; k < iters; k += 2) {
        laplace_step(&r, m.v, tmp, 1.0);
        laplace_step(&r, tmp, m.v, 1.0);
    }
    double ms = 1e3 * (now_s() - t0) / iters;
    printf("explicit Laplacian, %zu vertices: %.2f ms per iteration (target <= 50)\n", m.nv, ms);
    CHECK(ms <= 50);
    /* the whole laplace_smooth call, rings included */
    laplace_params p;
    laplace_defaults(&p, LAPLACE_EXPLICIT);
    p.iterations = 3;
    t0 = now_s();
    must(laplace_smooth(&m, &r, &p, &e), &e);
    printf("laplace_smooth, 3 iterations with given rings: %.2f ms\n", 1e3 * (now_s() - t0));
    free(tmp);
    mesh_rings_free(&r);
    mesh_free(&m);
}

static void test_crop(void)
{
    sd_error e;
    mesh sph, opp, out;
    make_icosphere(&sph, 10, 4);
    /* opposing: a sheet above the north pole at z = 11, and a small sheet
     * near the south pole at z = -12 (also within 4 mm, smaller patch) */
    mesh top, bot;
    make_sheet(&top, 0, 0, 11, 30, 30);
    make_sheet(&bot, 0, 0, -12, 2, 4);
    must(mesh_alloc(&opp, top.nv + bot.nv, top.nf + bot.nf, &e), &e);
    memcpy(opp.v, top.v, 3 * top.nv * sizeof(double));
    memcpy(opp.v + 3 * top.nv, bot.v, 3 * bot.nv * sizeof(double));
    memcpy(opp.f, top.f, 3 * top.nf * sizeof(uint32_t));
    for (size_t i = 0; i < 3 * bot.nf; i++)
        opp.f[3 * top.nf + i] = bot.f[i] + (uint32_t)top.nv;
    crop_params p;
    crop_defaults(&p);
    CHECK_NEAR(p.distance, 4, 0);
    CHECK_NEAR(p.grow_angle, 50, 0);
    /* SPEC §3 step 8's rule alone */
    p.grow_angle = 0;
    crop_report rep;
    must(crop_mesh(&sph, &opp, &p, &out, &rep, &e), &e);
    /* expected: faces with centroid z > 7 (distance to the top sheet < 4) */
    size_t want = 0, want_bottom = 0;
    for (size_t t = 0; t < sph.nf; t++) {
        double cz = 0;
        for (int k = 0; k < 3; k++)
            cz += sph.v[3 * sph.f[3 * t + k] + 2] / 3;
        want += cz > 7;
        want_bottom += cz < -8;             /* near the small sheet: within 4 mm of z = -12 */
    }
    printf("crop: %zu faces in, %zu selected, %zu components, %zu kept (cap z > 7: %zu)\n", rep.faces_in,
           rep.selected, rep.components, rep.kept, want);
    CHECK(rep.components == 2);
    CHECK(rep.kept == want);
    CHECK(rep.dropped_faces > 0 && rep.dropped_faces < want_bottom);
    CHECK(out.nf == want);
    mesh_topology t;
    must(mesh_topology_check(&out, &t, &e), &e);
    CHECK(t.components == 1);
    CHECK(!t.closed);
    CHECK(t.boundary_edges > 0);
    CHECK(t.manifold);
    double zmin = INFINITY;
    for (size_t i = 0; i < out.nv; i++)
        zmin = fmin(zmin, out.v[3 * i + 2]);
    CHECK(zmin > 6);
    mesh_free(&out);

    /* with the default growth: the cap z > 7 plus the faces whose normal is
     * within 50 degrees of its mean normal (+z), all within 0.8 mm of it */
    crop_defaults(&p);
    must(crop_mesh(&sph, &opp, &p, &out, &rep, &e), &e);
    size_t want_grow = 0;
    for (size_t t = 0; t < sph.nf; t++) {
        const double *a = sph.v + 3 * sph.f[3 * t], *b = sph.v + 3 * sph.f[3 * t + 1], *c = sph.v + 3 * sph.f[3 * t + 2];
        double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
        double ln = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), cz = (a[2] + b[2] + c[2]) / 3;
        want_grow += cz > 7 || n[2] / ln >= cos(50 * acos(-1.0) / 180);
    }
    printf("crop with growth: %zu contact faces, %zu grown, %zu kept (expected %zu)\n", rep.contact_faces,
           rep.grown_faces, rep.kept, want_grow);
    CHECK(rep.contact_faces == want && rep.kept == want_grow && rep.grown_faces == want_grow - want);
    must(mesh_topology_check(&out, &t, &e), &e);
    CHECK(t.components == 1 && !t.closed && t.manifold);
    mesh_free(&out);
    /* growth limited to 0 mm along the surface: the contact zone alone */
    p.grow_distance = 0;
    must(crop_mesh(&sph, &opp, &p, &out, &rep, &e), &e);
    CHECK(rep.kept == want && rep.grown_faces == 0);
    mesh_free(&out);
    p.grow_angle = 180;
    CHECK(crop_mesh(&sph, &opp, &p, &out, &rep, &e) == SD_EUSAGE);
    crop_defaults(&p);

    /* sphere region: the same cap by centroid inside a ball round the pole */
    p.mode = CROP_SPHERE;
    p.sphere[0] = 0;
    p.sphere[1] = 0;
    p.sphere[2] = 10;
    p.sphere[3] = 3;
    must(crop_mesh(&sph, NULL, &p, &out, &rep, &e), &e);
    CHECK(rep.components == 1 && out.nf > 0);
    mesh_free(&out);
    /* box region */
    p.mode = CROP_BOX;
    double box[6] = {-20, -20, 9, 20, 20, 20};
    memcpy(p.box, box, sizeof box);
    must(crop_mesh(&sph, NULL, &p, &out, &rep, &e), &e);
    CHECK(rep.components == 1 && out.nf > 0);
    mesh_free(&out);

    /* nothing within reach: an error, no output */
    crop_defaults(&p);
    mesh far;
    make_sheet(&far, 0, 0, 100, 10, 2);
    CHECK(crop_mesh(&sph, &far, &p, &out, &rep, &e) == SD_EDATA);
    printf("empty crop message: %s\n", e.msg);
    CHECK(strstr(e.msg, "no face within") != NULL);
    CHECK(out.nf == 0 && out.v == NULL);
    mesh_free(&far);
    mesh_free(&sph);
    mesh_free(&opp);
    mesh_free(&top);
    mesh_free(&bot);
}

static void test_quality_hand(void)
{
    sd_error e;
    mesh m;
    quality_report q;
    /* octahedron, circumradius 1: 8 equilateral faces of edge sqrt 2, area
     * sqrt(3)/2 each; volume 4/3 */
    make_octahedron(&m, 1);
    must(quality_compute(&m, NULL, 0, NULL, &q, &e), &e);
    CHECK(q.vertices == 6 && q.faces == 8);
    CHECK(q.topo.closed && q.topo.manifold && q.topo.oriented && q.topo.genus == 0);
    CHECK_NEAR(q.area_mean, sqrt(3.0) / 2, 1e-14);
    CHECK_NEAR(q.area_sd, 0, 1e-14);
    CHECK_NEAR(q.area_total, 4 * sqrt(3.0), 1e-13);
    CHECK_NEAR(q.edge_ratio_mean, 1, 1e-14);
    CHECK_NEAR(q.edge_ratio_sd, 0, 1e-14);
    /* default (edge) estimator: every edge bends by acos(1/3) over length
     * sqrt 2, four edges per vertex, vertex area 2 / sqrt 3:
     * H = 4 acos(1/3) sqrt 2 / (4 * 2 / sqrt 3) = acos(1/3) sqrt(6) / 2 */
    CHECK(q.curvature_estimator == QUALITY_CURVATURE_EDGE);
    CHECK_NEAR(q.curvature_mean, acos(1.0 / 3) * sqrt(6.0) / 2, 1e-12);
    CHECK_NEAR(q.curvature_sd, 0, 1e-12);
    CHECK_NEAR(q.topo.volume, 4.0 / 3, 1e-14);
    CHECK(q.curvature_vertices == 6);
    /* both paraboloid fits through the vertex and its ring: z = -1 at
     * rho = 1, |H| = 2 (the ring is symmetric, so no tilt) */
    quality_params qp = {.curvature = QUALITY_CURVATURE_SPEC};
    must(quality_compute(&m, NULL, 0, &qp, &q, &e), &e);
    CHECK_NEAR(q.curvature_mean, 2, 1e-12);
    CHECK_NEAR(q.curvature_sd, 0, 1e-12);
    qp.curvature = QUALITY_CURVATURE_PARABOLOID;
    must(quality_compute(&m, NULL, 0, &qp, &q, &e), &e);
    CHECK_NEAR(q.curvature_mean, 2, 1e-12);
    CHECK_NEAR(q.curvature_sd, 0, 1e-12);
    CHECK(q.curvature_vertices == 6);
    mesh_free(&m);

    /* icosahedron of circumradius R: edge a = 4R / sqrt(10 + 2 sqrt 5),
     * area sqrt(3)/4 a^2, volume 5/12 (3 + sqrt 5) a^3 */
    double R = 2.5;
    make_icosahedron(&m, R);
    must(quality_compute(&m, NULL, 0, NULL, &q, &e), &e);
    double a = 4 * R / sqrt(10 + 2 * sqrt(5.0));
    CHECK(q.vertices == 12 && q.faces == 20 && q.topo.genus == 0);
    CHECK_NEAR(q.area_mean, sqrt(3.0) / 4 * a * a, 1e-13);
    CHECK_NEAR(q.edge_ratio_mean, 1, 1e-13);
    CHECK_NEAR(q.topo.volume, 5.0 / 12 * (3 + sqrt(5.0)) * a * a * a, 1e-12);
    /* edge estimator: five edges of length a bending by acos(sqrt(5) / 3),
     * vertex area 5 sqrt(3) a^2 / 12: H = sqrt(3) acos(sqrt(5) / 3) / a */
    CHECK_NEAR(q.curvature_mean, sqrt(3.0) * acos(sqrt(5.0) / 3) / a, 1e-12);
    CHECK_NEAR(q.curvature_sd, 0, 1e-12);
    /* paraboloid fits: the ring at cos(theta) = 1/sqrt 5 gives
     * |H| = 2 / (R (1 + 1/sqrt 5)) */
    qp.curvature = QUALITY_CURVATURE_SPEC;
    must(quality_compute(&m, NULL, 0, &qp, &q, &e), &e);
    CHECK_NEAR(q.curvature_mean, 2 / (R * (1 + 1 / sqrt(5.0))), 1e-12);
    CHECK_NEAR(q.curvature_sd, 0, 1e-12);
    qp.curvature = QUALITY_CURVATURE_PARABOLOID;
    must(quality_compute(&m, NULL, 0, &qp, &q, &e), &e);
    CHECK_NEAR(q.curvature_mean, 2 / (R * (1 + 1 / sqrt(5.0))), 1e-12);
    mesh_free(&m);

    /* a right isosceles triangle pair (open square): edge ratio sqrt 2 */
    must(mesh_alloc(&m, 4, 2, &e), &e);
    const double v[12] = {0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0};
    const uint32_t f[6] = {0, 1, 2, 0, 2, 3};
    memcpy(m.v, v, sizeof v);
    memcpy(m.f, f, sizeof f);
    must(quality_compute(&m, NULL, 0, NULL, &q, &e), &e);
    CHECK_NEAR(q.edge_ratio_mean, sqrt(2.0), 1e-14);
    CHECK_NEAR(q.area_mean, 2, 1e-14);
    CHECK(!q.topo.closed && q.topo.boundary_edges == 4);
    CHECK(q.curvature_vertices == 0 && q.curvature_skipped == 4);     /* all on the boundary */
    json_t *j = quality_to_json(&q);
    CHECK(json_is_null(json_object_get(j, "genus")));
    CHECK(json_is_false(json_object_get(j, "closed")));
    CHECK(json_is_null(json_object_get(j, "accuracy_mean")));
    const char *keys[] = {"vertices", "faces", "closed", "manifold", "genus", "area_mean", "area_sd",
                          "edge_ratio_mean", "edge_ratio_sd", "curvature_mean", "curvature_sd", "accuracy_mean",
                          "accuracy_sd", "accuracy_signed_mean", "volume", "voxel_volume"};
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++)
        CHECK(json_object_get(j, keys[k]) != NULL);
    json_decref(j);
    mesh_free(&m);
}

/* Move every vertex of a sphere mesh (centre 0) along the sphere by up to
 * amp (a random tangential step, then back onto the radius): an irregular
 * triangulation of an exact sphere, whose eq. 3.4 normals tilt. */
static void tangential_jitter(mesh *m, double amp)
{
    for (size_t i = 0; i < m->nv; i++) {
        double *p = m->v + 3 * i, len = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        double d[3] = {amp * (2 * urand() - 1), amp * (2 * urand() - 1), amp * (2 * urand() - 1)};
        double dn = (d[0] * p[0] + d[1] * p[1] + d[2] * p[2]) / len;
        double q[3], lq = 0;
        for (int a = 0; a < 3; a++) {
            q[a] = p[a] + d[a] - dn * p[a] / len;
            lq += q[a] * q[a];
        }
        lq = sqrt(lq);
        for (int a = 0; a < 3; a++)
            p[a] = q[a] * len / lq;
    }
}

static void test_sphere_curvature(void)
{
    sd_error e;
    mesh m;
    quality_report q;
    quality_params qp[3] = {{QUALITY_CURVATURE_EDGE}, {QUALITY_CURVATURE_PARABOLOID}, {QUALITY_CURVATURE_SPEC}};
    /* exact icosphere: |H| -> 1/r with every estimator */
    make_icosphere(&m, 10, 4);
    for (int k = 0; k < 3; k++) {
        must(quality_compute(&m, NULL, 0, &qp[k], &q, &e), &e);
        printf("icosphere r = 10 (%zu vertices), %s: curvature mean %.5f sd %.5f (1/r = 0.1)\n", m.nv,
               quality_curvature_name(qp[k].curvature), q.curvature_mean, q.curvature_sd);
        CHECK(fabs(q.curvature_mean - 0.1) < 0.005);
    }
    /* the same sphere irregularly triangulated (vertices slid along it):
     * the SPEC fit turns the tilted eq. 3.4 normals into curvature, the
     * paraboloid with linear terms and the edge estimator do not */
    tangential_jitter(&m, 0.25);
    double jit[3];
    for (int k = 0; k < 3; k++) {
        must(quality_compute(&m, NULL, 0, &qp[k], &q, &e), &e);
        jit[k] = q.curvature_mean * 10;
    }
    printf("tangentially jittered icosphere: mean |H| r: edge %.4f, paraboloid %.4f, spec %.4f\n", jit[0], jit[1],
           jit[2]);
    CHECK(fabs(jit[0] - 1) < 0.02 && fabs(jit[1] - 1) < 0.02);
    CHECK(fabs(jit[2] - 1) > fabs(jit[1] - 1));
    mesh_free(&m);
    /* noisy sphere, then smoothed: within 5 % of 1/r of the smoothed sphere */
    make_icosphere(&m, 10, 4);
    radial_noise(&m, 0.15);
    must(quality_compute(&m, NULL, 0, NULL, &q, &e), &e);
    double noisy = q.curvature_mean;
    laplace_params p;
    laplace_defaults(&p, LAPLACE_TAUBIN);
    p.iterations = 10;
    must(laplace_smooth(&m, NULL, &p, &e), &e);
    must(quality_compute(&m, NULL, 0, NULL, &q, &e), &e);
    double r = mean_radius(&m);
    printf("noisy sphere: curvature mean %.4f; after 10 taubin iterations %.5f (1/r = %.5f)\n", noisy,
           q.curvature_mean, 1 / r);
    CHECK(noisy > 1.5 * q.curvature_mean);
    CHECK(fabs(q.curvature_mean * r - 1) < 0.05);
    mesh_free(&m);
}

static void test_correction_synthetic(void)
{
    sd_error e;
    /* a ball of radius 6 mm voxelised at 0.5 mm (voxel centre inside), and
     * an exact sphere mesh 0.4 mm too large: correction must pull it in */
    size_t dim[3] = {40, 40, 40};
    double A[16] = {0.5, 0, 0, -9.75, 0, 0.5, 0, -9.75, 0, 0, 0.5, -9.75, 0, 0, 0, 1};
    volume v;
    must(volume_create(&v, dim, VOLUME_LABEL, A, &e), &e);
    uint16_t *d = v.data;
    for (size_t k = 0; k < 40; k++)
        for (size_t j = 0; j < 40; j++)
            for (size_t i = 0; i < 40; i++) {
                double x = 0.5 * (double)i - 9.75, y = 0.5 * (double)j - 9.75, z = 0.5 * (double)k - 9.75;
                d[volume_index(&v, i, j, k)] = x * x + y * y + z * z <= 36 ? 2 : 0;
            }
    double *pts;
    size_t n;
    CHECK(correct_boundary_points(&v, 1, CORRECT_REF_FACES, "ball", &pts, &n, &e) == SD_EDATA);
    must(correct_boundary_points(&v, 2, CORRECT_REF_FACES, "ball", &pts, &n, &e), &e);
    /* every face point lies within half a voxel (along its axis) of the sphere */
    double worst = 0;
    for (size_t k = 0; k < n; k++) {
        double rr = sqrt(pts[3 * k] * pts[3 * k] + pts[3 * k + 1] * pts[3 * k + 1] + pts[3 * k + 2] * pts[3 * k + 2]);
        worst = fmax(worst, fabs(rr - 6));
    }
    CHECK(worst <= 0.25 + 1e-12);
    mesh m;
    make_icosphere(&m, 6.4, 4);
    correct_report rep;
    correct_params one = {.rings = 1};
    must(correct_mesh(&m, pts, n, &one, &rep, &e), &e);
    double r = mean_radius(&m);
    printf("synthetic correction: %zu points, E %.4f -> %.4f mm, signed %.4f -> %.4f, mean radius 6.4 -> %.4f\n", n,
           rep.before.mean_abs, rep.after.mean_abs, rep.before.signed_mean, rep.after.signed_mean, r);
    CHECK_NEAR(rep.before.signed_mean, 0.4, 0.03);
    CHECK(rep.after.mean_abs < 0.5 * rep.before.mean_abs);
    CHECK_NEAR(r, 6.0, 0.03);
    free(pts);
    /* centres: P is the set of boundary voxels, inside by about half a voxel */
    must(correct_boundary_points(&v, 2, CORRECT_REF_CENTRES, "ball", &pts, &n, &e), &e);
    mesh_free(&m);
    make_icosphere(&m, 6.4, 4);
    must(correct_mesh(&m, pts, n, &one, &rep, &e), &e);
    double rc = mean_radius(&m);
    printf("centres reference: mean radius %.4f (faces %.4f; half voxel 0.25)\n", rc, r);
    CHECK(r - rc > 0.12 && r - rc < 0.28);
    free(pts);
    /* two rings: a wider mean of D-bar, same offset removed */
    must(correct_boundary_points(&v, 2, CORRECT_REF_FACES, "ball", &pts, &n, &e), &e);
    mesh_free(&m);
    make_icosphere(&m, 6.4, 4);
    correct_params two = {.rings = 2};
    must(correct_mesh(&m, pts, n, &two, &rep, &e), &e);
    double r2 = mean_radius(&m), sd2 = 0;
    for (size_t i = 0; i < m.nv; i++) {
        const double *q = m.v + 3 * i;
        double d = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) - r2;
        sd2 += d * d;
    }
    sd2 = sqrt(sd2 / (double)m.nv);
    printf("rings 2: mean radius %.4f, radial SD %.4f, E after %.4f\n", r2, sd2, rep.after.mean_abs);
    CHECK_NEAR(r2, 6.0, 0.03);
    CHECK(rep.vertices_moved == m.nv);
    /* the default: a Gaussian of sigma = 1 voxel (0.5 mm) */
    correct_params gau;
    correct_defaults(&gau, &v);
    CHECK(gau.rings == CORRECT_RINGS_AUTO && fabs(gau.sigma - 0.5) < 1e-12);
    mesh_free(&m);
    make_icosphere(&m, 6.4, 4);
    must(correct_mesh(&m, pts, n, &gau, &rep, &e), &e);
    double rg = mean_radius(&m);
    printf("gaussian sigma 0.5 mm: mean radius %.4f, %.1f neighbours per vertex, E after %.4f\n", rg,
           rep.neighbours_mean, rep.after.mean_abs);
    CHECK_NEAR(rg, 6.0, 0.03);
    CHECK(rep.neighbours_mean > 20);
    /* a Gaussian narrower than every edge is the direct correction by
     * D-bar_i (thesis Fig. 3.10 b): vertices without points stay */
    correct_params tiny = {.rings = CORRECT_RINGS_AUTO, .sigma = 1e-3};
    mesh_free(&m);
    make_icosphere(&m, 6.4, 4);
    must(mesh_compute_normals(&m, &e), &e);
    double *D = malloc(n * sizeof *D), *dsum = calloc(m.nv, sizeof *dsum), *v0 = malloc(3 * m.nv * sizeof *v0);
    uint32_t *nearest = malloc(n * sizeof *nearest);
    size_t *dcnt = calloc(m.nv, sizeof *dcnt);
    correct_accuracy acc;
    must(correct_accuracy_eval(&m, pts, n, &acc, D, nearest, &e), &e);
    for (size_t k = 0; k < n; k++) {
        dsum[nearest[k]] += D[k];
        dcnt[nearest[k]]++;
    }
    double *vn0 = malloc(3 * m.nv * sizeof *vn0);
    memcpy(v0, m.v, 3 * m.nv * sizeof *v0);
    memcpy(vn0, m.vn, 3 * m.nv * sizeof *vn0);
    must(correct_mesh(&m, pts, n, &tiny, &rep, &e), &e);
    double worst_direct = 0;
    for (size_t i = 0; i < m.nv; i++)
        for (int a = 0; a < 3; a++) {
            double want = v0[3 * i + a] - (dcnt[i] ? dsum[i] / (double)dcnt[i] : 0) * vn0[3 * i + a];
            worst_direct = fmax(worst_direct, fabs(m.v[3 * i + a] - want));
        }
    CHECK(worst_direct < 1e-12 && rep.neighbours_mean == 1);
    free(D);
    free(dsum);
    free(v0);
    free(vn0);
    free(nearest);
    free(dcnt);
    correct_params bad = {.rings = 0, .sigma = 0};
    CHECK(correct_mesh(&m, pts, n, &bad, &rep, &e) == SD_EUSAGE);
    bad.rings = -1;
    CHECK(correct_mesh(&m, pts, n, &bad, &rep, &e) == SD_EUSAGE);
    free(pts);
    mesh_free(&m);
    volume_free(&v);
}

static void test_slice_intersect(void)
{
    sd_error e;
    size_t dim[3] = {20, 20, 20};
    double A[16] = {1, 0, 0, -10, 0, 1, 0, -10, 0, 0, 1, -10, 0, 0, 0, 1};
    volume v;
    must(volume_create(&v, dim, VOLUME_LABEL, A, &e), &e);
    mesh m;
    make_icosphere(&m, 5, 4);
    double *seg;
    size_t n;
    /* plane k = 10 is z = 0: the contour is the equator, radius ~5 about (10, 10) */
    must(slice_intersect(&v, &m, 2, 10, &seg, &n, &e), &e);
    CHECK(n > 50);
    double worst = 0, len = 0;
    for (size_t s = 0; s < n; s++) {
        for (int k = 0; k < 2; k++) {
            double du = seg[4 * s + 2 * k] - 10, dw = seg[4 * s + 2 * k + 1] - 10;
            worst = fmax(worst, fabs(sqrt(du * du + dw * dw) - 5));
        }
        len += hypot(seg[4 * s + 2] - seg[4 * s], seg[4 * s + 3] - seg[4 * s + 1]);
    }
    CHECK(worst < 0.05);
    CHECK_NEAR(len, 2 * M_PI * 5, 0.1);
    free(seg);
    /* a plane missing the sphere */
    must(slice_intersect(&v, &m, 0, 17, &seg, &n, &e), &e);
    CHECK(n == 0);
    free(seg);
    unsigned char rgb[3];
    CHECK(slice_parse_colour("red", rgb) == 0 && rgb[0] > 200);
    CHECK(slice_parse_colour("#0a0B0c", rgb) == 0 && rgb[0] == 10 && rgb[1] == 11 && rgb[2] == 12);
    CHECK(slice_parse_colour("mauve", rgb) != 0);
    mesh_free(&m);
    volume_free(&v);
}

int main(void)
{
    test_spatial_grid();
    test_dilation();
    test_laplace_hand();
    test_laplace_variants();
    test_laplace_speed();
    test_crop();
    test_quality_hand();
    test_sphere_curvature();
    test_correction_synthetic();
    test_slice_intersect();
    return check_done("test_surface_ops");
}
