/* The cartilage contact element (SPEC §6.1, issue 5 acceptance 1-3):
 *  1. analytic elastic foundation: a sphere (R = 10 mm) pressed delta =
 *     0.05-0.3 mm into a plane gives F = pi c R delta^2 within 2 % (linear
 *     law), with a refinement table; flat square patches give c A delta and
 *     -2h c A ln(1 - delta/2h) within 0.5 %;
 *  2. consistency: force on MC1 = - force on TZ (roles swapped), moment
 *     shift r x F, invariance under a rigid motion of both surfaces (1e-9),
 *     no force without overlap, the tangent continuation beyond 0.95 2h
 *     (counted), master/slave vs two-pass on congruent surfaces within 2 %;
 *  3. friction: eq. 2.39 continuous at v-bar and 0 at rest; a sliding
 *     patch feels mu F_n against its sliding velocity; damping d A du/dt;
 *  the rim fade (an option, sim/contact.h): the rim distances of a square
 *  exact, a patch sliding off the slave's edge against the weights' sum,
 *  continuous where the rule of SPEC §6.1 jumps, the same with the cache;
 *  and the hand-written tree against CGAL's AABB_tree face by face, the
 *  coherence cache giving bit-identical results along a random walk (two
 *  radii), and the cache's lower bounds of its candidates' distances
 *  against the exact distance and the claim they serve. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "check.h"
#include "contact.h"
#include "contact_bvh.h"
#include "contact_cgal.h"
#include "contact_law.h"
#include "contact_rim.h"
#include "mesh.h"
#include "tables.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ---------------------------------------------------------------- meshes */

static double square_rim(double x, double y, double half)
{
    return half - fmax(fabs(x), fabs(y));
}

/* Geodesic sphere: every face of an icosahedron split into n^2 triangles
 * (class I, frequency n; edge ~ 1.1 R / n), points shared exactly along the
 * icosahedron's edges, projected onto the sphere, wound outward. With
 * mean_radius, all vertices are then scaled so that the facets' mean
 * distance from the centre is R (a flat facet with its corners on a sphere
 * lies inside it: by ~l^2/(12R) on average, l^2/(6R) at its centroid, 5 %
 * of a 0.05 mm penetration at l = 0.38 mm); otherwise the vertices are on R. */
static void geosphere(mesh *m, double R, int n, int mean_radius)
{
    const double g = (1 + sqrt(5.0)) / 2;
    const double V[12][3] = {{-1, g, 0}, {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                             {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
    const int F[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                          {11, 10, 2}, {10, 7, 6}, {7, 1, 8},   {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                          {3, 8, 9},  {4, 9, 5},  {2, 4, 11},  {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
    int E[30][2], ne = 0;
    for (int f = 0; f < 20; f++)
        for (int e = 0; e < 3; e++) {
            int a = F[f][e], b = F[f][(e + 1) % 3], lo = a < b ? a : b, hi = a < b ? b : a, k;
            for (k = 0; k < ne && !(E[k][0] == lo && E[k][1] == hi); k++)
                ;
            if (k == ne) {
                E[ne][0] = lo;
                E[ne][1] = hi;
                ne++;
            }
        }
    size_t per_face = (size_t)(n - 1) * (size_t)(n - 2) / 2;
    size_t nv = 12 + 30 * (size_t)(n - 1) + 20 * per_face, nf = 20 * (size_t)n * (size_t)n;
    sd_error err;
    mesh_alloc(m, nv, nf, &err);
    memcpy(m->v, V, sizeof V);
    for (int k = 0; k < 30; k++)
        for (int i = 1; i < n; i++) {
            double *p = m->v + 3 * (12 + (size_t)k * (size_t)(n - 1) + (size_t)(i - 1));
            for (int q = 0; q < 3; q++)
                p[q] = V[E[k][0]][q] + (V[E[k][1]][q] - V[E[k][0]][q]) * i / n;
        }
    size_t fi = 0;
    for (int f = 0; f < 20; f++) {
        const int A = F[f][0], Bv = F[f][1], C = F[f][2];
        /* vertex index of the face point (i, j): A + (B - A) i/n + (C - A) j/n */
        size_t *map = malloc((size_t)(n + 1) * (size_t)(n + 1) * sizeof *map);
        size_t interior = 12 + 30 * (size_t)(n - 1) + (size_t)f * per_face;
        for (int i = 0; i <= n; i++)
            for (int j = 0; i + j <= n; j++) {
                size_t v = 0;
                int a = -1, b = -1, k = 0;
                if (i == 0 && j == 0)
                    v = (size_t)A;
                else if (i == n)
                    v = (size_t)Bv;
                else if (j == n)
                    v = (size_t)C;
                else if (j == 0)
                    a = A, b = Bv, k = i;
                else if (i == 0)
                    a = A, b = C, k = j;
                else if (i + j == n)
                    a = Bv, b = C, k = j;
                else {
                    v = interior++;
                    double *p = m->v + 3 * v;
                    for (int q = 0; q < 3; q++)
                        p[q] = V[A][q] + (V[Bv][q] - V[A][q]) * i / n + (V[C][q] - V[A][q]) * j / n;
                }
                if (a >= 0) {   /* on an icosahedron edge: the canonical point of that edge */
                    int lo = a < b ? a : b, hi = a < b ? b : a, e;
                    for (e = 0; !(E[e][0] == lo && E[e][1] == hi); e++)
                        ;
                    int kk = a < b ? k : n - k;
                    v = 12 + (size_t)e * (size_t)(n - 1) + (size_t)(kk - 1);
                }
                map[(size_t)i * (size_t)(n + 1) + (size_t)j] = v;
            }
#define MAP(I, J) ((uint32_t)map[(size_t)(I) * (size_t)(n + 1) + (size_t)(J)])
        for (int i = 0; i < n; i++)
            for (int j = 0; i + j < n; j++) {
                uint32_t t1[3] = {MAP(i, j), MAP(i + 1, j), MAP(i, j + 1)};
                memcpy(m->f + 3 * fi++, t1, sizeof t1);
                if (i + j < n - 1) {
                    uint32_t t2[3] = {MAP(i + 1, j), MAP(i + 1, j + 1), MAP(i, j + 1)};
                    memcpy(m->f + 3 * fi++, t2, sizeof t2);
                }
            }
#undef MAP
        free(map);
    }
    for (size_t i = 0; i < nv; i++) {
        double *p = m->v + 3 * i, r = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        for (int q = 0; q < 3; q++)
            p[q] *= R / r;
    }
    double wsum = 0, rsum = 0;
    for (size_t i = 0; i < nf; i++) {
        const double *a = m->v + 3 * m->f[3 * i], *b = m->v + 3 * m->f[3 * i + 1], *c = m->v + 3 * m->f[3 * i + 2];
        vec3 nn = vec3_cross(vec3_make(b[0] - a[0], b[1] - a[1], b[2] - a[2]), vec3_make(c[0] - a[0], c[1] - a[1], c[2] - a[2]));
        if (vec3_dot(nn, vec3_make(a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2])) < 0) {
            uint32_t tmp = m->f[3 * i + 1];
            m->f[3 * i + 1] = m->f[3 * i + 2];
            m->f[3 * i + 2] = tmp;
        }
        /* mean of |x| over the facet: edge-midpoint rule (exact for quadratics) */
        double area = 0.5 * vec3_norm(nn), r = 0;
        const double *pts[3] = {a, b, c};
        for (int e = 0; e < 3; e++) {
            const double *u = pts[e], *w = pts[(e + 1) % 3];
            r += vec3_norm(vec3_make(u[0] + w[0], u[1] + w[1], u[2] + w[2])) / 2 / 3;
        }
        wsum += area;
        rsum += area * r;
    }
    if (mean_radius)
        for (size_t i = 0; i < 3 * nv; i++)
            m->v[i] *= R / (rsum / wsum);
}

/* Mean edge length. */
static double mean_edge(const mesh *m)
{
    double s = 0;
    for (size_t i = 0; i < m->nf; i++)
        for (int e = 0; e < 3; e++) {
            const double *a = m->v + 3 * m->f[3 * i + e], *b = m->v + 3 * m->f[3 * i + (e + 1) % 3];
            s += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
        }
    return s / (3.0 * (double)m->nf);
}

/* A grid surface over (a, b) in [a0, a1] x [b0, b1] with nu x nv cells:
 * point(a, b) gives the vertex; up = +1 winds the faces so that their
 * normals point along +(d point/da x d point/db) (-1 the other way). */
typedef vec3 (*surf_fn)(double a, double b, const double *prm);
static void grid(mesh *m, surf_fn fn, const double *prm, double a0, double a1, double b0, double b1, int nu, int nv, int up)
{
    sd_error err;
    mesh_alloc(m, (size_t)(nu + 1) * (size_t)(nv + 1), 2 * (size_t)nu * (size_t)nv, &err);
    for (int j = 0; j <= nv; j++)
        for (int i = 0; i <= nu; i++) {
            vec3 p = fn(a0 + (a1 - a0) * i / nu, b0 + (b1 - b0) * j / nv, prm);
            size_t k = (size_t)j * (size_t)(nu + 1) + (size_t)i;
            m->v[3 * k] = p.x, m->v[3 * k + 1] = p.y, m->v[3 * k + 2] = p.z;
        }
    size_t f = 0;
    for (int j = 0; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            uint32_t v00 = (uint32_t)(j * (nu + 1) + i), v10 = v00 + 1, v01 = v00 + (uint32_t)(nu + 1), v11 = v01 + 1;
            uint32_t t[2][3] = {{v00, v10, v11}, {v00, v11, v01}};
            for (int q = 0; q < 2; q++) {
                m->f[3 * f] = t[q][0];
                m->f[3 * f + 1] = up > 0 ? t[q][1] : t[q][2];
                m->f[3 * f + 2] = up > 0 ? t[q][2] : t[q][1];
                f++;
            }
        }
}

static vec3 plane_z(double a, double b, const double *prm)
{
    return vec3_make(a, b, prm ? prm[0] : 0);
}

/* Cartilage-like saddles of SPEC §10: TZ y = sqrt(rho^2 - x^2) + z^2/(2 kappa) + t,
 * MC1 y = sqrt((rho + gap)^2 - x^2) + z^2/(2 0.9 kappa) - t (a = x, b = z). */
static vec3 saddle_tz(double x, double z, const double *prm)
{
    (void)prm;
    return vec3_make(x, sqrt(400 - x * x) + z * z / 28 + 1.2, z);
}
static vec3 saddle_mc1(double x, double z, const double *prm)
{
    (void)prm;
    return vec3_make(x, sqrt(22.2 * 22.2 - x * x) + z * z / (2 * 0.9 * 14) - 1.2, z);
}

/* Spherical cap of radius R about -z, polar angle <= th0, by (theta, phi). */
static vec3 cap(double th, double ph, const double *prm)
{
    return vec3_make(prm[0] * sin(th) * cos(ph), prm[0] * sin(th) * sin(ph), -prm[0] * cos(th));
}

static uint64_t rng = 0x2545F4914F6CDD1Dull;
static double urand(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (double)(rng >> 11) / 9007199254740992.0;
}
static mat3 random_rotation(void)
{
    vec3 axis = vec3_unit(vec3_make(urand() - 0.5, urand() - 0.5, urand() - 0.5));
    return mat3_axis_angle(axis, 2 * M_PI * urand());
}

static contact_surface *surf(const mesh *m, const char *name)
{
    sd_error err;
    contact_surface *s = NULL;
    if (contact_surface_new(m, name, &s, &err)) {
        fprintf(stderr, "%s\n", err.msg);
        exit(1);
    }
    return s;
}

static double rel(double a, double b)
{
    return fabs(a - b) / fabs(b);
}

static contact_params P;

/* ---------------------------------------------------------------- 1 */

/* Sphere (MC1, randomly turned) pressed delta into a plane (TZ, z = 0). */
static void sphere_plane(int freq, int mean_radius, int partial, double pitch, double delta, contact_result *r,
                         contact_result pass[2], double *edge)
{
    mesh sp = {0}, pl = {0};
    geosphere(&sp, 10.0, freq, mean_radius);
    int n = (int)ceil(8.0 / pitch);
    grid(&pl, plane_z, NULL, -4, 4, -4, 4, n, n, 1);
    if (edge)
        *edge = mean_edge(&sp);
    contact_surface *a = surf(&sp, "sphere"), *b = surf(&pl, "plane");
    contact_params p = P;
    p.nonlinear = 0;
    p.partial_elements = partial;
    contact_motion m = {xform_make(random_rotation(), vec3_make(0.11, -0.07, 10.0 - delta)), {0, 0, 0}, {0, 0, 0}};
    contact_eval(a, b, &p, &m, NULL, r, pass);
    contact_surface_free(a);
    contact_surface_free(b);
    mesh_free(&sp);
    mesh_free(&pl);
}

/* One refinement table: per cell the mean over four random placements of
 * the sphere (orientation and offset) of the relative error, two-pass
 * [MC1-master, TZ-master], and the largest single |error|. Returns the
 * largest |mean error| of the cells that the acceptance covers: edges
 * 0.33-0.51 mm at every delta with partial elements; with the centroid
 * alone, edges up to 0.41 mm at every delta and up to 0.51 mm from delta
 * = 0.1 mm (at 0.5 mm edges and delta = 0.05 mm the contact circle,
 * radius 1 mm, is two elements across: -3.4 %). */
static double sphere_table(int mean_radius, int partial, double *coarse, double *fine, double *single)
{
    const double deltas[4] = {0.05, 0.1, 0.2, 0.3};
    const int freqs[6] = {12, 18, 24, 30, 36, 60};
    printf("   %-5s %-7s %-6s", "freq", "edge", "pitch");
    for (int k = 0; k < 4; k++)
        printf("  delta %.2f: mean [MC1 TZ] max  ", deltas[k]);
    printf("\n");
    double worst = 0;
    *single = 0;
    for (int L = 0; L < 6; L++) {
        double edge = 1.1 * 10 / freqs[L], pitch = 0.9 * edge, row = 0;
        printf("   %-5d", freqs[L]);
        for (int k = 0; k < 4; k++) {
            double F = M_PI * P.c * 10.0 * deltas[k] * deltas[k], e = 0, e0 = 0, e1 = 0, big = 0;
            for (int rep = 0; rep < 4; rep++) {
                contact_result r, ps[2];
                sphere_plane(freqs[L], mean_radius, partial, pitch, deltas[k], &r, ps, &edge);
                double x = (r.force.z - F) / F;
                e += x / 4;
                e0 += (ps[0].force.z - F) / F / 4;
                e1 += (ps[1].force.z - F) / F / 4;
                big = fabs(x) > big ? fabs(x) : big;
                CHECK(fabs(r.force.x) < 0.02 * r.force.z && fabs(r.force.y) < 0.02 * r.force.z);
            }
            if (k == 0)
                printf(" %-7.3f %-6.3f", edge, pitch);
            printf("  %+6.2f%% [%+5.1f %+5.1f] %4.1f%%", 100 * e, 100 * e0, 100 * e1, 100 * big);
            row = fabs(e) > row ? fabs(e) : row;
            if ((edge <= 0.51 && (partial || edge <= 0.41 || deltas[k] >= 0.1)) && edge >= 0.3) {
                worst = fabs(e) > worst ? fabs(e) : worst;
                *single = big > *single ? big : *single;
            }
        }
        printf("\n");
        if (L == 0)
            *coarse = row;
        if (L == 5)
            *fine = row;
    }
    return worst;
}

static void test_sphere(void)
{
    printf("\n1. sphere R = 10 mm pressed delta into a plane (8 x 8 mm grid of the given pitch), linear law,\n"
           "   F vs pi c R delta^2 (c = %.6f N/mm^3); relative error %%: two-pass [MC1-master, TZ-master]\n", P.c);
    double coarse, fine, single;
    printf("   a. geodesic sphere scaled to mean facet radius R (the acceptance mesh), partial elements\n");
    double worst = sphere_table(1, 1, &coarse, &fine, &single);
    printf("   edges 0.33-0.5 mm at every delta: largest mean |error| %.2f%% (limit 2%%),\n"
           "   largest single placement %.2f%%;\n"
           "   largest mean |error| of the coarsest row %.2f%%, of the finest %.2f%%\n", 100 * worst, 100 * single,
           100 * coarse, 100 * fine);
    CHECK(worst < 0.02);
    CHECK(fine < coarse);   /* converges under refinement */
    printf("   a'. the same, the centroid alone deciding (partial_elements = 0, the default)\n");
    worst = sphere_table(1, 0, &coarse, &fine, &single);
    printf("   edges 0.33-0.41 mm at every delta and 0.5 mm from delta 0.1: largest mean |error| %.2f%% (limit 2%%)\n",
           100 * worst);
    CHECK(worst < 0.02);
    CHECK(fine < coarse);
    printf("   b. vertices on the sphere (facets inside it: the faceting bias, for comparison), partial elements\n");
    sphere_table(0, 1, &coarse, &fine, &single);
    CHECK(fine < coarse);
}

static void test_flat(void)
{
    printf("\n1b. flat square patches (10 x 10 mm, 29 x 29 against 23 x 23 cells), pressed delta\n");
    mesh a = {0}, b = {0};
    double z = 0;
    grid(&a, plane_z, &z, -5, 5, -5, 5, 29, 29, -1);   /* MC1 above, normal -z */
    grid(&b, plane_z, &z, -5, 5, -5, 5, 23, 23, 1);    /* TZ below, normal +z */
    contact_surface *sa = surf(&a, "mc1 patch"), *sb = surf(&b, "tz patch");
    const double A = 100, h = P.h;
    double worst = 0;
    printf("   %-8s %-12s %-12s %-9s %-12s %-12s %-9s %s\n", "delta", "linear N", "c A d", "err", "nonlinear N",
           "-2hcA ln(.)", "err", "tangent");
    const double ds[7] = {0.05, 0.2, 0.5, 1.0, 1.5, 1.8, 1.89};
    for (int k = 0; k < 7; k++) {
        contact_params p = P;
        contact_motion m = {xform_make(mat3_identity(), vec3_make(0, 0, -ds[k])), {0, 0, 0}, {0, 0, 0}};
        contact_result rl, rn;
        p.nonlinear = 0;
        contact_eval(sa, sb, &p, &m, NULL, &rl, NULL);
        p.nonlinear = 1;
        contact_eval(sa, sb, &p, &m, NULL, &rn, NULL);
        double Fl = P.c * A * ds[k], Fn = -2 * h * P.c * A * log(1 - ds[k] / (2 * h));
        double el = rel(rl.force.z, Fl), en = rel(rn.force.z, Fn);
        worst = el > worst ? el : worst;
        worst = en > worst ? en : worst;
        printf("   %-8.3f %-12.6f %-12.6f %-9.2e %-12.6f %-12.6f %-9.2e %zu\n", ds[k], rl.force.z, Fl, el, rn.force.z, Fn,
               en, rn.tangent);
        CHECK(rn.tangent == 0);
        CHECK_NEAR(rn.area, A, 1e-9);
        CHECK_NEAR(rn.mean_pen, ds[k], 1e-9);
    }
    printf("   largest relative error %.2e (limit 5e-3)\n", worst);
    CHECK(worst < 5e-3);
    /* beyond 0.95 2h: the tangent line, counted */
    printf("   beyond 0.95 * 2h = %.2f mm: tangent line\n", 0.95 * 2 * h);
    for (int k = 0; k < 3; k++) {
        double d = (double[]){1.95, 2.2, 3.0}[k];
        contact_motion m = {xform_make(mat3_identity(), vec3_make(0, 0, -d)), {0, 0, 0}, {0, 0, 0}};
        contact_result r;
        contact_eval(sa, sb, &P, &m, NULL, &r, NULL);
        double xt = 0.95, x = d / (2 * h);
        double want = 2 * h * P.c * A * (-log(1 - xt) + (x - xt) / (1 - xt));
        printf("   delta %.2f: F %.4f N (tangent %.4f N), %zu of %zu elements on the tangent\n", d, r.force.z, want,
               r.tangent, r.active);
        CHECK(rel(r.force.z, want) < 1e-9);
        CHECK(r.tangent == r.active && r.active == 2 * 29 * 29 + 2 * 23 * 23);
    }
    /* continuity at the switch, slope included */
    int tan;
    double u0 = 0.95 * 2 * h, e = 1e-7;
    double f0 = contact_spring_force(1, 1, h, 0.95, 1, u0 - e, &tan), f1 = contact_spring_force(1, 1, h, 0.95, 1, u0 + e, &tan);
    CHECK(fabs(f1 - f0) < 1e-5);
    CHECK(tan == 1);
    contact_surface_free(sa);
    contact_surface_free(sb);
    mesh_free(&a);
    mesh_free(&b);
}

/* Partial elements against an independent quadrature: a flat master
 * (MC1, z = 0, normal -z) under a tilted slave plane (TZ, z = g(x, y) =
 * g0 + gx x + gy y): u = g along the master's ray, so each element's
 * A_k u (area times mean penetration) must be the integral of max(0, g)
 * over its triangle and its contact point (C_k + lambda u n_e) the
 * g-weighted centroid of that part, both by a fine midpoint rule. */
static vec3 plane_tilt(double a, double b, const double *prm)
{
    return vec3_make(a, b, prm[0] + prm[1] * a + prm[2] * b);
}

static void test_partial(void)
{
    printf("\n1c. partial elements: flat master under a tilted plane, each element against a midpoint rule\n");
    mesh a = {0}, b = {0};
    double z = 0, g[3] = {0.1, 0.2, 0.1};
    grid(&a, plane_z, &z, -3, 3, -3, 3, 7, 7, -1);
    grid(&b, plane_tilt, g, -6, 6, -6, 6, 9, 9, 1);
    contact_surface *sa = surf(&a, "flat"), *sb = surf(&b, "tilted");
    contact_params p = P;
    p.nonlinear = 0;
    p.damping = 0;
    p.mode = CONTACT_MC1_MASTER;
    p.partial_elements = 1;
    contact_motion m = {xform_identity(), {0, 0, 0}, {0, 0, 0}};
    contact_element *el = calloc(a.nf, sizeof *el);
    contact_elements(sa, sb, &p, &m, 1, el);
    const int N = 300;
    double worst_I = 0, worst_P = 0, sumI = 0;
    size_t npart = 0, nfull = 0, nout = 0, bad = 0;
    for (size_t f = 0; f < a.nf; f++) {
        const double *V[3];
        for (int k = 0; k < 3; k++)
            V[k] = a.v + 3 * a.f[3 * f + k];
        double e1[2] = {V[1][0] - V[0][0], V[1][1] - V[0][1]}, e2[2] = {V[2][0] - V[0][0], V[2][1] - V[0][1]};
        double A = 0.5 * fabs(e1[0] * e2[1] - e1[1] * e2[0]), I = 0, Ix = 0, Iy = 0, w = A / ((double)N * N);
        /* N^2 subtriangles of equal area: their centroids */
        for (int i = 0; i < N; i++)
            for (int j = 0; i + j < N; j++)
                for (int up = 0; up < 2 && !(up && i + j == N - 1); up++) {
                    double s = up ? (i + 2.0 / 3) / N : (i + 1.0 / 3) / N, t = up ? (j + 2.0 / 3) / N : (j + 1.0 / 3) / N;
                    double x = V[0][0] + s * e1[0] + t * e2[0], y = V[0][1] + s * e1[1] + t * e2[1];
                    double u = g[0] + g[1] * x + g[2] * y;
                    if (u > 0) {
                        I += w * u;
                        Ix += w * u * x;
                        Iy += w * u * y;
                    }
                }
        double got = el[f].active ? el[f].area * el[f].u : 0;
        double eI = fabs(got - I) / (A * 0.1);
        worst_I = eI > worst_I ? eI : worst_I;
        sumI += I;
        if (el[f].partial)
            npart++;
        else if (el[f].active)
            nfull++;
        else
            nout++;
        if (eI > 1e-3) {
            bad++;
            if (bad < 5)
                fprintf(stderr, "   face %zu: active %d partial %d A_k %.6f u %.6f: %.8f vs %.8f; V %g %g, %g %g, %g %g\n", f, el[f].active,
                        el[f].partial, el[f].area, el[f].u, got, I, V[0][0], V[0][1], V[1][0], V[1][1], V[2][0], V[2][1]);
        }
        if (el[f].partial && I > 1e-3 * A * 0.1) {
            /* in the plane z = 0, the contact point less lambda u n_e: the pressure centroid */
            double px = el[f].point[0], py = el[f].point[1];
            double eP = hypot(px - Ix / I, py - Iy / I);
            worst_P = eP > worst_P ? eP : worst_P;
            if (eP > 2e-3)
                fprintf(stderr, "   face %zu: partial %d point %.6f %.6f, centroid %.6f %.6f\n", f, el[f].partial, px, py,
                        Ix / I, Iy / I);
        }
        if (el[f].active && !el[f].partial)
            CHECK(el[f].area == A || fabs(el[f].area - A) < 1e-12);
    }
    contact_result r;
    contact_eval(sa, sb, &p, &m, NULL, &r, NULL);
    double eF = rel(r.force.z, P.c * sumI);
    printf("   %zu elements: %zu fully in contact, %zu partly, %zu out; |A_k u - integral| <= %.1e of A 0.1 mm,\n"
           "   pressure centroid within %.1e mm; total force %.6f N vs c * integral %.6f N (%.1e)\n",
           a.nf, nfull, npart, nout, worst_I, worst_P, r.force.z, P.c * sumI, eF);
    CHECK(npart > 5 && nfull > 20 && nout > 5);
    CHECK(bad == 0 && worst_P < 1e-4 && eF < 1e-6);
    /* the centroid alone: the same fully-in-contact elements, bit for bit */
    contact_element *e0 = calloc(a.nf, sizeof *e0);
    p.partial_elements = 0;
    contact_elements(sa, sb, &p, &m, 1, e0);
    size_t same = 0, full = 0;
    for (size_t f = 0; f < a.nf; f++)
        if (el[f].active && !el[f].partial) {
            full++;
            same += e0[f].active && e0[f].u == el[f].u && e0[f].fn == el[f].fn &&
                    memcmp(e0[f].point, el[f].point, sizeof e0[f].point) == 0;
        }
    printf("   elements fully in contact unchanged by the option: %zu of %zu\n", same, full);
    CHECK(same == full);
    free(el);
    free(e0);
    contact_surface_free(sa);
    contact_surface_free(sb);
    mesh_free(&a);
    mesh_free(&b);
}

static void test_law(void)
{
    printf("\n1d. -ln(1 - x) by its series against log1p\n");
    double worst = 0;
    for (int i = 1; i <= 10000; i++) {
        double x = 0.25 * i / 10000.0, want = -log1p(-x), got = contact_neg_log1m(x);
        double e = fabs(got - want) / want;
        worst = e > worst ? e : worst;
    }
    printf("   x in (0, 0.25]: largest relative difference %.2e (limit 2e-15)\n", worst);
    CHECK(worst < 2e-15);
    /* beyond 1/4: from the bits of 1 - x (contact_neg_log1m_big) */
    worst = 0;
    for (int i = 1; i <= 100000; i++) {
        double x = 0.25 + 0.7499 * i / 100000.0, want = -log1p(-x), got = contact_neg_log1m(x);
        double e = fabs(got - want) / want;
        worst = e > worst ? e : worst;
    }
    printf("   x in (0.25, 0.9999]: largest relative difference %.2e (limit 1e-15)\n", worst);
    CHECK(worst < 1e-15);
}

/* ---------------------------------------------------------------- 2 */

static void saddles(mesh *tz, mesh *mc1, double pitch)
{
    int nx = (int)ceil(16 / pitch), nz = (int)ceil(18 / pitch);
    grid(tz, saddle_tz, NULL, -8, 8, -9, 9, nx, nz, 1);
    grid(mc1, saddle_mc1, NULL, -7.5, 7.5, -8.5, 8.5, nx + 3, nz + 2, 1);
    /* orientation: TZ out of the bone = +y, MC1 = -y */
    mesh_compute_normals(tz, NULL);
    mesh_compute_normals(mc1, NULL);
    if (tz->fn[1] < 0)
        for (size_t i = 0; i < tz->nf; i++) {
            uint32_t x = tz->f[3 * i + 1];
            tz->f[3 * i + 1] = tz->f[3 * i + 2];
            tz->f[3 * i + 2] = x;
        }
    if (mc1->fn[1] > 0)
        for (size_t i = 0; i < mc1->nf; i++) {
            uint32_t x = mc1->f[3 * i + 1];
            mc1->f[3 * i + 1] = mc1->f[3 * i + 2];
            mc1->f[3 * i + 2] = x;
        }
}

/* MC1 body frame = its own vertex coordinates moved by B: pose = A B^-1 keeps the overlap of the identity pose. */
static void test_consistency(void)
{
    printf("\n2. consistency on saddle patches (SPEC §10 shapes, 0.2 mm overlap at the apex)\n");
    mesh tz = {0}, mc = {0};
    saddles(&tz, &mc, 0.4);
    sd_error err;
    /* put MC1 in a body frame of its own: x_body = B^-1 x */
    xform B = xform_make(mat3_axis_angle(vec3_make(0.3, -1, 0.2), 0.4), vec3_make(1.0, 28.0, -2.0));
    xform Bi = xform_inverse(B);
    double bi[16];
    xform_to_array(Bi, bi);
    mesh_transform(&mc, bi, &err);
    contact_surface *s_tz = surf(&tz, "tz"), *s_mc = surf(&mc, "mc1");
    xform pose = xform_mul(xform_make(mat3_axis_angle(vec3_make(0, 0, 1), 0.01), vec3_make(0.05, 0, 0.02)), B);
    contact_motion m = {pose, {0, 0, 0}, {0, 0, 0}};
    contact_result r, ps[2];
    contact_eval(s_mc, s_tz, &P, &m, NULL, &r, ps);
    printf("   two-pass: %zu active, area %.3f mm^2, max u %.4f mm, mean u %.4f mm, F (%.4f %.4f %.4f) N, |F| %.4f N\n",
           r.active, r.area, r.max_pen, r.mean_pen, r.force.x, r.force.y, r.force.z, vec3_norm(r.force));
    CHECK(r.active > 100 && r.force.y > 0);

    /* a. roles swapped: TZ as the moving body, MC1 fixed */
    contact_motion mi = {xform_inverse(pose), {0, 0, 0}, {0, 0, 0}};
    contact_result rs;
    contact_eval(s_tz, s_mc, &P, &mi, NULL, &rs, NULL);
    vec3 t = xform_trans(pose);
    vec3 F_tz = rs.force_mc1, M_tz = rs.moment_mc1;                  /* on TZ, TZ frame, about the TZ origin */
    vec3 M_mc1_at_tz = vec3_add(r.moment, vec3_cross(t, r.force));  /* moment of the MC1 force about the TZ origin */
    double eF = vec3_norm(vec3_add(F_tz, r.force)) / vec3_norm(r.force);
    double eM = vec3_norm(vec3_add(M_tz, M_mc1_at_tz)) / vec3_norm(M_mc1_at_tz);
    printf("   a. force on TZ + force on MC1: %.2e relative; moments about the TZ origin: %.2e\n", eF, eM);
    CHECK(eF < 1e-9 && eM < 1e-9);
    CHECK(rs.active == r.active && fabs(rs.area - r.area) < 1e-9 * r.area);

    /* b. moving the moment reference: MC1 body frame shifted by d */
    vec3 d = vec3_make(3.0, -5.0, 2.0);
    mesh mc2 = {0};
    mesh_copy(&mc, &mc2, &err);
    double sh[16];
    xform_to_array(xform_make(mat3_identity(), vec3_scale(d, -1)), sh);
    mesh_transform(&mc2, sh, &err);
    contact_surface *s_mc2 = surf(&mc2, "mc1 shifted");
    contact_motion m2 = {xform_mul(pose, xform_make(mat3_identity(), d)), {0, 0, 0}, {0, 0, 0}};
    contact_result r2;
    contact_eval(s_mc2, s_tz, &P, &m2, NULL, &r2, NULL);
    vec3 shift = vec3_sub(xform_trans(m2.pose), t);                 /* new origin - old, TZ frame */
    vec3 want = vec3_sub(r.moment, vec3_cross(shift, r.force));
    double eS = vec3_norm(vec3_sub(r2.moment, want)) / vec3_norm(r.moment);
    printf("   b. reference moved by %.3f mm: moment - (M - r x F) = %.2e relative, force change %.2e\n", vec3_norm(shift), eS,
           vec3_norm(vec3_sub(r2.force, r.force)) / vec3_norm(r.force));
    CHECK(eS < 1e-9);
    CHECK(vec3_norm(vec3_sub(r2.force, r.force)) < 1e-9 * vec3_norm(r.force));

    /* c. a rigid motion of both surfaces */
    mesh tz3 = {0}, mc3 = {0};
    mesh_copy(&tz, &tz3, &err);
    mesh_copy(&mc, &mc3, &err);
    xform Q = xform_make(random_rotation(), vec3_make(12.0, -40.0, 7.0)), Pm = xform_make(random_rotation(), vec3_make(-3, 5, 9));
    double q[16], pm[16];
    xform_to_array(Q, q);
    xform_to_array(Pm, pm);
    mesh_transform(&tz3, q, &err);
    mesh_transform(&mc3, pm, &err);
    contact_surface *s_tz3 = surf(&tz3, "tz moved"), *s_mc3 = surf(&mc3, "mc1 moved");
    contact_motion m3 = {xform_mul(Q, xform_mul(pose, xform_inverse(Pm))), {0, 0, 0}, {0, 0, 0}};
    contact_result r3;
    contact_eval(s_mc3, s_tz3, &P, &m3, NULL, &r3, NULL);
    double eN = rel(vec3_norm(r3.force), vec3_norm(r.force)), eA = rel(r3.area, r.area);
    printf("   c. both surfaces moved rigidly: |F| %.2e, area %.2e relative (active %zu vs %zu)\n", eN, eA, r3.active, r.active);
    CHECK(eN < 1e-9 && eA < 1e-9 && r3.active == r.active);

    /* d. no force without overlap */
    contact_motion m4 = {xform_mul(xform_make(mat3_identity(), vec3_make(0, 0.35, 0)), pose), {0, 0, 0}, {0, 0, 0}};
    contact_result r4;
    contact_eval(s_mc, s_tz, &P, &m4, NULL, &r4, NULL);
    printf("   d. MC1 lifted 0.35 mm (apex overlap 0.2 mm): %zu active, |F| %.3g N\n", r4.active, vec3_norm(r4.force));
    CHECK(r4.active == 0 && vec3_norm(r4.force) == 0 && r4.area == 0);

    contact_surface_free(s_tz);
    contact_surface_free(s_mc);
    contact_surface_free(s_mc2);
    contact_surface_free(s_tz3);
    contact_surface_free(s_mc3);
    mesh_free(&tz);
    mesh_free(&mc);
    mesh_free(&mc2);
    mesh_free(&tz3);
    mesh_free(&mc3);
}

/* Ball (MC1, sphere R 10.1) in a congruent socket (TZ, spherical cap R 10, 55 deg). */
static void test_congruent(void)
{
    printf("\n2e. master/slave vs two-pass on congruent surfaces: ball R 10.1 mm in a socket R 10 mm (cap 55 deg)\n");
    mesh ball = {0}, sock = {0};
    geosphere(&ball, 10.1, 36, 1);
    double prm[1] = {10.0}, th0 = 55 * M_PI / 180;
    grid(&sock, cap, prm, 0, th0, 0, 2 * M_PI, 40, 160, 1);
    /* the cap's pole row is degenerate (zero-area faces, dropped); socket normals toward the centre */
    mesh_compute_normals(&sock, NULL);
    size_t k = sock.nf / 2;
    const double *v0 = sock.v + 3 * sock.f[3 * k];
    if (sock.fn[3 * k] * v0[0] + sock.fn[3 * k + 1] * v0[1] + sock.fn[3 * k + 2] * v0[2] > 0)
        for (size_t i = 0; i < sock.nf; i++) {
            uint32_t x = sock.f[3 * i + 1];
            sock.f[3 * i + 1] = sock.f[3 * i + 2];
            sock.f[3 * i + 2] = x;
        }
    contact_surface *sb = surf(&ball, "ball"), *ss = surf(&sock, "socket");
    contact_params p = P;
    p.nonlinear = 0;
    contact_motion m = {xform_make(random_rotation(), vec3_make(0, 0, 0)), {0, 0, 0}, {0, 0, 0}};
    contact_result r, ps[2];
    contact_eval(sb, ss, &p, &m, NULL, &r, ps);
    /* continuum: F = c delta pi R^2 sin^2(th0) along -z... on the ball: +z pushes it out of the socket */
    double Fa = p.c * 0.1 * M_PI * 100 * sin(th0) * sin(th0);
    printf("   two-pass F_z %.4f N, MC1-master %.4f N, TZ-master %.4f N, continuum %.4f N\n", r.force.z, ps[0].force.z,
           ps[1].force.z, Fa);
    double e0 = rel(ps[0].force.z, r.force.z), e1 = rel(ps[1].force.z, r.force.z);
    printf("   master/slave vs two-pass: %.2f%% and %.2f%% (limit 2%%); areas %.2f / %.2f / %.2f mm^2\n", 100 * e0, 100 * e1,
           ps[0].area, ps[1].area, r.area);
    CHECK(e0 < 0.02 && e1 < 0.02);
    CHECK(rel(r.force.z, Fa) < 0.02);
    contact_surface_free(sb);
    contact_surface_free(ss);
    mesh_free(&ball);
    mesh_free(&sock);
}

/* ---------------------------------------------------------------- 3 */

static void test_friction(void)
{
    printf("\n3. friction (eq. 2.39) and damping\n");
    const double mu = 0.03, vb = P.vbar;
    double below = contact_friction_force(mu, 1, vb * (1 - 1e-9), vb), at = contact_friction_force(mu, 1, vb, vb);
    double slope_in = (contact_friction_force(mu, 1, vb, vb) - contact_friction_force(mu, 1, vb * (1 - 1e-6), vb)) / (1e-6 * vb);
    printf("   F_t/(mu F_n): at 0 %.3g, just below v-bar %.12f, at v-bar %.12f, slope below v-bar %.2e\n",
           contact_friction_force(mu, 1, 0, vb), below / mu, at / mu, slope_in);
    CHECK(contact_friction_force(mu, 1, 0, vb) == 0);
    CHECK(fabs(below - at) < 1e-10);
    CHECK(fabs(slope_in) < 1e-4);
    CHECK_NEAR(contact_friction_force(mu, 2, 0.5 * vb, vb), mu * 2 * 0.5 * 1.5, 1e-15);

    mesh a = {0}, b = {0};
    double z = 0;
    grid(&a, plane_z, &z, -4, 4, -4, 4, 20, 20, -1);
    grid(&b, plane_z, &z, -8, 8, -8, 8, 40, 40, 1);
    contact_surface *sa = surf(&a, "sliding patch"), *sb = surf(&b, "plane");
    contact_params p = P;
    p.mu = mu;
    p.nonlinear = 0;
    p.mode = CONTACT_MC1_MASTER;    /* the patch's own elements: exactly its area */
    const double vs[3][3] = {{3, -4, 0}, {0.3, 0.4, 0}, {-20, 7, 0}};
    for (int k = 0; k < 3; k++) {
        vec3 v = vec3_make(vs[k][0], vs[k][1], vs[k][2]);
        contact_motion m = {xform_make(mat3_axis_angle(vec3_make(0, 0, 1), 0.3), vec3_make(0.1, 0.2, -0.2)), v, {0, 0, 0}};
        contact_result r;
        p.damping = 0;
        contact_eval(sa, sb, &p, &m, NULL, &r, NULL);
        double sp = vec3_norm(v), g = sp >= vb ? 1 : (sp / vb) * (2 - sp / vb);
        vec3 ft = vec3_make(r.force.x, r.force.y, 0);
        vec3 want = vec3_scale(v, -mu * r.normal_force * g / sp);
        double e = vec3_norm(vec3_sub(ft, want)) / vec3_norm(want);
        printf("   sliding at (%g, %g) mm/s: F_t = (%.6f, %.6f) N, mu F_n g = %.6f N, error %.2e\n", v.x, v.y, ft.x, ft.y,
               mu * r.normal_force * g, e);
        CHECK(e < 1e-9);
        CHECK(rel(r.force.z, P.c * 64 * 0.2) < 1e-9);
    }
    /* damping: pressing at 2 mm/s adds d A du/dt; pulling out at 1e4 mm/s leaves no force */
    contact_motion m = {xform_make(mat3_identity(), vec3_make(0, 0, -0.2)), {0, 0, -2}, {0, 0, 0}};
    contact_result r;
    p.mu = 0;
    p.damping = P.damping;
    contact_eval(sa, sb, &p, &m, NULL, &r, NULL);
    double want = P.c * 64 * 0.2 + P.damping * 64 * 2;
    printf("   pressing at 2 mm/s: F_n %.6f N = c A u + d A du/dt %.6f N (d = %g N s/mm^3)\n", r.force.z, want, P.damping);
    CHECK(rel(r.force.z, want) < 1e-9);
    m.v = vec3_make(0, 0, 1e4);
    contact_eval(sa, sb, &p, &m, NULL, &r, NULL);
    CHECK(r.force.z == 0 && r.active > 0);
    /* spinning about the patch normal: friction gives a moment against the spin, no net force */
    p.damping = 0;
    p.mu = mu;
    m.v = vec3_make(0, 0, 0);
    m.w = vec3_make(0, 0, 5);
    contact_eval(sa, sb, &p, &m, NULL, &r, NULL);
    printf("   spinning at 5 rad/s: moment z %.5f N mm, |F_t| %.2e N\n", r.moment.z, hypot(r.force.x, r.force.y));
    CHECK(r.moment.z < 0 && hypot(r.force.x, r.force.y) < 1e-9);
    contact_surface_free(sa);
    contact_surface_free(sb);
    mesh_free(&a);
    mesh_free(&b);
}

/* ---------------------------------------------------------------- tree vs CGAL, cache */

static size_t compare_cgal(const mesh *mm, const mesh *sm, const contact_surface *s_mc1, const contact_surface *s_tz,
                           const contact_motion *m, int mc1_master, size_t *rays, size_t *hits, size_t *edge_ties)
{
    sd_error err;
    contact_cgal *cg;
    CHECK(contact_cgal_new(sm, "slave", &cg, &err) == SD_OK);
    contact_element *el = calloc(mm->nf, sizeof *el);
    contact_elements(s_mc1, s_tz, &P, m, mc1_master, el);
    size_t bad = 0;
    for (size_t i = 0; i < mm->nf; i++) {
        if (el[i].dir[0] == 0 && el[i].dir[1] == 0 && el[i].dir[2] == 0)
            continue;   /* degenerate master face */
        double t = 0;
        long f = contact_cgal_ray(cg, el[i].origin, el[i].dir, P.search_distance, &t);
        (*rays)++;
        if (f >= 0)
            (*hits)++;
        if ((f < 0) != (el[i].slave_face < 0) || (f >= 0 && fabs(t - el[i].t) > 1e-9)) {
            bad++;
            if (bad < 5)
                fprintf(stderr, "   face %zu: tree %ld t %.17g, CGAL %ld t %.17g\n", i, el[i].slave_face, el[i].t, f, t);
        } else if (f >= 0 && f != el[i].slave_face) {
            (*edge_ties)++;     /* same t on another face: the ray passes through a shared edge or vertex */
        }
    }
    free(el);
    contact_cgal_free(cg);
    return bad;
}

static void test_cgal(void)
{
    printf("\n4. hand-written tree vs CGAL AABB_tree, face by face (nearest hit within the search distance;\n"
           "   partial elements on: the rays also look behind, the hits ahead must not change)\n");
    P.partial_elements = 1;
    mesh tz = {0}, mc = {0};
    saddles(&tz, &mc, 0.35);
    contact_surface *s_tz = surf(&tz, "tz"), *s_mc = surf(&mc, "mc1");
    size_t rays = 0, hits = 0, ties = 0, bad = 0;
    for (int k = 0; k < 6; k++) {
        xform pose = xform_make(mat3_axis_angle(vec3_make(urand() - 0.5, urand() - 0.5, urand() - 0.5), 0.1 * urand()),
                                vec3_make(0.4 * (urand() - 0.5), -0.6 * urand(), 0.4 * (urand() - 0.5)));
        contact_motion m = {pose, {0, 0, 0}, {0, 0, 0}};
        bad += compare_cgal(&mc, &tz, s_mc, s_tz, &m, 1, &rays, &hits, &ties);
        bad += compare_cgal(&tz, &mc, s_mc, s_tz, &m, 0, &rays, &hits, &ties);
    }
    mesh sp = {0}, pl = {0};
    geosphere(&sp, 10.0, 30, 1);
    grid(&pl, plane_z, NULL, -4, 4, -4, 4, 24, 24, 1);
    contact_surface *s_sp = surf(&sp, "sphere"), *s_pl = surf(&pl, "plane");
    contact_motion m = {xform_make(random_rotation(), vec3_make(0.1, 0.05, 9.7)), {0, 0, 0}, {0, 0, 0}};
    bad += compare_cgal(&sp, &pl, s_sp, s_pl, &m, 1, &rays, &hits, &ties);
    bad += compare_cgal(&pl, &sp, s_sp, s_pl, &m, 0, &rays, &hits, &ties);
    printf("   %zu rays, %zu hits, %zu disagreements (hit/miss or t beyond 1e-9 mm), %zu ties on shared edges\n", rays, hits,
           bad, ties);
    CHECK(bad == 0 && hits > 1000);

    /* the coherence cache: bit-identical results along a random walk */
    contact_cache *cache, *cache2, *cache3;    /* the second with a larger radius, the third on two threads */
    sd_error err;
    CHECK(contact_cache_new(s_mc, s_tz, 0.05, &cache, &err) == SD_OK);
    CHECK(contact_cache_new(s_mc, s_tz, 0.2, &cache2, &err) == SD_OK);
    CHECK(contact_cache_new(s_mc, s_tz, 0.1, &cache3, &err) == SD_OK);
    CHECK(contact_cache_set_threads(cache3, 2, &err) == SD_OK);
    CHECK(contact_cache_set_threads(cache3, 3, &err) == SD_EUSAGE);
    contact_motion w = {xform_identity(), {0.5, -1, 2}, {0.1, 0.3, -0.2}};
    size_t same = 0, same2 = 0, same3 = 0, same_l = 0, steps = 400;
    contact_params p = P, pl2;
    p.mu = 0.01;
    /* the lanes: the default is the widest this processor has; 2 is the baseline */
#if defined(__x86_64__) && defined(__GNUC__)
    const int wide = __builtin_cpu_supports("avx2");
#else
    const int wide = 0;
#endif
    P.partial_elements = 0;
    for (size_t i = 0; i < steps; i++) {
        p.partial_elements = i < steps / 2;     /* both kinds of certificate (one reset between) */
        double a = 0.01 * M_PI / 180 * (i % 7 == 0 ? 20 : 1);   /* now and then a jump */
        w.pose = xform_mul(xform_make(mat3_axis_angle(vec3_make(urand() - 0.5, urand() - 0.5, urand() - 0.5), a),
                                      vec3_make(0.004 * (urand() - 0.5), 0.004 * (urand() - 0.5), 0.004 * (urand() - 0.5))),
                           w.pose);
        contact_result r0, r1, p0[2], p1[2];
        contact_eval(s_mc, s_tz, &p, &w, NULL, &r0, p0);
        contact_eval(s_mc, s_tz, &p, &w, cache, &r1, p1);
        same += memcmp(&r0, &r1, sizeof r0) == 0 && memcmp(p0, p1, sizeof p0) == 0;
        contact_eval(s_mc, s_tz, &p, &w, cache2, &r1, p1);
        same2 += memcmp(&r0, &r1, sizeof r0) == 0 && memcmp(p0, p1, sizeof p0) == 0;
        contact_eval(s_mc, s_tz, &p, &w, cache3, &r1, p1);
        same3 += memcmp(&r0, &r1, sizeof r0) == 0 && memcmp(p0, p1, sizeof p0) == 0;
        pl2 = p;
        pl2.lanes = 2;
        pl2.mu = i % 2 ? p.mu : 0;     /* the lanes' force loop runs without friction */
        contact_eval(s_mc, s_tz, &pl2, &w, cache2, &r1, p1);
        pl2.lanes = 0;
        contact_eval(s_mc, s_tz, &pl2, &w, NULL, &r0, p0);
        same_l += memcmp(&r0, &r1, sizeof r0) == 0 && memcmp(p0, p1, sizeof p0) == 0;
    }
    size_t warm, cold;
    contact_cache_stats(cache, &warm, &cold);
    printf("   cache along a %zu-step walk: %zu of %zu results bit-identical, %.1f%% of elements answered by the cache\n",
           steps, same, steps, 100.0 * (double)warm / (double)(warm + cold));
    CHECK(same == steps);
    CHECK(warm > cold);
    contact_cache_stats(cache2, &warm, &cold);
    printf("   with a radius of 0.2 mm: %zu of %zu bit-identical, %.1f%% by the cache\n", same2, steps,
           100.0 * (double)warm / (double)(warm + cold));
    CHECK(same2 == steps && warm > cold);
    contact_cache_stats(cache3, &warm, &cold);
    printf("   on two threads (radius 0.1 mm): %zu of %zu bit-identical, %.1f%% by the cache\n", same3, steps,
           100.0 * (double)warm / (double)(warm + cold));
    CHECK(same3 == steps && warm > cold);
    printf("   2 lanes (cached) against the default%s (uncached): %zu of %zu bit-identical\n",
           wide ? ", 4 lanes with AVX2 here" : " (2 lanes: this processor has no AVX2)", same_l, steps);
    CHECK(same_l == steps);
    pl2 = P;
    pl2.lanes = 3;
    CHECK(contact_params_check(&pl2, &err) == SD_EUSAGE && strstr(err.msg, "lanes"));
    /* again and again at one pose (the elements in contact each with one
     * listed triangle: the pass takes them in lanes) */
    p.partial_elements = 0;
    contact_cache *cache4;
    CHECK(contact_cache_new(s_mc, s_tz, 0.05, &cache4, &err) == SD_OK);
    size_t same4 = 0, active4 = 0;
    for (int k = 0; k < 6; k++) {
        contact_result r0, r1, p0[2], p1[2];
        p.mu = k < 2 ? 0.01 : 0;    /* the force loop with and without friction */
        p.lanes = k < 4 ? 0 : 2;    /* and the baseline's lanes */
        contact_eval(s_mc, s_tz, &p, &w, NULL, &r0, p0);
        contact_eval(s_mc, s_tz, &p, &w, cache4, &r1, p1);
        same4 += memcmp(&r0, &r1, sizeof r0) == 0 && memcmp(p0, p1, sizeof p0) == 0;
        active4 = r0.active;
    }
    contact_cache_stats(cache4, &warm, &cold);
    printf("   at one pose, 6 times: %zu of 6 bit-identical (%zu active elements; %zu cached, %zu searched)\n", same4,
           active4, warm, cold);
    CHECK(same4 == 6 && active4 > 100 && warm > 2 * cold);
    contact_cache_free(cache4);
    contact_cache_free(cache3);
    contact_cache_free(cache);
    contact_cache_free(cache2);
    contact_surface_free(s_tz);
    contact_surface_free(s_mc);
    contact_surface_free(s_sp);
    contact_surface_free(s_pl);
    mesh_free(&tz);
    mesh_free(&mc);
    mesh_free(&sp);
    mesh_free(&pl);
}

/* The cache's lower bounds (contact_bvh_near_lb) against the exact
 * distance and the claim they serve: a segment rising from height z0 above
 * a plane is exactly z0 from the triangle under its start, so that bound
 * lies in [z0 less the margins, z0], and the segment moved down by a little
 * more meets the plane; a segment of any direction whose points each move
 * by less than lb[k] never meets triangle k. */
static void test_near_lb(void)
{
    printf("\n5. the cache's lower bounds of the candidates' distances (contact_bvh_near_lb)\n");
    mesh pl = {0};
    grid(&pl, plane_z, NULL, -2, 2, -2, 2, 12, 12, 1);
    contact_bvh b;
    sd_error err;
    CHECK(contact_bvh_build(&pl, "plane", &b, &err) == SD_OK);
    const double r = 0.1;
    size_t under = 0, tight = 0, crossed = 0, listed = 0, moves = 0, met = 0, positive = 0;
    for (int k = 0; k < 400; k++) {
        double o[3] = {3 * (urand() - 0.5), 3 * (urand() - 0.5), 0.16 * (urand() - 0.5)};
        vec3 dv = vec3_make(urand() - 0.5, urand() - 0.5, urand() - 0.5);
        if (k % 2 == 0)     /* rising from above */
            dv = vec3_make(dv.x, dv.y, 0.3 + urand()), o[2] = fabs(o[2]) + 1e-3;
        dv = vec3_scale(dv, 1 / vec3_norm(dv));
        double d[3] = {dv.x, dv.y, dv.z}, tmax = k % 3 ? 4 : 0.5;
        uint32_t out[64];
        double lb[64];
        int n = contact_bvh_near_lb(&b, o, d, tmax, r, out, lb, 64);
        CHECK(n >= 0);
        if (n < 0)
            continue;
        listed += (size_t)n;
        if (k % 2 == 0) {
            double down[3] = {0, 0, -1}, t;
            long f = contact_bvh_ray(&b, o, down, 1, &t);
            for (int q = 0; q < n; q++)
                if ((long)b.face[out[q]] == f) {
                    under++;
                    CHECK(lb[q] <= o[2]);
                    tight += lb[q] >= o[2] * (1 - 1e-6) - 2e-6;
                }
            /* moved straight down by 1.01 z0: it crosses the plane */
            double o2[3] = {o[0], o[1], o[2] - 1.01 * o[2]}, th;
            crossed += f >= 0 && contact_bvh_ray(&b, o2, d, tmax, &th) >= 0;
        }
        for (int q = 0; q < n; q++) {
            if (!(lb[q] > 0))
                continue;
            positive++;
            for (int m = 0; m < 20; m++) {
                /* each end moved by just under lb[q] (the points between by less) */
                double e[3] = {o[0] + tmax * d[0], o[1] + tmax * d[1], o[2] + tmax * d[2]}, o2[3], e2[3];
                for (int w = 0; w < 2; w++) {
                    vec3 u = vec3_make(urand() - 0.5, urand() - 0.5, urand() - 0.5);
                    if (m % 4 == 0)
                        u = vec3_make(0, 0, o[2] > 0 ? -1 : 1);   /* toward the plane */
                    u = vec3_scale(u, 0.999 * lb[q] / vec3_norm(u));
                    double *src = w ? e : o, *dst = w ? e2 : o2;
                    dst[0] = src[0] + u.x, dst[1] = src[1] + u.y, dst[2] = src[2] + u.z;
                }
                double d2[3] = {e2[0] - o2[0], e2[1] - o2[1], e2[2] - o2[2]};
                double len = sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]), tt;
                for (int c = 0; c < 3; c++)
                    d2[c] /= len;
                moves++;
                met += contact_tri_hit2(b.ray + 12 * (size_t)out[q], o2, d2, len, 1e-12, &tt);
            }
        }
    }
    printf("   %zu candidates (%zu with a positive bound); the triangle under a rising segment's start: %zu, bound\n"
           "   within the margins of the exact distance in %zu, moved down by a little more it meets the plane in %zu;\n"
           "   %zu moves of a segment by less than a bound: %zu met that triangle\n",
           listed, positive, under, tight, crossed, moves, met);
    CHECK(under > 150 && tight == under && crossed == 200);
    CHECK(positive > 200 && met == 0);
    contact_bvh_free(&b);
    mesh_free(&pl);
}

static void test_params(void)
{
    printf("\n0. parameters from data/constants.json\n");
    printf("   c = %.6f N/mm^3 (eq. 3.46 from E 1.48 MPa, nu 0.3, h 1 mm), lambda %.2f, tangent at %.2f 2h, d %.4g N s/mm^3,\n"
           "   mu %.3g, v-bar %.3g mm/s, search distance %.2f mm, law %s, mode %s\n",
           P.c, P.lambda, P.tangent_fraction, P.damping, P.mu, P.vbar, P.search_distance,
           P.nonlinear ? "nonlinear" : "linear", P.mode == CONTACT_TWO_PASS ? "two-pass" : "?");
    CHECK_NEAR(P.c, 1.48 * 0.7 / (1.3 * 0.4 * 2), 1e-12);
    CHECK(P.nonlinear == 1 && P.mode == CONTACT_TWO_PASS);
    CHECK(P.c > 0.99 && P.c < 1.0);
    /* bad input */
    mesh e = {0};
    sd_error err;
    contact_surface *s;
    CHECK(contact_surface_new(&e, "empty.ply", &s, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "empty.ply: ") == err.msg);
    contact_params q = P;
    q.tangent_fraction = 1.2;
    CHECK(contact_params_check(&q, &err) == SD_EUSAGE);
}

/* The rim fade: a 4 x 4 mm master (MC1, z = 0, normal -z) pressed delta
 * into a 10 x 10 mm slave (TZ below, normal +z) and slid along x off the
 * slave's edge at x = 5. Both grids have 0.25 mm cells, so the fade width
 * w = 0.5 mm ends on grid lines and the vertices' distances interpolate
 * the exact distance (5 - x near that edge) without error: each element
 * adds c A_k delta s(d_M / w) s(d_S / w), d_M the mean of its vertices'
 * distances from the master's rim (2 - max(|x|, |y|)), d_S the exact
 * distance of its ray's hit from the slave's. */
static void test_rim_fade(void)
{
    printf("\n1e. rim fade (w = 0.5 mm): a 4 x 4 mm patch slid off a 10 x 10 mm one, pressed 0.2 mm\n");
    mesh a = {0}, b = {0};
    double z = 0;
    grid(&a, plane_z, &z, -2, 2, -2, 2, 16, 16, -1);
    grid(&b, plane_z, &z, -5, 5, -5, 5, 40, 40, 1);
    sd_error err;
    double *ra = malloc(a.nv * sizeof *ra), *rb = malloc(b.nv * sizeof *rb), worst_d = 0;
    CHECK(contact_rim_distance(&a, "a", ra, &err) == SD_OK && contact_rim_distance(&b, "b", rb, &err) == SD_OK);
    for (size_t v = 0; v < b.nv; v++)
        worst_d = fmax(worst_d, fabs(rb[v] - square_rim(b.v[3 * v], b.v[3 * v + 1], 5)));
    printf("   rim distances of the slave's vertices: largest error %.1e mm\n", worst_d);
    CHECK(worst_d < 1e-12);
    /* the same square as a triangle soup (every face its own three vertices): the same distances */
    mesh soup = {0};
    mesh_alloc(&soup, 3 * b.nf, b.nf, &err);
    for (size_t f = 0; f < b.nf; f++)
        for (int q = 0; q < 3; q++) {
            memcpy(soup.v + 3 * (3 * f + q), b.v + 3 * b.f[3 * f + q], 3 * sizeof(double));
            soup.f[3 * f + q] = (uint32_t)(3 * f + q);
        }
    double *rs2 = malloc(soup.nv * sizeof *rs2), worst_s = 0;
    CHECK(contact_rim_distance(&soup, "soup", rs2, &err) == SD_OK);
    for (size_t v = 0; v < soup.nv; v++)
        worst_s = fmax(worst_s, fabs(rs2[v] - square_rim(soup.v[3 * v], soup.v[3 * v + 1], 5)));
    printf("   the same square as a triangle soup: largest error %.1e mm\n", worst_s);
    CHECK(worst_s < 1e-12);
    free(rs2);
    mesh_free(&soup);
    /* a spherical cap (R 10 mm to 40 deg, 12 x 48 cells; the grid leaves its seam and pole open too):
     * against every vertex's distance to every edge of one face, found here by brute force */
    mesh capm = {0};
    const double cprm[1] = {10};
    grid(&capm, cap, cprm, 0, 40 * M_PI / 180, 0, 2 * M_PI, 12, 48, 1);
    double *rc = malloc(capm.nv * sizeof *rc), worst_c = 0;
    CHECK(contact_rim_distance(&capm, "cap", rc, &err) == SD_OK);
    size_t nrim = 0;
    uint32_t (*rim)[2] = malloc(3 * capm.nf * sizeof *rim);
    for (size_t f = 0; f < capm.nf; f++)
        for (int j = 0; j < 3; j++) {
            uint32_t a0 = capm.f[3 * f + j], a1 = capm.f[3 * f + (j + 1) % 3];
            int uses = 0;
            for (size_t g = 0; g < capm.nf; g++)
                for (int q = 0; q < 3; q++) {
                    uint32_t b0 = capm.f[3 * g + q], b1 = capm.f[3 * g + (q + 1) % 3];
                    uses += (a0 == b0 && a1 == b1) || (a0 == b1 && a1 == b0);
                }
            if (uses == 1) {
                rim[nrim][0] = a0;
                rim[nrim++][1] = a1;
            }
        }
    for (size_t v = 0; v < capm.nv; v++) {
        double best = INFINITY;
        const double *x = capm.v + 3 * v;
        for (size_t k = 0; k < nrim; k++) {
            const double *e0 = capm.v + 3 * rim[k][0], *e1 = capm.v + 3 * rim[k][1];
            best = fmin(best, vec3_segment_dist(vec3_make(x[0], x[1], x[2]), vec3_make(e0[0], e0[1], e0[2]),
                                                vec3_make(e1[0], e1[1], e1[2])));
        }
        worst_c = fmax(worst_c, fabs(rc[v] - best));
    }
    free(rim);
    CHECK(nrim > 48);
    printf("   rim distances on a spherical cap against brute force: largest difference %.1e mm\n", worst_c);
    CHECK(worst_c < 1e-9);
    free(rc);
    mesh_free(&capm);
    mesh sp = {0};
    geosphere(&sp, 5, 4, 0);
    double *rs = malloc(sp.nv * sizeof *rs);
    CHECK(contact_rim_distance(&sp, "sphere", rs, &err) == SD_OK && isinf(rs[0]) && isinf(rs[sp.nv - 1]));  /* closed */
    free(rs);
    contact_surface *sa = surf(&a, "mc1 patch"), *sb = surf(&b, "tz patch");
    contact_params p = P;
    p.nonlinear = 0;
    p.mode = CONTACT_MC1_MASTER;
    p.damping = 0;
    const double w = 0.5, delta = 0.2;
    contact_cache *cache = NULL;
    CHECK(contact_cache_new(sa, sb, 0.05, &cache, &err) == SD_OK);
    double worst = 0, jump_fade = 0, jump_rule = 0, prev_fade = NAN, prev_rule = NAN, mid = NAN, cached_worst = 0;
    printf("   %-6s %-11s %-11s %s\n", "x mm", "fade N", "weights N", "rule N");
    for (int k = 0; k <= 320; k++) {
        double X = 0.025 * k;
        contact_motion m = {xform_make(mat3_identity(), vec3_make(X, 0, -delta)), {0, 0, 0}, {0, 0, 0}};
        contact_result rf, rr, rc;
        p.rim_fade = w;
        contact_eval(sa, sb, &p, &m, NULL, &rf, NULL);
        contact_eval(sa, sb, &p, &m, cache, &rc, NULL);
        p.rim_fade = 0;
        contact_eval(sa, sb, &p, &m, NULL, &rr, NULL);
        double want = 0;
        for (size_t f = 0; f < a.nf; f++) {
            const uint32_t *t = a.f + 3 * f;
            double cx = 0, cy = 0, dm = 0;
            for (int q = 0; q < 3; q++) {
                cx += a.v[3 * t[q]] / 3;
                cy += a.v[3 * t[q] + 1] / 3;
                dm += square_rim(a.v[3 * t[q]], a.v[3 * t[q] + 1], 2) / 3;
            }
            double ds = fmin(w, square_rim(cx + X, cy, 5));
            want += P.c * (0.25 * 0.25 / 2) * delta * contact_rim_weight(dm, w) * contact_rim_weight(ds, w);
        }
        double e = fabs(rf.force.z - want);
        worst = fmax(worst, e);
        cached_worst = fmax(cached_worst, fabs(rc.force.z - rf.force.z));
        if (k > 0) {
            jump_fade = fmax(jump_fade, fabs(rf.force.z - prev_fade));
            jump_rule = fmax(jump_rule, fabs(rr.force.z - prev_rule));
        }
        prev_fade = rf.force.z;
        prev_rule = rr.force.z;
        if (k == 0)
            mid = rf.force.z;
        if (k % 40 == 0 || (k >= 110 && k <= 130 && k % 4 == 0))
            printf("   %-6.3f %-11.6f %-11.6f %.6f\n", X, rf.force.z, want, rr.force.z);
    }
    printf("   fade against the sum of the weights: largest difference %.1e N; with the cache %.1e N\n", worst,
           cached_worst);
    printf("   largest change between offsets 0.025 mm apart: fade %.4f N, the rule of SPEC 6.1 %.4f N\n", jump_fade,
           jump_rule);
    CHECK(worst < 1e-9 * mid);
    CHECK(cached_worst < 1e-9 * mid);
    CHECK(jump_fade < 0.25 * jump_rule);
    CHECK(prev_fade == 0 && prev_rule == 0);      /* off the slave at x = 8 */
    contact_cache_free(cache);
    contact_surface_free(sa);
    contact_surface_free(sb);
    free(ra);
    free(rb);
    mesh_free(&a);
    mesh_free(&b);
    mesh_free(&sp);
}

int main(void)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    char path[4096];
    sd_error err;
    json_t *constants;
    snprintf(path, sizeof path, "%s/constants.json", tables_data_dir());
    CHECK(constants_read(path, &constants, &err) == SD_OK);
    CHECK(contact_params_load(constants, path, &P, &err) == SD_OK);
    json_decref(constants);
    CHECK(P.rim_fade > 0);      /* the constants turn the rim fade on; the tests of SPEC's rule turn it off */
    P.rim_fade = 0;
    test_params();
    test_sphere();
    test_flat();
    test_partial();
    test_law();
    test_rim_fade();
    test_consistency();
    test_congruent();
    test_friction();
    test_cgal();
    test_near_lb();
    return check_done("test_contact");
}
