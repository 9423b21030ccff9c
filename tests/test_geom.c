/* Tests for pipeline/geom.c: vectors, matrices, quaternions, rigid
 * transforms, symmetric eigen-decomposition, Euler angles (thesis eq.
 * 3.36-3.39) and angular distance (eq. 3.40). Random cases come from a
 * seeded splitmix64, so every run checks the same numbers. */
#include "check.h"
#include "geom.h"

#include <float.h>
#include <math.h>
#include <string.h>

static const double PI = 3.14159265358979323846264338327950288;

/* ---------------------------------------------------------------- helpers */

typedef struct { unsigned long long s; } rng;

static unsigned long long splitmix64(rng *r)
{
    unsigned long long z = (r->s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static double rnd_u01(rng *r) { return (double)(splitmix64(r) >> 11) * 0x1.0p-53; }
static double rnd_range(rng *r, double a, double b) { return a + (b - a) * rnd_u01(r); }

static double rnd_gauss(rng *r)
{
    double u = rnd_u01(r), v = rnd_u01(r);
    return sqrt(-2.0 * log(1.0 - u)) * cos(2.0 * PI * v);
}

static vec3 rnd_unit(rng *r)
{
    for (;;) {
        vec3 v = vec3_make(rnd_gauss(r), rnd_gauss(r), rnd_gauss(r));
        double n = sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
        if (n > 1e-3)
            return vec3_make(v.x / n, v.y / n, v.z / n);
    }
}

/* Uniform random unit quaternion (normalised 4-D Gaussian), either sign. */
static quat rnd_quat(rng *r)
{
    for (;;) {
        quat q = {rnd_gauss(r), rnd_gauss(r), rnd_gauss(r), rnd_gauss(r)};
        double n = sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
        if (n > 1e-3) {
            quat u = {q.w / n, q.x / n, q.y / n, q.z / n};
            return u;
        }
    }
}

static mat3 rnd_rot(rng *r) { return quat_to_mat3(rnd_quat(r)); }

static mat3 rnd_sym(rng *r, double scale)
{
    mat3 a;
    for (int i = 0; i < 3; i++)
        for (int j = i; j < 3; j++)
            a.m[i][j] = a.m[j][i] = scale * rnd_range(r, -1.0, 1.0);
    return a;
}

static double mat3_maxdiff(mat3 a, mat3 b)
{
    double e = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            e = fmax(e, fabs(a.m[i][j] - b.m[i][j]));
    return e;
}

static double xform_maxdiff(xform a, xform b)
{
    double e = 0.0;
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            e = fmax(e, fabs(a.m[i][j] - b.m[i][j]));
    return e;
}

static double frob(mat3 a)
{
    double s = 0.0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            s += a.m[i][j] * a.m[i][j];
    return sqrt(s);
}

static mat3 mat3_sub(mat3 a, mat3 b)
{
    mat3 r;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            r.m[i][j] = a.m[i][j] - b.m[i][j];
    return r;
}

static mat3 mat3_diag(double a, double b, double c)
{
    mat3 r = {{{a, 0, 0}, {0, b, 0}, {0, 0, c}}};
    return r;
}

/* |a - b| as angles, modulo 2 pi. */
static double angle_diff(double a, double b) { return fabs(remainder(a - b, 2.0 * PI)); }

static double vdiff(vec3 a, vec3 b)
{
    return fmax(fabs(a.x - b.x), fmax(fabs(a.y - b.y), fabs(a.z - b.z)));
}

static double qdiff(quat a, quat b)
{
    return fmax(fmax(fabs(a.w - b.w), fabs(a.x - b.x)), fmax(fabs(a.y - b.y), fabs(a.z - b.z)));
}

static quat qneg(quat q)
{
    quat r = {-q.w, -q.x, -q.y, -q.z};
    return r;
}

static double qnorm(quat q) { return sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z); }

/* The thesis's formula, eq. 3.40, for comparison where acos is accurate. */
static double angdist_acos(mat3 r1, mat3 r2)
{
    mat3 q = mat3_mul(mat3_transpose(r1), r2);
    double c = 0.5 * (q.m[0][0] + q.m[1][1] + q.m[2][2] - 1.0);
    return acos(fmax(-1.0, fmin(1.0, c)));
}

/* Orthogonal polar factor by Newton's iteration X <- (X + X^-T)/2, an
 * independent reference for mat3_orthonormalize when det > 0. */
static mat3 polar_newton(mat3 x)
{
    for (int it = 0; it < 100; it++) {
        double (*m)[3] = x.m;
        double d = mat3_det(x);
        mat3 cof = {{{m[1][1] * m[2][2] - m[1][2] * m[2][1], m[1][2] * m[2][0] - m[1][0] * m[2][2],
                      m[1][0] * m[2][1] - m[1][1] * m[2][0]},
                     {m[0][2] * m[2][1] - m[0][1] * m[2][2], m[0][0] * m[2][2] - m[0][2] * m[2][0],
                      m[0][1] * m[2][0] - m[0][0] * m[2][1]},
                     {m[0][1] * m[1][2] - m[0][2] * m[1][1], m[0][2] * m[1][0] - m[0][0] * m[1][2],
                      m[0][0] * m[1][1] - m[0][1] * m[1][0]}}};   /* X^-T = cof / det */
        mat3 nx;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                nx.m[i][j] = 0.5 * (m[i][j] + cof.m[i][j] / d);
        double ch = mat3_maxdiff(nx, x);
        x = nx;
        if (ch < 1e-16)
            break;
    }
    return x;
}

/* ---------------------------------------------------------------- vec3 */

static void test_vec3(void)
{
    vec3 a = vec3_make(1, 2, 3), b = vec3_make(-4, 5, 0.5);
    CHECK(a.x == 1 && a.y == 2 && a.z == 3);
    CHECK(vdiff(vec3_add(a, b), vec3_make(-3, 7, 3.5)) == 0.0);
    CHECK(vdiff(vec3_sub(a, b), vec3_make(5, -3, 2.5)) == 0.0);
    CHECK(vdiff(vec3_scale(a, -2), vec3_make(-2, -4, -6)) == 0.0);
    CHECK(vdiff(vec3_axpy(2, a, b), vec3_make(-2, 9, 6.5)) == 0.0);
    CHECK_NEAR(vec3_dot(a, b), -4 + 10 + 1.5, 0.0);
    /* right-handed: x cross y = z, and a x b by hand */
    CHECK(vdiff(vec3_cross(vec3_make(1, 0, 0), vec3_make(0, 1, 0)), vec3_make(0, 0, 1)) == 0.0);
    CHECK(vdiff(vec3_cross(a, b), vec3_make(2 * 0.5 - 3 * 5, 3 * -4 - 1 * 0.5, 1 * 5 - 2 * -4)) == 0.0);
    CHECK_NEAR(vec3_dot(vec3_cross(a, b), a), 0.0, 1e-14);
    CHECK_NEAR(vec3_norm(vec3_make(3, 4, 12)), 13.0, 0.0);
    CHECK_NEAR(vec3_norm(vec3_make(3e200, -4e200, 0)) / 5e200, 1.0, 1e-15);   /* no overflow */
    CHECK_NEAR(vec3_norm(vec3_make(0, 3e-200, 4e-200)) / 5e-200, 1.0, 1e-15); /* no underflow */
    CHECK_NEAR(vec3_dist(a, b), sqrt(25.0 + 9.0 + 6.25), 1e-15);
    /* the segment from (0,0,0) to (2,0,0): beside its middle, beyond either end, a point segment */
    vec3 s0 = vec3_make(0, 0, 0), s1 = vec3_make(2, 0, 0);
    CHECK_NEAR(vec3_segment_dist(vec3_make(1.5, 3, 4), s0, s1), 5.0, 1e-15);
    CHECK_NEAR(vec3_segment_dist(vec3_make(5, 4, 0), s0, s1), 5.0, 1e-15);
    CHECK_NEAR(vec3_segment_dist(vec3_make(-3, 0, 4), s0, s1), 5.0, 1e-15);
    CHECK_NEAR(vec3_segment_dist(vec3_make(3, 4, 0), s0, s0), 5.0, 1e-15);
    vec3 z = vec3_unit(vec3_make(0, 0, 0));
    CHECK(z.x == 0.0 && z.y == 0.0 && z.z == 0.0);
    CHECK(vdiff(vec3_unit(vec3_make(0, 0, -2)), vec3_make(0, 0, -1)) == 0.0);
    CHECK_NEAR(vec3_norm(vec3_unit(b)), 1.0, 1e-15);
    CHECK_NEAR(vec3_dot(vec3_unit(b), b), vec3_norm(b), 1e-14);
}

/* ---------------------------------------------------------------- mat3 */

static void test_mat3(void)
{
    mat3 a = {{{1, 2, 3}, {4, 5, 6}, {7, 8, 10}}};
    mat3 b = {{{2, 0, 1}, {-1, 3, 0}, {0, 1, -2}}};
    mat3 ab = {{{0, 9, -5}, {3, 21, -8}, {6, 34, -13}}};
    CHECK(mat3_maxdiff(mat3_mul(a, b), ab) == 0.0);
    CHECK(mat3_maxdiff(mat3_mul(mat3_identity(), a), a) == 0.0);
    CHECK(mat3_maxdiff(mat3_mul(a, mat3_identity()), a) == 0.0);
    mat3 at = mat3_transpose(a);
    CHECK(at.m[0][1] == 4 && at.m[1][0] == 2 && at.m[2][0] == 3 && at.m[0][2] == 7);
    CHECK_NEAR(mat3_det(a), -3.0, 1e-14);
    CHECK_NEAR(mat3_det(b), 2 * (-6) - 0 + 1 * (-1), 1e-14);
    CHECK(vdiff(mat3_apply(a, vec3_make(1, -1, 2)), vec3_make(5, 11, 19)) == 0.0);
    mat3 fr = mat3_from_rows(vec3_make(1, 2, 3), vec3_make(4, 5, 6), vec3_make(7, 8, 10));
    CHECK(mat3_maxdiff(fr, a) == 0.0);
    mat3 fc = mat3_from_cols(vec3_make(1, 4, 7), vec3_make(2, 5, 8), vec3_make(3, 6, 10));
    CHECK(mat3_maxdiff(fc, a) == 0.0);
    CHECK(vdiff(mat3_row(a, 1), vec3_make(4, 5, 6)) == 0.0);
    CHECK(vdiff(mat3_col(a, 2), vec3_make(3, 6, 10)) == 0.0);

    /* Right-handed elementary rotations: Rz maps x to y, Rx y to z, Ry z to x. */
    CHECK(vdiff(mat3_apply(mat3_rot_z(PI / 2), vec3_make(1, 0, 0)), vec3_make(0, 1, 0)) < 1e-15);
    CHECK(vdiff(mat3_apply(mat3_rot_x(PI / 2), vec3_make(0, 1, 0)), vec3_make(0, 0, 1)) < 1e-15);
    CHECK(vdiff(mat3_apply(mat3_rot_y(PI / 2), vec3_make(0, 0, 1)), vec3_make(1, 0, 0)) < 1e-15);
    /* axis_angle: non-unit axes, agreement with rot_x/y/z, zero axis */
    CHECK(mat3_maxdiff(mat3_axis_angle(vec3_make(2, 0, 0), 0.7), mat3_rot_x(0.7)) < 1e-15);
    CHECK(mat3_maxdiff(mat3_axis_angle(vec3_make(0, -3, 0), 0.7), mat3_rot_y(-0.7)) < 1e-15);
    CHECK(mat3_maxdiff(mat3_axis_angle(vec3_make(0, 0, 1e-3), -2.5), mat3_rot_z(-2.5)) < 1e-15);
    CHECK(mat3_maxdiff(mat3_axis_angle(vec3_make(0, 0, 0), 1.0), mat3_identity()) == 0.0);
    rng r = {12345};
    double emax = 0.0, fix = 0.0, perp = 0.0;
    for (int i = 0; i < 1000; i++) {
        vec3 n = vec3_scale(rnd_unit(&r), rnd_range(&r, 0.1, 10.0));
        double ang = rnd_range(&r, -2 * PI, 2 * PI);
        mat3 rr = mat3_axis_angle(n, ang);
        emax = fmax(emax, mat3_rotation_error(rr));
        fix = fmax(fix, vdiff(mat3_apply(rr, n), n) / vec3_norm(n));
        /* a vector perpendicular to the axis turns by exactly ang */
        vec3 u = vec3_unit(vec3_cross(n, rnd_unit(&r)));
        vec3 ru = mat3_apply(rr, u);
        double got = atan2(vec3_dot(vec3_cross(u, ru), vec3_unit(n)), vec3_dot(u, ru));
        perp = fmax(perp, angle_diff(got, ang));
    }
    CHECK_NEAR(emax, 0.0, 4e-15);
    CHECK_NEAR(fix, 0.0, 4e-15);
    CHECK_NEAR(perp, 0.0, 1e-14);

    /* rotation error */
    CHECK_NEAR(mat3_rotation_error(mat3_identity()), 0.0, 0.0);
    CHECK_NEAR(mat3_rotation_error(mat3_diag(1, 1, -1)), 2.0, 1e-15);             /* reflection */
    CHECK_NEAR(mat3_rotation_error(mat3_diag(1.01, 1.01, 1.01)), 1.01 * 1.01 * 1.01 - 1.0, 1e-14);
    mat3 sh = mat3_identity();
    sh.m[0][1] = 1e-3;                          /* shear: det 1 but R^T R - I = 1e-3, 1e-6 */
    CHECK_NEAR(mat3_rotation_error(sh), 1e-3, 1e-15);
}

/* ---------------------------------------------------------------- Euler */

static void test_euler(void)
{
    /* Convention (eq. 3.36): R = Rx(a) Ry(b) Rz(g), checked against the
     * closed form and against the reversed order. */
    double a = 0.3, b = -0.4, g = 1.1;
    euler_xyz e0 = {a, b, g};
    mat3 r0 = euler_to_mat3(e0);
    double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cg = cos(g), sg = sin(g);
    mat3 closed = {{{cb * cg, -cb * sg, sb},
                    {ca * sg + sa * sb * cg, ca * cg - sa * sb * sg, -sa * cb},
                    {sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb}}};
    CHECK(mat3_maxdiff(r0, closed) < 1e-15);
    CHECK(mat3_maxdiff(r0, mat3_mul(mat3_rot_x(a), mat3_mul(mat3_rot_y(b), mat3_rot_z(g)))) < 1e-15);
    CHECK(mat3_maxdiff(r0, mat3_mul(mat3_rot_z(g), mat3_mul(mat3_rot_y(b), mat3_rot_x(a)))) > 0.1);
    CHECK_NEAR(r0.m[0][2], sin(b), 1e-16);      /* R(1,3) = sin beta */
    euler_xyz ex = euler_from_mat3(mat3_rot_x(0.5));
    CHECK(fabs(ex.alpha - 0.5) < 1e-15 && fabs(ex.beta) < 1e-15 && fabs(ex.gamma) < 1e-15);
    ex = euler_from_mat3(mat3_rot_y(-0.5));
    CHECK(fabs(ex.alpha) < 1e-15 && fabs(ex.beta + 0.5) < 1e-15 && fabs(ex.gamma) < 1e-15);
    ex = euler_from_mat3(mat3_rot_z(2.5));
    CHECK(fabs(ex.alpha) < 1e-15 && fabs(ex.beta) < 1e-15 && fabs(ex.gamma - 2.5) < 1e-15);
    ex = euler_from_mat3(r0);
    CHECK(fabs(ex.alpha - a) < 1e-14 && fabs(ex.beta - b) < 1e-14 && fabs(ex.gamma - g) < 1e-14);

    /* matrix -> angles -> matrix over random rotations */
    rng r = {2024};
    double mat_err = 0.0, range_bad = 0.0;
    for (int i = 0; i < 20000; i++) {
        mat3 rr = rnd_rot(&r);
        euler_xyz e = euler_from_mat3(rr);
        mat_err = fmax(mat_err, mat3_maxdiff(euler_to_mat3(e), rr));
        if (!(fabs(e.beta) <= PI / 2 && fabs(e.alpha) <= PI && fabs(e.gamma) <= PI))
            range_bad += 1.0;
    }
    CHECK_NEAR(mat_err, 0.0, 1e-12);
    CHECK_NEAR(range_bad, 0.0, 0.0);

    /* angles -> matrix -> angles: the extraction is conditioned like
     * 1/cos(beta), so the tolerance scales with it */
    double ang_err = 0.0;
    for (int i = 0; i < 20000; i++) {
        euler_xyz e = {rnd_range(&r, -PI, PI), rnd_range(&r, -PI / 2, PI / 2), rnd_range(&r, -PI, PI)};
        euler_xyz f = euler_from_mat3(euler_to_mat3(e));
        double c = cos(e.beta);
        double err = fmax(angle_diff(f.alpha, e.alpha), fmax(fabs(f.beta - e.beta), angle_diff(f.gamma, e.gamma)));
        ang_err = fmax(ang_err, err * c);
    }
    CHECK_NEAR(ang_err, 0.0, 1e-14);

    /* gimbal cases, eq. 3.38-3.39: beta = +-pi/2, alpha = 0, gamma carries
     * alpha + gamma (beta = +pi/2) or gamma - alpha (beta = -pi/2) */
    const double as[] = {0.0, 0.4, -1.3, 2.9, PI};
    const double gs[] = {0.0, -0.7, 1.9, -3.0};
    for (int i = 0; i < 5; i++)
        for (int j = 0; j < 4; j++)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                euler_xyz e = {as[i], sgn * PI / 2, gs[j]};
                mat3 rr = euler_to_mat3(e);
                euler_xyz f = euler_from_mat3(rr);
                CHECK_NEAR(f.beta, sgn * PI / 2, 1e-12);
                CHECK(f.alpha == 0.0);
                double want = sgn > 0 ? as[i] + gs[j] : gs[j] - as[i];
                CHECK_NEAR(angle_diff(f.gamma, want), 0.0, 1e-12);
                CHECK_NEAR(mat3_maxdiff(euler_to_mat3(f), rr), 0.0, 1e-12);
            }
    /* exact R(1,3) = +1 and -1 */
    {
        double phi = 0.8, s = sin(phi), c = cos(phi);
        mat3 up = mat3_from_rows(vec3_make(0, 0, 1), vec3_make(s, c, 0), vec3_make(-c, s, 0));
        euler_xyz f = euler_from_mat3(up);
        CHECK(f.alpha == 0.0);
        CHECK_NEAR(f.beta, PI / 2, 1e-15);
        CHECK_NEAR(f.gamma, phi, 1e-15);
        CHECK_NEAR(mat3_maxdiff(euler_to_mat3(f), up), 0.0, 1e-15);
        mat3 dn = mat3_from_rows(vec3_make(0, 0, -1), vec3_make(s, c, 0), vec3_make(c, -s, 0));
        f = euler_from_mat3(dn);
        CHECK(f.alpha == 0.0);
        CHECK_NEAR(f.beta, -PI / 2, 1e-15);
        CHECK_NEAR(f.gamma, phi, 1e-15);
        CHECK_NEAR(mat3_maxdiff(euler_to_mat3(f), dn), 0.0, 1e-15);
    }
    /* close to the gimbal lock the matrix must still be reproduced */
    const double ds[] = {1e-3, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14, 1e-15, 1e-16};
    double near_err = 0.0, near_beta = 0.0;
    for (int i = 0; i < 8; i++)
        for (int k = 0; k < 20; k++)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                euler_xyz e = {rnd_range(&r, -PI, PI), sgn * (PI / 2 - ds[i]), rnd_range(&r, -PI, PI)};
                mat3 rr = euler_to_mat3(e);
                euler_xyz f = euler_from_mat3(rr);
                near_err = fmax(near_err, mat3_maxdiff(euler_to_mat3(f), rr));
                near_beta = fmax(near_beta, fabs(f.beta - e.beta));
                /* the same rotation with absolute round-off in every entry
                 * (via a quaternion): entries ~cos(beta) lose their digits */
                mat3 rn = quat_to_mat3(quat_from_mat3(rr));
                f = euler_from_mat3(rn);
                near_err = fmax(near_err, mat3_maxdiff(euler_to_mat3(f), rn));
            }
    CHECK_NEAR(near_err, 0.0, 1e-12);
    CHECK_NEAR(near_beta, 0.0, 1e-12);
}

/* ------------------------------------------------------- angular distance */

static void test_angdist(void)
{
    rng r = {777};
    CHECK(rot_angdist(mat3_identity(), mat3_identity()) == 0.0);
    mat3 r1 = rnd_rot(&r);
    CHECK_NEAR(rot_angdist(r1, r1), 0.0, 1e-15);
    CHECK_NEAR(rot_angdist(mat3_identity(), mat3_rot_z(0.5)), 0.5, 1e-15);
    CHECK_NEAR(rot_angdist(mat3_identity(), mat3_rot_x(-0.5)), 0.5, 1e-15);   /* >= 0 */
    CHECK_NEAR(rot_angdist(mat3_identity(), mat3_rot_y(1.5 * PI)), 0.5 * PI, 1e-15);  /* <= pi */
    CHECK_NEAR(rot_angdist(mat3_rot_z(0.2), mat3_rot_z(0.9)), 0.7, 1e-15);

    /* generic angles: equals the constructed angle and eq. 3.40 literally */
    double err_true = 0.0, err_acos = 0.0, err_sym = 0.0, err_inv = 0.0;
    for (int i = 0; i < 5000; i++) {
        mat3 a = rnd_rot(&r), s = rnd_rot(&r);
        double th = rnd_range(&r, 0.01, PI - 0.01);
        mat3 b = mat3_mul(a, mat3_axis_angle(rnd_unit(&r), th));
        double d = rot_angdist(a, b);
        err_true = fmax(err_true, fabs(d - th));
        err_acos = fmax(err_acos, fabs(d - angdist_acos(a, b)));
        err_sym = fmax(err_sym, fabs(d - rot_angdist(b, a)));
        err_inv = fmax(err_inv, fabs(d - rot_angdist(mat3_mul(s, a), mat3_mul(s, b))));
    }
    CHECK_NEAR(err_true, 0.0, 1e-12);
    CHECK_NEAR(err_acos, 0.0, 1e-9);
    CHECK_NEAR(err_sym, 0.0, 1e-13);
    CHECK_NEAR(err_inv, 0.0, 1e-13);

    /* near 0: relative 1e-12 where R1^T R2 is exact (R1 = I or a signed
     * permutation), absolute 1e-14 for a generic R1 (the product R1 Rth
     * itself is only known to round-off). acos((tr-1)/2) is off by ~1e-9 at
     * 1e-7 rad. */
    mat3 perm = mat3_from_rows(vec3_make(0, -1, 0), vec3_make(0, 0, 1), vec3_make(-1, 0, 0));
    CHECK_NEAR(mat3_det(perm), 1.0, 0.0);
    const double small[] = {1e-7, 3e-7, 1e-6, 1e-5, 1e-4, 1e-3};
    double rel0 = 0.0, relp = 0.0, abs0 = 0.0;
    for (int i = 0; i < 6; i++)
        for (int k = 0; k < 50; k++) {
            double th = small[i] * rnd_range(&r, 1.0, 2.0);
            mat3 rt = mat3_axis_angle(rnd_unit(&r), th);
            rel0 = fmax(rel0, fabs(rot_angdist(mat3_identity(), rt) - th) / th);
            relp = fmax(relp, fabs(rot_angdist(perm, mat3_mul(perm, rt)) - th) / th);
            mat3 a = rnd_rot(&r);
            abs0 = fmax(abs0, fabs(rot_angdist(a, mat3_mul(a, rt)) - th));
        }
    CHECK_NEAR(rel0, 0.0, 1e-12);
    CHECK_NEAR(relp, 0.0, 1e-12);
    CHECK_NEAR(abs0, 0.0, 1e-14);

    /* near pi (acos is off by ~1e-10 at pi - 1e-6) */
    const double gap[] = {1e-3, 1e-6, 1e-8, 1e-10, 0.0};
    double errpi = 0.0, errpi_g = 0.0;
    for (int i = 0; i < 5; i++)
        for (int k = 0; k < 50; k++) {
            double th = PI - gap[i];
            mat3 rt = mat3_axis_angle(rnd_unit(&r), th);
            errpi = fmax(errpi, fabs(rot_angdist(mat3_identity(), rt) - th));
            mat3 a = rnd_rot(&r);
            errpi_g = fmax(errpi_g, fabs(rot_angdist(a, mat3_mul(a, rt)) - th));
        }
    CHECK_NEAR(errpi, 0.0, 1e-12);
    CHECK_NEAR(errpi_g, 0.0, 1e-12);
    /* exact half turn */
    CHECK_NEAR(rot_angdist(mat3_identity(), mat3_diag(1, -1, -1)), PI, 0.0);
    CHECK_NEAR(rot_angdist(mat3_diag(-1, 1, -1), mat3_diag(1, -1, -1)), PI, 0.0);

    /* always in [0, pi] for random pairs */
    int out = 0;
    for (int i = 0; i < 5000; i++) {
        double d = rot_angdist(rnd_rot(&r), rnd_rot(&r));
        if (!(d >= 0.0 && d <= PI))
            out++;
    }
    CHECK(out == 0);
}

/* ------------------------------------------------------------ eigen */

/* Worst of: residual |A v - l v| / |A|, V^T V - I, det V - 1, values not
 * descending (as 1), reconstruction V diag V^T - A relative to |A|. */
static double eigen_quality(mat3 a, double vals[3], mat3 *vecs_out)
{
    double v[3];
    mat3 vecs;
    mat3_sym_eigen(a, v, &vecs);
    double na = frob(a), worst = 0.0;
    if (na == 0.0)
        na = 1.0;
    for (int j = 0; j < 3; j++) {
        vec3 x = mat3_col(vecs, j);
        worst = fmax(worst, vec3_norm(vec3_sub(mat3_apply(a, x), vec3_scale(x, v[j]))) / na);
    }
    worst = fmax(worst, mat3_maxdiff(mat3_mul(mat3_transpose(vecs), vecs), mat3_identity()));
    worst = fmax(worst, fabs(mat3_det(vecs) - 1.0));
    if (!(v[0] >= v[1] && v[1] >= v[2]))
        worst = fmax(worst, 1.0);
    mat3 rec = mat3_mul(vecs, mat3_mul(mat3_diag(v[0], v[1], v[2]), mat3_transpose(vecs)));
    worst = fmax(worst, mat3_maxdiff(rec, a) / na);
    if (vals)
        memcpy(vals, v, sizeof v);
    if (vecs_out)
        *vecs_out = vecs;
    return worst;
}

static void test_eigen(void)
{
    rng r = {99};
    double worst = 0.0;
    const double scales[] = {1.0, 1e6, 1e-6};
    for (int s = 0; s < 3; s++)
        for (int i = 0; i < 3000; i++)
            worst = fmax(worst, eigen_quality(rnd_sym(&r, scales[s]), NULL, NULL));
    CHECK_NEAR(worst, 0.0, 1e-12);

    /* known spectrum in a random basis (with repeats and near-repeats) */
    double werr = 0.0;
    worst = 0.0;
    for (int i = 0; i < 3000; i++) {
        double l[3];
        int kind = i % 4;
        for (int k = 0; k < 3; k++)
            l[k] = rnd_range(&r, -5.0, 5.0);
        if (kind == 1)
            l[2] = l[1];                          /* double eigenvalue */
        else if (kind == 2)
            l[2] = l[1] = l[0];                   /* triple */
        else if (kind == 3)
            l[2] = l[1] * (1.0 + 1e-9);           /* nearly double */
        for (int p = 0; p < 2; p++)                /* sort descending */
            for (int q = p + 1; q < 3; q++)
                if (l[q] > l[p]) {
                    double t = l[p];
                    l[p] = l[q];
                    l[q] = t;
                }
        mat3 q = rnd_rot(&r);
        mat3 a = mat3_mul(q, mat3_mul(mat3_diag(l[0], l[1], l[2]), mat3_transpose(q)));
        double v[3];
        worst = fmax(worst, eigen_quality(a, v, NULL));
        double lm = fmax(fabs(l[0]), fabs(l[2]));
        for (int k = 0; k < 3; k++)
            werr = fmax(werr, fabs(v[k] - l[k]) / lm);
    }
    CHECK_NEAR(worst, 0.0, 1e-12);
    CHECK_NEAR(werr, 0.0, 1e-13);

    /* degenerate and special matrices */
    double v[3];
    mat3 vecs;
    CHECK_NEAR(eigen_quality(mat3_diag(1, 1, 2), v, &vecs), 0.0, 1e-15);
    CHECK(v[0] == 2.0 && v[1] == 1.0 && v[2] == 1.0);
    CHECK_NEAR(fabs(vecs.m[2][0]), 1.0, 1e-15);           /* first vector is +-z */
    CHECK_NEAR(eigen_quality(mat3_identity(), v, &vecs), 0.0, 1e-15);
    CHECK(v[0] == 1.0 && v[1] == 1.0 && v[2] == 1.0);
    CHECK_NEAR(eigen_quality(mat3_diag(-3, 0, 5), v, &vecs), 0.0, 1e-15);
    CHECK(v[0] == 5.0 && v[1] == 0.0 && v[2] == -3.0);
    CHECK_NEAR(fabs(vecs.m[2][0]) + fabs(vecs.m[1][1]) + fabs(vecs.m[0][2]), 3.0, 1e-15);
    CHECK_NEAR(eigen_quality(mat3_diag(0, 0, 0), v, &vecs), 0.0, 0.0);
    CHECK(v[0] == 0.0 && v[1] == 0.0 && v[2] == 0.0);
    {   /* rank 1: u u^T has eigenvalues |u|^2, 0, 0 and first vector +-u/|u| */
        vec3 u = vec3_make(1, 2, 3);
        mat3 a = mat3_from_rows(vec3_scale(u, u.x), vec3_scale(u, u.y), vec3_scale(u, u.z));
        CHECK_NEAR(eigen_quality(a, v, &vecs), 0.0, 1e-15);
        CHECK_NEAR(v[0], 14.0, 1e-13);
        CHECK_NEAR(v[1], 0.0, 1e-13);
        CHECK_NEAR(v[2], 0.0, 1e-13);
        CHECK_NEAR(fabs(vec3_dot(mat3_col(vecs, 0), vec3_unit(u))), 1.0, 1e-15);
    }
    {   /* rank 1 in a random direction, and a tiny eigenvalue next to big ones */
        vec3 u = vec3_scale(rnd_unit(&r), 3.0);
        mat3 a = mat3_from_rows(vec3_scale(u, u.x), vec3_scale(u, u.y), vec3_scale(u, u.z));
        CHECK_NEAR(eigen_quality(a, v, &vecs), 0.0, 1e-14);
        CHECK_NEAR(v[0], 9.0, 1e-13);
        CHECK_NEAR(fabs(vec3_dot(mat3_col(vecs, 0), vec3_unit(u))), 1.0, 1e-14);
        mat3 q = rnd_rot(&r);
        mat3 b = mat3_mul(q, mat3_mul(mat3_diag(1e8, 1.0, 1e-8), mat3_transpose(q)));
        CHECK_NEAR(eigen_quality(b, v, &vecs), 0.0, 1e-12);
        CHECK_NEAR(v[0] / 1e8, 1.0, 1e-14);
    }
    {   /* the lower triangle is what a caller passes too: nonsymmetric input
         * is treated as its symmetric part */
        mat3 a = {{{2, 1, 0}, {1, 2, 0}, {0, 0, 1}}};
        CHECK_NEAR(eigen_quality(a, v, &vecs), 0.0, 1e-15);
        CHECK_NEAR(v[0], 3.0, 1e-15);
        CHECK_NEAR(v[1], 1.0, 1e-15);
        CHECK_NEAR(v[2], 1.0, 1e-15);
    }
}

/* ---------------------------------------------------------------- quat */

static void test_quat(void)
{
    rng r = {4242};
    quat id = quat_identity();
    CHECK(id.w == 1.0 && id.x == 0.0 && id.y == 0.0 && id.z == 0.0);
    CHECK(mat3_maxdiff(quat_to_mat3(id), mat3_identity()) == 0.0);
    /* known value: quarter turn about z */
    quat qz = quat_from_mat3(mat3_rot_z(PI / 2));
    quat want = {sqrt(0.5), 0, 0, sqrt(0.5)};
    CHECK_NEAR(qdiff(qz, want), 0.0, 1e-15);
    CHECK_NEAR(qdiff(quat_from_axis_angle(vec3_make(0, 0, 5), PI / 2), want), 0.0, 1e-15);
    CHECK(mat3_maxdiff(quat_to_mat3(quat_from_axis_angle(vec3_make(0, 0, 0), 1.0)), mat3_identity()) == 0.0);
    /* normalize */
    quat big = {3, 0, 4, 0};
    CHECK_NEAR(qdiff(quat_normalize(big), (quat){0.6, 0, 0.8, 0}), 0.0, 1e-16);
    CHECK(qdiff(quat_normalize((quat){0, 0, 0, 0}), id) == 0.0);
    CHECK_NEAR(qnorm(quat_normalize((quat){1e-300, -2e-300, 0, 3e-300})), 1.0, 1e-15);

    double e_mul = 0.0, e_conj = 0.0, e_aa = 0.0, e_rot = 0.0, e_qrq = 0.0, e_rqr = 0.0;
    double e_norm = 0.0, e_nonunit = 0.0;
    int neg_w = 0;
    for (int i = 0; i < 5000; i++) {
        quat a = rnd_quat(&r), b = rnd_quat(&r);
        e_mul = fmax(e_mul, mat3_maxdiff(quat_to_mat3(quat_mul(a, b)),
                                         mat3_mul(quat_to_mat3(a), quat_to_mat3(b))));
        e_conj = fmax(e_conj, qdiff(quat_mul(a, quat_conj(a)), id));
        vec3 n = rnd_unit(&r);
        double th = rnd_range(&r, -2 * PI, 2 * PI);
        e_aa = fmax(e_aa, mat3_maxdiff(quat_to_mat3(quat_from_axis_angle(n, th)), mat3_axis_angle(n, th)));
        vec3 v = vec3_make(rnd_gauss(&r), rnd_gauss(&r), rnd_gauss(&r));
        e_rot = fmax(e_rot, vdiff(quat_rotate(a, v), mat3_apply(quat_to_mat3(a), v)));
        /* q -> R -> q, up to the sign fixed by w >= 0 */
        quat c = quat_from_mat3(quat_to_mat3(a));
        if (c.w < 0.0)
            neg_w++;
        e_norm = fmax(e_norm, fabs(qnorm(c) - 1.0));
        e_qrq = fmax(e_qrq, fmin(qdiff(c, a), qdiff(c, qneg(a))));
        if (fabs(a.w) > 1e-3)
            e_qrq = fmax(e_qrq, qdiff(c, a.w > 0 ? a : qneg(a)));
        /* R -> q -> R */
        mat3 rr = rnd_rot(&r);
        e_rqr = fmax(e_rqr, mat3_maxdiff(quat_to_mat3(quat_from_mat3(rr)), rr));
        /* quat_to_mat3 of a non-unit quaternion is still that rotation */
        quat s = {3 * a.w, 3 * a.x, 3 * a.y, 3 * a.z};
        e_nonunit = fmax(e_nonunit, mat3_maxdiff(quat_to_mat3(s), quat_to_mat3(a)));
    }
    CHECK_NEAR(e_mul, 0.0, 1e-14);
    CHECK_NEAR(e_conj, 0.0, 4e-15);
    CHECK_NEAR(e_aa, 0.0, 4e-15);
    CHECK_NEAR(e_rot, 0.0, 1e-14);
    CHECK_NEAR(e_qrq, 0.0, 4e-15);
    CHECK_NEAR(e_rqr, 0.0, 4e-15);
    CHECK_NEAR(e_norm, 0.0, 4e-15);
    CHECK_NEAR(e_nonunit, 0.0, 4e-15);
    CHECK(neg_w == 0);

    /* every branch of Shepperd's method: w, x, y, z largest */
    const vec3 axes[] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}, {-1, 2, -0.5}};
    const double angs[] = {0.0, 1e-8, 0.5, 2.0, PI - 0.01, PI - 1e-9, PI};
    double e_br = 0.0;
    for (int i = 0; i < 5; i++)
        for (int k = 0; k < 7; k++) {
            quat q = quat_from_axis_angle(axes[i], angs[k]);     /* w >= 0 */
            quat c = quat_from_mat3(mat3_axis_angle(axes[i], angs[k]));
            e_br = fmax(e_br, fmin(qdiff(c, q), qdiff(c, qneg(q))));
            if (c.w < 0.0)
                neg_w++;
        }
    CHECK_NEAR(e_br, 0.0, 1e-15);
    CHECK(neg_w == 0);
    /* exact half turns */
    CHECK(qdiff(quat_from_mat3(mat3_diag(1, -1, -1)), (quat){0, 1, 0, 0}) == 0.0);
    CHECK(qdiff(quat_from_mat3(mat3_diag(-1, 1, -1)), (quat){0, 0, 1, 0}) == 0.0);
    CHECK(qdiff(quat_from_mat3(mat3_diag(-1, -1, 1)), (quat){0, 0, 0, 1}) == 0.0);
    /* slightly non-orthogonal input still gives a unit quaternion */
    mat3 rr = rnd_rot(&r);
    rr.m[0][1] += 1e-6;
    CHECK_NEAR(qnorm(quat_from_mat3(rr)), 1.0, 1e-15);
}

/* ------------------------------------------------------ orthonormalize */

static void test_orthonormalize(void)
{
    rng r = {31337};
    double e_fix = 0.0, e_polar = 0.0, e_newton = 0.0, e_rot = 0.0, e_neg = 0.0;
    for (int i = 0; i < 2000; i++) {
        mat3 rr = rnd_rot(&r);
        e_fix = fmax(e_fix, mat3_maxdiff(mat3_orthonormalize(rr), rr));
        /* R P with P symmetric positive definite: the answer is exactly R */
        double l0 = rnd_range(&r, 0.2, 3.0), l1 = rnd_range(&r, 0.2, 3.0), l2 = rnd_range(&r, 0.2, 3.0);
        mat3 q = rnd_rot(&r);
        mat3 p = mat3_mul(q, mat3_mul(mat3_diag(l0, l1, l2), mat3_transpose(q)));
        mat3 o = mat3_orthonormalize(mat3_mul(rr, p));
        e_polar = fmax(e_polar, mat3_maxdiff(o, rr));
        e_rot = fmax(e_rot, mat3_rotation_error(o));
        /* R P with det P < 0: the polar factor would be a reflection; the
         * nearest rotation is R (smallest singular direction flipped) */
        mat3 pn = mat3_mul(q, mat3_mul(mat3_diag(1.0, 0.9, -0.5), mat3_transpose(q)));
        mat3 on = mat3_orthonormalize(mat3_mul(rr, pn));
        e_neg = fmax(e_neg, mat3_maxdiff(on, rr));
        e_rot = fmax(e_rot, mat3_rotation_error(on));
        /* generic matrix with det > 0 against Newton's polar iteration */
        mat3 g = rr;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                g.m[a][b] += 0.3 * rnd_range(&r, -1.0, 1.0);
        if (mat3_det(g) > 0.1)
            e_newton = fmax(e_newton, mat3_maxdiff(mat3_orthonormalize(g), polar_newton(g)));
    }
    CHECK_NEAR(e_fix, 0.0, 4e-15);
    CHECK_NEAR(e_polar, 0.0, 1e-12);
    CHECK_NEAR(e_neg, 0.0, 1e-12);
    CHECK_NEAR(e_newton, 0.0, 1e-12);
    CHECK_NEAR(e_rot, 0.0, 4e-15);

    /* round-off cleanup: result is a rotation and no other rotation nearby
     * is closer to the input */
    mat3 rr = rnd_rot(&r), a = rr;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            a.m[i][j] += 1e-8 * rnd_range(&r, -1.0, 1.0);
    mat3 o = mat3_orthonormalize(a);
    CHECK_NEAR(mat3_rotation_error(o), 0.0, 1e-15);
    CHECK(mat3_maxdiff(o, rr) < 3e-8);
    double d0 = frob(mat3_sub(o, a)), closer = 0.0;
    for (int k = 0; k < 200; k++) {
        mat3 alt = mat3_mul(o, mat3_axis_angle(rnd_unit(&r), 1e-6));
        closer = fmax(closer, d0 - frob(mat3_sub(alt, a)));
    }
    CHECK(closer <= 0.0);
    /* degenerate inputs still give rotations */
    CHECK_NEAR(mat3_rotation_error(mat3_orthonormalize(mat3_diag(0, 0, 0))), 0.0, 1e-15);
    CHECK_NEAR(mat3_rotation_error(mat3_orthonormalize(mat3_diag(1, 1, 0))), 0.0, 1e-15);
    CHECK_NEAR(mat3_maxdiff(mat3_orthonormalize(mat3_diag(2, 3, 0)), mat3_identity()), 0.0, 1e-15);
}

/* --------------------------------------------------------------- xform */

static void test_xform(void)
{
    rng r = {8};
    xform id = xform_identity();
    CHECK_NEAR(xform_rigid_error(id), 0.0, 0.0);
    mat3 rot = mat3_rot_z(0.3);
    vec3 t = vec3_make(10, -20, 30.5);
    xform a = xform_make(rot, t);
    CHECK(mat3_maxdiff(xform_rot(a), rot) == 0.0);
    CHECK(vdiff(xform_trans(a), t) == 0.0);
    CHECK(a.m[3][0] == 0.0 && a.m[3][1] == 0.0 && a.m[3][2] == 0.0 && a.m[3][3] == 1.0);
    CHECK(a.m[0][3] == 10 && a.m[1][3] == -20 && a.m[2][3] == 30.5 && a.m[1][0] == rot.m[1][0]);
    /* a*b applies b first */
    xform tx = xform_make(mat3_identity(), vec3_make(1, 0, 0));
    xform rz = xform_make(mat3_rot_z(PI / 2), vec3_make(0, 0, 0));
    CHECK(vdiff(xform_point(xform_mul(tx, rz), vec3_make(1, 0, 0)), vec3_make(1, 1, 0)) < 1e-15);
    CHECK(vdiff(xform_point(xform_mul(rz, tx), vec3_make(1, 0, 0)), vec3_make(0, 2, 0)) < 1e-15);
    CHECK(vdiff(xform_vector(tx, vec3_make(0, 0, 2)), vec3_make(0, 0, 2)) == 0.0);
    CHECK(vdiff(xform_point(tx, vec3_make(0, 0, 2)), vec3_make(1, 0, 2)) == 0.0);

    double e_inv = 0.0, e_inv2 = 0.0, e_comp = 0.0, e_back = 0.0, e_rig = 0.0, e_vec = 0.0;
    for (int i = 0; i < 2000; i++) {
        xform x = xform_make(rnd_rot(&r), vec3_make(rnd_range(&r, -100, 100), rnd_range(&r, -100, 100),
                                                   rnd_range(&r, -100, 100)));
        xform y = xform_make(rnd_rot(&r), vec3_make(rnd_range(&r, -100, 100), rnd_range(&r, -100, 100),
                                                   rnd_range(&r, -100, 100)));
        xform xi = xform_inverse(x);
        e_inv = fmax(e_inv, fmax(xform_maxdiff(xform_mul(x, xi), id), xform_maxdiff(xform_mul(xi, x), id)));
        e_inv2 = fmax(e_inv2, xform_maxdiff(xform_inverse(xi), x));
        vec3 p = vec3_make(rnd_range(&r, -50, 50), rnd_range(&r, -50, 50), rnd_range(&r, -50, 50));
        e_comp = fmax(e_comp, vdiff(xform_point(xform_mul(x, y), p), xform_point(x, xform_point(y, p))));
        e_back = fmax(e_back, vdiff(xform_point(xi, xform_point(x, p)), p));
        e_vec = fmax(e_vec, vdiff(xform_vector(x, p), mat3_apply(xform_rot(x), p)));
        e_rig = fmax(e_rig, xform_rigid_error(xform_mul(x, y)));
    }
    CHECK_NEAR(e_inv, 0.0, 1e-12);
    CHECK_NEAR(e_inv2, 0.0, 1e-12);
    CHECK_NEAR(e_comp, 0.0, 1e-12);
    CHECK_NEAR(e_back, 0.0, 1e-12);
    CHECK_NEAR(e_vec, 0.0, 1e-15);
    CHECK_NEAR(e_rig, 0.0, 1e-14);

    /* array layout: row-major, translation in elements 3, 7, 11 */
    double arr[16];
    xform_to_array(a, arr);
    CHECK(arr[3] == 10 && arr[7] == -20 && arr[11] == 30.5);
    CHECK(arr[12] == 0 && arr[13] == 0 && arr[14] == 0 && arr[15] == 1);
    CHECK(arr[1] == rot.m[0][1] && arr[4] == rot.m[1][0]);
    CHECK(xform_maxdiff(xform_from_array(arr), a) == 0.0);

    /* rigid error: last row and rotation part */
    xform b = a;
    b.m[3][0] = 0.25;
    CHECK_NEAR(xform_rigid_error(b), 0.25, 1e-15);
    b = a;
    b.m[3][3] = 1.5;
    CHECK_NEAR(xform_rigid_error(b), 0.5, 1e-15);
    b = xform_make(mat3_diag(1.01, 1.01, 1.01), t);
    CHECK_NEAR(xform_rigid_error(b), 1.01 * 1.01 * 1.01 - 1.0, 1e-14);
    b = xform_make(mat3_diag(1, -1, 1), t);
    CHECK_NEAR(xform_rigid_error(b), 2.0, 1e-15);
    CHECK_NEAR(xform_rigid_error(a), 0.0, 1e-15);
}

static void test_units(void)
{
    CHECK_NEAR(deg_from_rad(PI), 180.0, 1e-13);
    CHECK_NEAR(rad_from_deg(90.0), PI / 2, 1e-16);
    CHECK_NEAR(rad_from_deg(deg_from_rad(1.234)), 1.234, 1e-15);
    CHECK_NEAR(deg_from_rad(rot_angdist(mat3_identity(), mat3_rot_x(rad_from_deg(6.64)))), 6.64, 1e-12);
}

int main(void)
{
    test_vec3();
    test_mat3();
    test_euler();
    test_angdist();
    test_eigen();
    test_quat();
    test_orthonormalize();
    test_xform();
    test_units();
    return check_done("test_geom");
}
