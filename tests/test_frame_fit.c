/* Bone frames (SPEC §4): the paraboloid fit of eq. 3.27-3.32 on analytic
 * saddle patches in a random pose (recovered to 1e-6, r exact), the
 * articular selection on two spheres, V_S's mirror completion on a grid
 * whose answer is known cell by cell, the PCA frames and their sign rules
 * on analytic ellipsoids, and the ambiguity flags. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "articular.h"
#include "frame.h"
#include "geom.h"
#include "mesh.h"
#include "paraboloid.h"
#include "patch_mirror.h"
#include "pca_frame.h"

#define PI 3.14159265358979323846

typedef struct {
    uint64_t s;
} rng;

static double rnd(rng *r)
{
    r->s = r->s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(r->s >> 11) * (1.0 / 9007199254740992.0);
}

static mat3 rnd_rot(rng *r)
{
    quat q = {rnd(r) - 0.5, rnd(r) - 0.5, rnd(r) - 0.5, rnd(r) - 0.5};
    return quat_to_mat3(quat_normalize(q));
}

/* z = a u² + c v² on the grid [u0, u1] x [v0, v1] (nu x nv cells), moved
 * by (R, t); faces counter-clockwise seen from +z, so normals point +z. */
static void saddle_patch(mesh *m, double a, double c, double u0, double u1, double v0, double v1, int nu, int nv,
                         mat3 R, vec3 t)
{
    sd_error err;
    CHECK(mesh_alloc(m, (size_t)(nu + 1) * (size_t)(nv + 1), 2 * (size_t)nu * (size_t)nv, &err) == SD_OK);
    for (int j = 0; j <= nv; j++)
        for (int i = 0; i <= nu; i++) {
            double u = u0 + (u1 - u0) * i / nu, v = v0 + (v1 - v0) * j / nv;
            vec3 p = vec3_add(mat3_apply(R, vec3_make(u, v, a * u * u + c * v * v)), t);
            size_t k = (size_t)j * (size_t)(nu + 1) + (size_t)i;
            m->v[3 * k] = p.x;
            m->v[3 * k + 1] = p.y;
            m->v[3 * k + 2] = p.z;
        }
    size_t f = 0;
    for (int j = 0; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            uint32_t p00 = (uint32_t)(j * (nu + 1) + i), p10 = p00 + 1, p01 = p00 + (uint32_t)(nu + 1), p11 = p01 + 1;
            uint32_t tri[6] = {p00, p10, p11, p00, p11, p01};
            memcpy(m->f + 3 * f, tri, sizeof tri);
            f += 2;
        }
}

/* Ellipsoid (semi-axes ax, ay, az along x, y, z) as a UV sphere, moved by
 * (R, t); outward normals. */
static void ellipsoid(mesh *m, double ax, double ay, double az, int nlat, int nlon, mat3 R, vec3 t)
{
    sd_error err;
    size_t nvert = 2 + (size_t)(nlat - 1) * (size_t)nlon, nface = 2 * (size_t)nlon * (size_t)(nlat - 1);
    CHECK(mesh_alloc(m, nvert, nface, &err) == SD_OK);
    size_t k = 0;
    vec3 pts[2] = {vec3_make(0, ay, 0), vec3_make(0, -ay, 0)};   /* poles on the y axis */
    for (int q = 0; q < 2; q++) {
        vec3 p = vec3_add(mat3_apply(R, pts[q]), t);
        m->v[3 * k] = p.x, m->v[3 * k + 1] = p.y, m->v[3 * k + 2] = p.z;
        k++;
    }
    for (int i = 1; i < nlat; i++) {
        double th = PI * i / nlat;
        for (int j = 0; j < nlon; j++) {
            double ph = 2 * PI * j / nlon;
            vec3 p = vec3_make(ax * sin(th) * cos(ph), ay * cos(th), az * sin(th) * sin(ph));
            p = vec3_add(mat3_apply(R, p), t);
            m->v[3 * k] = p.x, m->v[3 * k + 1] = p.y, m->v[3 * k + 2] = p.z;
            k++;
        }
    }
    size_t f = 0;
#define RING(i, j) ((uint32_t)(2 + (size_t)((i) - 1) * (size_t)nlon + (size_t)(((j) % nlon + nlon) % nlon)))
    for (int j = 0; j < nlon; j++) {
        uint32_t a[3] = {0, RING(1, j + 1), RING(1, j)};
        memcpy(m->f + 3 * f++, a, sizeof a);
        uint32_t b[3] = {1, RING(nlat - 1, j), RING(nlat - 1, j + 1)};
        memcpy(m->f + 3 * f++, b, sizeof b);
    }
    for (int i = 1; i < nlat - 1; i++)
        for (int j = 0; j < nlon; j++) {
            uint32_t a[3] = {RING(i, j), RING(i, j + 1), RING(i + 1, j + 1)};
            uint32_t b[3] = {RING(i, j), RING(i + 1, j + 1), RING(i + 1, j)};
            memcpy(m->f + 3 * f++, a, sizeof a);
            memcpy(m->f + 3 * f++, b, sizeof b);
        }
#undef RING
    /* orientation: make the signed volume positive */
    mesh_topology tp;
    CHECK(mesh_topology_check(m, &tp, &err) == SD_OK);
    CHECK(tp.closed && tp.oriented && tp.manifold);
    if (tp.volume < 0)
        for (size_t q = 0; q < m->nf; q++) {
            uint32_t s = m->f[3 * q + 1];
            m->f[3 * q + 1] = m->f[3 * q + 2];
            m->f[3 * q + 2] = s;
        }
}

static double axis_err(vec3 a, vec3 b) { return vec3_norm(vec3_sub(a, b)); }

/* ------------------------------------------------------ mirror completion */

/* A saddle z = a u² + c v² sampled at the centres of 0.5 mm cells (u, v
 * = ±0.25, ±0.75, ...; |u| <= 7.75, |v| <= 9.75) in a random pose, V_S
 * lopsided along the concave direction v: |u| <= 5.75, -4.75 <= v <= 8.75.
 * The fit on V_S is exact, so with 0.5 mm cells the completion is known
 * vertex by vertex: V_S and its mirror image, |u| <= 5.75 with -8.75 <= v
 * < -4.75, except where a 1 mm step (beyond the 0.5 mm tolerance) has been
 * put into the surface: u > 3 and v < -7. */
static int grid_index(double u, double v) { return (int)lround((v + 9.75) / 0.5) * 32 + (int)lround((u + 7.75) / 0.5); }

static void test_mirror_completion(rng *r)
{
    sd_error err;
    mesh m;
    mat3 R = rnd_rot(r);
    vec3 t = vec3_make(30 * rnd(r), -20 * rnd(r), 10 * rnd(r));
    saddle_patch(&m, -0.025, 0.0357, -7.75, 7.75, -9.75, 9.75, 31, 39, R, t);
    vec3 nz = mat3_apply(R, vec3_make(0, 0, 1));
    uint32_t *sel = malloc(m.nv * sizeof *sel);
    size_t ns = 0;
    for (int j = 0; j < 40; j++)
        for (int i = 0; i < 32; i++) {
            double u = -7.75 + 0.5 * i, v = -9.75 + 0.5 * j;
            int k = grid_index(u, v);
            if (u > 3 && v < -7) {
                double *p = m.v + 3 * k;
                p[0] += nz.x, p[1] += nz.y, p[2] += nz.z;
            }
            if (fabs(u) <= 5.75 && v >= -4.75 && v <= 8.75)
                sel[ns++] = (uint32_t)k;
        }
    artic_params ap;
    artic_defaults(&ap);
    ap.mode = ARTIC_VERTICES;
    ap.vertices = sel;
    ap.nvertices = ns;
    artic_patch vs;
    CHECK(artic_select(&m, NULL, &ap, &vs, &err) == SD_OK);
    CHECK(vs.n == 24 * 28);
    parab_params pp;
    parab_defaults(&pp);
    pp.quartic = 1;
    pp.window = 0;
    parab_fit f;
    CHECK(parab_fit_patch(&vs, &pp, NULL, NULL, &f, &err) == SD_OK);
    CHECK(vec3_dist(f.origin, t) < 1e-6);
    uint32_t *idx;
    size_t n;
    CHECK(patch_mirror_complete(&m, &vs, &f, 0.5, 0.5, &idx, &n, &err) == SD_OK);
    unsigned char *want = calloc(m.nv, 1), *got = calloc(m.nv, 1);
    size_t nwant = 0;
    for (int j = 0; j < 40; j++)
        for (int i = 0; i < 32; i++) {
            double u = -7.75 + 0.5 * i, v = -9.75 + 0.5 * j;
            int in_vs = fabs(u) <= 5.75 && v >= -4.75 && v <= 8.75;
            int mirrored = fabs(u) <= 5.75 && v >= -8.75 && v < -4.75 && !(u > 3 && v < -7);
            want[grid_index(u, v)] = (unsigned char)(in_vs || mirrored);
            nwant += in_vs || mirrored;
        }
    CHECK(nwant == 24 * 36 - 6 * 4);
    int ascending = 1;
    for (size_t k = 0; k < n; k++) {
        got[idx[k]] = 1;
        ascending &= k == 0 || idx[k] > idx[k - 1];
    }
    CHECK(ascending);
    CHECK(n == nwant);
    CHECK(memcmp(want, got, m.nv) == 0);
    printf("mirror completion: V_S %lu vertices, completed %lu (expected %lu)\n", (unsigned long)vs.n,
           (unsigned long)n, (unsigned long)nwant);
    free(idx);
    /* a larger tolerance takes the step too; bad arguments are refused */
    CHECK(patch_mirror_complete(&m, &vs, &f, 0.5, 1.5, &idx, &n, &err) == SD_OK);
    CHECK(n == 24 * 36);
    free(idx);
    CHECK(patch_mirror_complete(&m, &vs, &f, 0.0, 0.5, &idx, &n, &err) == SD_EUSAGE && !idx && n == 0);
    CHECK(patch_mirror_complete(&m, &vs, &f, 0.5, NAN, &idx, &n, &err) == SD_EUSAGE);
    free(want);
    free(got);
    free(sel);
    parab_free(&f);
    artic_free(&vs);
    mesh_free(&m);
}

/* ------------------------------------------------- paraboloid, exact data */

static void check_saddle_pose(double a, double c, double u0, double u1, double v0, double v1, int window, rng *r,
                              const char *what)
{
    mat3 R = rnd_rot(r);
    vec3 t = vec3_make(40 * rnd(r) - 20, 40 * rnd(r) - 20, 40 * rnd(r) - 20);
    mesh m = {0};
    saddle_patch(&m, a, c, u0, u1, v0, v1, 48, 40, R, t);
    sd_error err;
    artic_patch pt;
    CHECK(artic_from_mesh(&m, &pt, &err) == SD_OK);
    CHECK(pt.loops == 1 && pt.nloop == 2 * (48 + 40));
    parab_params pp;
    parab_defaults(&pp);
    pp.window = window;
    pp.quartic = 1;         /* the quartic fit (saddle-frame --terms quartic) must be exact here too */
    parab_fit f;
    sd_status s = parab_fit_patch(&pt, &pp, NULL, NULL, &f, &err);
    CHECK(s == SD_OK);
    if (s) {
        fprintf(stderr, "%s: %s\n", what, err.msg);
        artic_free(&pt);
        mesh_free(&m);
        return;
    }
    /* the convex direction is u (a < 0 < c): x_P = +-R e_x, y_P = +-R e_y, z_P = R e_z */
    vec3 ex = mat3_col(R, 0), ey = mat3_col(R, 1), ez = mat3_col(R, 2);
    double sx = vec3_dot(f.x, ex) > 0 ? 1.0 : -1.0;
    double e_o = vec3_dist(f.origin, t);
    double e_x = axis_err(f.x, vec3_scale(ex, sx)), e_y = axis_err(f.y, vec3_scale(ey, sx)), e_z = axis_err(f.z, ez);
    printf("%-34s origin %.2e mm, axes %.2e %.2e %.2e, r %.12g (1/(2|a|) %.12g), iterations %d, window %d\n", what,
           e_o, e_x, e_y, e_z, f.r, 1 / (2 * fabs(a)), f.iterations, f.window_used);
    CHECK_NEAR(e_o, 0.0, 1e-6);
    CHECK_NEAR(e_x, 0.0, 1e-6);
    CHECK_NEAR(e_y, 0.0, 1e-6);
    CHECK_NEAR(e_z, 0.0, 1e-6);
    CHECK_NEAR(f.q[0], a, 1e-9 * fabs(a));
    CHECK_NEAR(f.q[2], c, 1e-9 * fabs(c));
    CHECK_NEAR(f.r, 1.0 / (2.0 * fabs(a)), 1e-8 / (2.0 * fabs(a)));
    CHECK(f.saddle == (a < 0 && c > 0));
    CHECK(f.coef_residual < 1e-9);
    CHECK(f.rms < 1e-9);
    CHECK(f.quartic == 1);
    for (int k = 0; k < 5; k++)
        CHECK(fabs(f.q4[k]) < 1e-9);   /* a paraboloid has no quartic part */
    CHECK(f.converged);
    CHECK(window == f.window_used);
    CHECK_NEAR(mat3_det(mat3_from_rows(f.x, f.y, f.z)), 1.0, 1e-12);
    /* the same from a start 0.9 mm and 3 deg away (the restart check) */
    mat3 a0 = mat3_from_rows(f.x, f.y, f.z);
    mat3 a2 = mat3_mul(mat3_axis_angle(vec3_make(0.6, -0.8, 0.3), 3 * PI / 180), a0);
    vec3 o2 = vec3_axpy(0.7, f.x, vec3_axpy(-0.5, f.y, f.origin));
    parab_fit g;
    CHECK(parab_fit_patch(&pt, &pp, &o2, &a2, &g, &err) == SD_OK);
    CHECK_NEAR(vec3_dist(g.origin, f.origin), 0.0, 1e-6);
    CHECK_NEAR(rot_angdist(mat3_from_rows(g.x, g.y, g.z), a0), 0.0, 1e-6);
    /* the fitted convex circle of a parabola: its radius lies between the
     * vertex radius 1/(2|a|) and the radius of curvature at the patch's edge */
    if (a < 0) {
        double rc;
        vec3 cc;
        CHECK(parab_circle(&pt, &f, &rc, &cc, &err) == SD_OK);
        double umax = fmax(fabs(u0), fabs(u1)), k = 2 * fabs(a);
        double redge = pow(1 + k * k * umax * umax, 1.5) / k;
        CHECK(rc > 1.0 / k && rc < redge);
    }
    parab_free(&g);
    parab_free(&f);
    artic_free(&pt);
    mesh_free(&m);
}

/* A circular arc (the phantom's convex profile): z = sqrt(rho² − u²) − rho +
 * v²/(2 kappa) over u in [u0, u1], v in [v0, v1], in a random pose.
 * Symmetric patch: the vertex and axes are exact by symmetry with either
 * model, the circle fit gives rho; eq. 3.32 gives a smaller radius for the
 * quadric alone (the parabola over-curves a circle) and rho to 0.2 % with
 * the quartic terms. Lopsided patch (the phantom's V_S reaches further to
 * one side, as MC1 lies): the quadric alone on all of V_S tilts the axis
 * towards the longer side (truth measured here: more than 1 deg), the
 * quartic fit keeps it within 0.05 deg and the vertex within 0.02 mm. */
static void check_circle_saddle(rng *r, double u0, double u1, int quartic, const char *what)
{
    double rho = 20, kappa = 14;
    mat3 R = rnd_rot(r);
    vec3 t = vec3_make(5, -3, 12);
    mesh m = {0};
    sd_error err;
    int nu = 60, nv = 60;
    CHECK(mesh_alloc(&m, (size_t)(nu + 1) * (size_t)(nv + 1), 2 * (size_t)nu * (size_t)nv, &err) == SD_OK);
    for (int j = 0; j <= nv; j++)
        for (int i = 0; i <= nu; i++) {
            double u = u0 + (u1 - u0) * i / nu, v = -8 + 16.0 * j / nv;
            vec3 p = vec3_add(mat3_apply(R, vec3_make(u, v, sqrt(rho * rho - u * u) - rho + v * v / (2 * kappa))), t);
            size_t k = (size_t)j * (size_t)(nu + 1) + (size_t)i;
            m.v[3 * k] = p.x, m.v[3 * k + 1] = p.y, m.v[3 * k + 2] = p.z;
        }
    size_t f = 0;
    for (int j = 0; j < nv; j++)
        for (int i = 0; i < nu; i++) {
            uint32_t p00 = (uint32_t)(j * (nu + 1) + i), p10 = p00 + 1, p01 = p00 + (uint32_t)(nu + 1), p11 = p01 + 1;
            uint32_t tri[6] = {p00, p10, p11, p00, p11, p01};
            memcpy(m.f + 3 * f, tri, sizeof tri);
            f += 2;
        }
    artic_patch pt;
    CHECK(artic_from_mesh(&m, &pt, &err) == SD_OK);
    parab_params pp;
    parab_defaults(&pp);
    pp.quartic = quartic;
    pp.window = 0;
    parab_fit fit;
    CHECK(parab_fit_patch(&pt, &pp, NULL, NULL, &fit, &err) == SD_OK);
    double rc;
    vec3 cc;
    CHECK(parab_circle(&pt, &fit, &rc, &cc, &err) == SD_OK);
    vec3 centre = vec3_add(mat3_apply(R, vec3_make(0, 0, -rho)), t);
    double zerr = deg_from_rad(acos(fmin(1.0, vec3_dot(fit.z, mat3_col(R, 2)))));
    printf("circular saddle, %-28s vertex %.2e mm, z_P %.2e deg, r circle %.9f (rho 20), r eq. 3.32 %.4f, centre %.2e mm\n",
           what, vec3_dist(fit.origin, t), zerr, rc, fit.r, vec3_dist(cc, centre));
    CHECK(fit.quartic == quartic);
    if (u0 == -u1) {
        /* the vertex of the least-squares quadric lies p_f (a few um) off
         * the circle's top: the x^4 term of the arc projects on the constant */
        CHECK_NEAR(vec3_dist(fit.origin, t), 0.0, quartic ? 1e-4 : 0.01);
        CHECK_NEAR(vec3_dist(vec3_sub(fit.origin, t), vec3_scale(fit.z, vec3_dot(vec3_sub(fit.origin, t), fit.z))), 0.0,
                   1e-6);
        CHECK_NEAR(zerr, 0.0, 1e-6);
        CHECK_NEAR(rc, rho, 1e-6);
        CHECK_NEAR(vec3_dist(cc, centre), 0.0, 1e-6);
        if (quartic)
            CHECK_NEAR(fit.r, rho, 0.002 * rho);
        else
            CHECK(fit.r < 0.99 * rho);
    } else if (quartic) {
        CHECK(zerr < 0.05);
        CHECK(vec3_dist(fit.origin, t) < 0.02);
        CHECK_NEAR(rc, rho, 0.002 * rho);
        CHECK(vec3_dist(cc, centre) < 0.02);
    } else {
        CHECK(zerr > 1.0);              /* the bias the quartic terms remove */
    }
    parab_free(&fit);
    artic_free(&pt);
    mesh_free(&m);
}

static void test_paraboloid(void)
{
    rng r = {20111};
    /* centred and off-centre patches, with and without the window; the
     * off-centre ones are where eq. 3.30 alone has no unique answer */
    check_saddle_pose(-0.025, 0.0357, -7, 7, -8, 8, 1, &r, "saddle, centred, window");
    check_saddle_pose(-0.025, 0.0357, -7, 7, -8, 8, 0, &r, "saddle, centred, no window");
    check_saddle_pose(-0.025, 0.0357, -4, 9, -9, 5, 1, &r, "saddle, off-centre, window");
    check_saddle_pose(-0.025, 0.0357, -4, 9, -9, 5, 0, &r, "saddle, off-centre, no window");
    check_saddle_pose(-0.09, 0.03, -5, 4, -6, 7, 1, &r, "strong saddle, off-centre, window");
    for (int k = 0; k < 4; k++) {
        double a = -(0.01 + 0.08 * rnd(&r)), c = 0.01 + 0.08 * rnd(&r);
        check_saddle_pose(a, c, -3 - 6 * rnd(&r), 3 + 6 * rnd(&r), -3 - 6 * rnd(&r), 3 + 6 * rnd(&r), k & 1, &r,
                          "random saddle");
    }
    /* a dome: both convex, no saddle */
    check_saddle_pose(-0.03, -0.02, -6, 6, -5, 7, 1, &r, "dome (not a saddle)");
    check_circle_saddle(&r, -7, 7, 1, "symmetric, quartic");
    check_circle_saddle(&r, -7, 7, 0, "symmetric, quadric");
    check_circle_saddle(&r, -9, 6, 1, "lopsided, quartic");
    check_circle_saddle(&r, -9, 6, 0, "lopsided, quadric");
    /* too few points */
    {
        mesh m = {0};
        saddle_patch(&m, -0.1, 0.1, -1, 1, -1, 1, 1, 1, mat3_identity(), vec3_make(0, 0, 0));
        sd_error err;
        artic_patch pt;
        CHECK(artic_from_mesh(&m, &pt, &err) == SD_OK);
        parab_params pp;
        parab_defaults(&pp);
        parab_fit f;
        CHECK(parab_fit_patch(&pt, &pp, NULL, NULL, &f, &err) == SD_EDATA);
        CHECK(strstr(err.msg, "at least 6") != NULL);
        artic_free(&pt);
        mesh_free(&m);
    }
}

/* --------------------------------------------------- articular selection */

static void test_selection(void)
{
    /* TZ: a sphere of radius 10 at the origin; MC1: radius 8 at z = 21 */
    mesh tz = {0}, mc1 = {0};
    ellipsoid(&tz, 10, 10, 10, 60, 120, mat3_identity(), vec3_make(0, 0, 0));
    ellipsoid(&mc1, 8, 8, 8, 60, 120, mat3_identity(), vec3_make(0, 0, 21));
    sd_error err;
    artic_params ap;
    artic_defaults(&ap);
    artic_patch pt;
    CHECK(artic_select(&tz, &mc1, &ap, &pt, &err) == SD_OK);
    printf("selection on spheres: %lu vertices, min distance %.4f, select %.4f, area %.3f, components %lu, loops %lu\n",
           (unsigned long)pt.n, pt.min_distance, pt.distance_used, pt.area, (unsigned long)pt.components,
           (unsigned long)pt.loops);
    CHECK_NEAR(pt.min_distance, 3.0, 1e-9);
    CHECK_NEAR(pt.distance_used, pt.min_distance + 2.0, 1e-12);
    CHECK(pt.components == 1 && pt.loops == 1);
    /* every selected vertex is on the cap facing MC1 and within the distance */
    int bad = 0;
    for (size_t i = 0; i < pt.n; i++) {
        vec3 p = vec3_make(pt.p[3 * i], pt.p[3 * i + 1], pt.p[3 * i + 2]);
        double d = vec3_dist(p, vec3_make(0, 0, 21)) - 8.0;     /* to the (finely tessellated) sphere */
        if (p.z <= 0 || d > pt.distance_used + 0.01)
            bad++;
    }
    CHECK(bad == 0);
    /* the cap of the distance d from MC1's centre 21: about z >= z0 */
    CHECK(pt.area > 50 && pt.area < 400);
    /* the cap is a dome: no saddle */
    parab_params pp;
    parab_defaults(&pp);
    parab_fit f;
    CHECK(parab_fit_patch(&pt, &pp, NULL, NULL, &f, &err) == SD_OK);
    CHECK(!f.saddle && f.q[0] < 0 && f.q[2] < 0);
    CHECK(f.r > 9.0 && f.r < 10.5);
    parab_free(&f);
    artic_free(&pt);
    /* sphere override and vertex list */
    ap.mode = ARTIC_SPHERE;
    ap.sphere[0] = 0, ap.sphere[1] = 0, ap.sphere[2] = 10, ap.sphere[3] = 3;
    CHECK(artic_select(&tz, NULL, &ap, &pt, &err) == SD_OK);
    CHECK(pt.n > 20 && pt.components == 1);
    size_t nsph = pt.n;
    uint32_t *list = malloc(pt.n * sizeof *list);
    memcpy(list, pt.index, pt.n * sizeof *list);
    artic_free(&pt);
    artic_defaults(&ap);
    ap.mode = ARTIC_VERTICES;
    ap.vertices = list;
    ap.nvertices = nsph;
    CHECK(artic_select(&tz, NULL, &ap, &pt, &err) == SD_OK);
    CHECK(pt.n == nsph);
    artic_free(&pt);
    list[0] = (uint32_t)tz.nv;
    CHECK(artic_select(&tz, NULL, &ap, &pt, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "out of range") != NULL);
    free(list);
    /* nothing selected */
    artic_defaults(&ap);
    ap.mode = ARTIC_SPHERE;
    ap.sphere[0] = 100, ap.sphere[3] = 1;
    CHECK(artic_select(&tz, NULL, &ap, &pt, &err) == SD_EDATA);
    mesh_free(&tz);
    mesh_free(&mc1);
}

/* ------------------------------------------------------------ PCA frames */

static void test_pca(void)
{
    rng r = {777};
    sd_error err;
    for (int k = 0; k < 3; k++) {
        mat3 R = rnd_rot(&r);
        vec3 t = vec3_make(100 * rnd(&r) - 50, 100 * rnd(&r) - 50, 100 * rnd(&r) - 50);
        mesh m = {0};
        /* long axis y (e1), then z (e2), shortest x (e3) */
        ellipsoid(&m, 3.0, 20.0, 5.0, 80, 96, R, t);
        vec3 ex = mat3_col(R, 0), ey = mat3_col(R, 1), ez = mat3_col(R, 2);
        for (int w = 0; w < 2; w++) {
            /* TZ on the -y side: y = +R e_y; x reference along R e_x (then
             * along -R e_x) */
            vec3 tzc = vec3_axpy(-30.0, ey, t);
            for (int sx = -1; sx <= 1; sx += 2) {
                pca_frame f;
                CHECK(pca_frame_compute(&m, (pca_weighting)w, tzc, vec3_scale(ex, sx), 0.05, &f, &err) == SD_OK);
                CHECK_NEAR(vec3_dist(f.origin, t), 0.0, 1e-9);
                CHECK_NEAR(vec3_dist(f.y, ey), 0.0, 1e-9);
                CHECK_NEAR(vec3_dist(f.x, vec3_scale(ex, sx)), 0.0, 1e-9);
                CHECK_NEAR(vec3_dist(f.z, vec3_cross(f.x, f.y)), 0.0, 1e-12);
                CHECK_NEAR(vec3_dist(f.z, vec3_scale(ez, sx)), 0.0, 1e-9);
                CHECK_NEAR(mat3_det(mat3_from_cols(f.x, f.y, f.z)), 1.0, 1e-12);
                CHECK(f.eig[0] > f.eig[1] && f.eig[1] > f.eig[2]);
                CHECK(!f.ambiguous);
                CHECK_NEAR(f.length, 40.0, 1e-9);
            }
            /* TZ on the +y side flips y (and z) */
            pca_frame g;
            CHECK(pca_frame_compute(&m, (pca_weighting)w, vec3_axpy(30.0, ey, t), ex, 0.05, &g, &err) == SD_OK);
            CHECK_NEAR(vec3_dist(g.y, vec3_scale(ey, -1)), 0.0, 1e-9);
            CHECK_NEAR(vec3_dist(g.x, ex), 0.0, 1e-9);
            CHECK_NEAR(vec3_dist(g.z, vec3_scale(ez, -1)), 0.0, 1e-9);
        }
        mesh_free(&m);
    }
    /* surface moments of a sphere of radius 10: variance 100/3 per axis */
    {
        mesh m = {0};
        ellipsoid(&m, 10, 10, 10, 200, 400, mat3_identity(), vec3_make(1, 2, 3));
        pca_frame f;
        CHECK(pca_frame_compute(&m, PCA_SURFACE, vec3_make(0, -50, 0), vec3_make(1, 0, 0), 0.05, &f, &err) == SD_OK);
        printf("sphere r = 10: surface eigenvalues %.5f %.5f %.5f (100/3 = %.5f), ambiguous %d\n", f.eig[0], f.eig[1],
               f.eig[2], 100.0 / 3, f.ambiguous);
        CHECK_NEAR(f.eig[0], 100.0 / 3, 0.01);
        CHECK_NEAR(f.eig[2], 100.0 / 3, 0.01);
        CHECK(f.ambiguous);
        mesh_free(&m);
    }
    /* an ellipsoid of revolution about its long axis: x, z ambiguous */
    {
        mesh m = {0};
        ellipsoid(&m, 5.0, 20.0, 5.05, 80, 96, rnd_rot(&r), vec3_make(0, 0, 0));
        pca_frame f;
        CHECK(pca_frame_compute(&m, PCA_SURFACE, vec3_make(0, -50, 0), vec3_make(1, 0, 0), 0.05, &f, &err) == SD_OK);
        printf("ellipsoid of revolution: ambiguous %d: %s\n", f.ambiguous, f.why);
        CHECK(f.ambiguous);
        CHECK(strstr(f.why, "e2") != NULL && strstr(f.why, "e3") != NULL);
        mesh_free(&m);
    }
    /* too few vertices, flat */
    {
        mesh m = {0};
        CHECK(mesh_alloc(&m, 3, 1, &err) == SD_OK);
        double v[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
        uint32_t fc[3] = {0, 1, 2};
        memcpy(m.v, v, sizeof v);
        memcpy(m.f, fc, sizeof fc);
        pca_frame f;
        CHECK(pca_frame_compute(&m, PCA_SURFACE, vec3_make(0, 0, 0), vec3_make(1, 0, 0), 0.05, &f, &err) == SD_EDATA);
        mesh_free(&m);
    }
}

/* -------------------------------------------------- whole frame assembly */

static void test_frames(void)
{
    /* TZ: a saddle-topped shape is out of reach here; the assembly is
     * checked on four ellipsoids: the TZ "patch" is a dome (reported, not
     * a saddle), frames right-handed, MC sign rules. */
    mesh tz = {0}, mc1 = {0}, mc2 = {0}, mc3 = {0};
    ellipsoid(&tz, 8, 8, 8, 60, 120, mat3_identity(), vec3_make(0, 0, 0));
    ellipsoid(&mc1, 5, 20, 6, 60, 120, mat3_identity(), vec3_make(0, 30, 0));
    ellipsoid(&mc2, 4, 30, 5, 60, 120, mat3_identity(), vec3_make(1, 40, 12));
    ellipsoid(&mc3, 4, 28, 5, 60, 120, mat3_identity(), vec3_make(2, 38, 22));
    frame_params p;
    frame_defaults(&p);
    frame_result res;
    sd_error err;
    sd_status s = frame_compute(&tz, &mc1, &mc2, &mc3, &p, &res, &err);
    CHECK(s == SD_OK);
    if (!s) {
        CHECK(!res.tz.saddle);
        CHECK(res.tz.ambiguous);
        CHECK(strstr(res.tz.saddle_why, "dome") != NULL);
        vec3 d = vec3_make(0, 1, 0), u = vec3_unit(vec3_make(1, 10, 12)), pal = vec3_unit(vec3_cross(d, u));
        CHECK_NEAR(vec3_dist(res.d, d), 0.0, 1e-6);
        CHECK_NEAR(vec3_dist(res.p, pal), 0.0, 1e-6);
        bone_frame fr[4] = {res.tz.f, {res.mc[0].origin, res.mc[0].x, res.mc[0].y, res.mc[0].z},
                            {res.mc[1].origin, res.mc[1].x, res.mc[1].y, res.mc[1].z},
                            {res.mc[2].origin, res.mc[2].x, res.mc[2].y, res.mc[2].z}};
        for (int b = 0; b < 4; b++) {
            xform m = bone_frame_matrix(&fr[b]);
            CHECK_NEAR(mat3_det(xform_rot(m)), 1.0, 1e-12);
            CHECK(mat3_rotation_error(xform_rot(m)) < 1e-12);
        }
        CHECK(vec3_dot(res.tz.f.x, res.p) > 0);
        CHECK(vec3_dot(res.mc[0].x, res.tz.f.x) > 0);
        CHECK(vec3_dot(res.mc[1].x, res.p) > 0 && vec3_dot(res.mc[2].x, res.p) > 0);
        for (int b = 0; b < 3; b++)
            CHECK(vec3_dot(res.mc[b].y, d) > 0.99);        /* away from the carpus */
        json_t *j = frame_result_json(&res, &p);
        CHECK(json_is_object(json_object_get(j, "TZ")));
        CHECK(json_is_false(json_object_get(json_object_get(j, "TZ"), "saddle")));
        CHECK(json_is_string(json_object_get(json_object_get(j, "TZ"), "saddle_why")));
        json_decref(j);
        frame_result_free(&res);
    }
    mesh_free(&tz);
    mesh_free(&mc1);
    mesh_free(&mc2);
    mesh_free(&mc3);
}

int main(void)
{
    test_paraboloid();
    test_selection();
    {
        rng r = {7};
        test_mirror_completion(&r);
    }
    test_pca();
    test_frames();
    return check_done("test_frame_fit");
}
