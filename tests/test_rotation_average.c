/* Rotation averaging (SPEC §4, thesis eq. 3.40-3.42; issue 4 acceptance 4):
 * the geodesic L1 median by Weiszfeld on SO(3) against a brute-force
 * minimiser (a global random search followed by a derivative-free pattern
 * search) on random rotation sets with outliers; exact cases (rotations
 * about one axis, where the median is the median angle); weights; the
 * SO(3) log/exp; Euler extraction at the gimbal cases. */
#include <math.h>
#include <stdio.h>

#include "check.h"
#include "geom.h"
#include "pose_rng.h"
#include "rotation_average.h"

#define PI 3.14159265358979323846

static mat3 random_rotation(pose_rng *g)
{
    /* uniform on SO(3): a normalised 4-D Gaussian quaternion (Box-Muller) */
    double q[4];
    for (int k = 0; k < 4; k += 2) {
        double u = pose_rng_uniform(g), v = pose_rng_uniform(g);
        double r = sqrt(-2.0 * log(1.0 - u));
        q[k] = r * cos(2 * PI * v);
        q[k + 1] = r * sin(2 * PI * v);
    }
    return quat_to_mat3(quat_normalize((quat){q[0], q[1], q[2], q[3]}));
}

static vec3 random_unit(pose_rng *g)
{
    double z = 2 * pose_rng_uniform(g) - 1, ph = 2 * PI * pose_rng_uniform(g), s = sqrt(1 - z * z);
    return vec3_make(s * cos(ph), s * sin(ph), z);
}

/* A rotation within `spread` radians of r0, in a random direction. */
static mat3 perturb(pose_rng *g, mat3 r0, double spread)
{
    double a = spread * pose_rng_uniform(g);
    return mat3_mul(rot_exp(vec3_scale(random_unit(g), a)), r0);
}

/* Brute force: the best of the inputs and of `nrand` uniform rotations, then
 * a compass search in the tangent space with the step halving from 0.25 rad
 * down to 1e-11 rad (26 directions: the cube's faces, edges and corners). */
static mat3 brute_median(const mat3 *r, const double *w, size_t n, pose_rng *g, int nrand)
{
    mat3 best = r[0];
    double bc = rotavg_cost(r, w, n, best);
    for (size_t i = 1; i < n; i++) {
        double c = rotavg_cost(r, w, n, r[i]);
        if (c < bc) {
            bc = c;
            best = r[i];
        }
    }
    for (int k = 0; k < nrand; k++) {
        mat3 m = random_rotation(g);
        double c = rotavg_cost(r, w, n, m);
        if (c < bc) {
            bc = c;
            best = m;
        }
    }
    for (double step = 0.25; step > 1e-11;) {
        int improved = 0;
        for (int dx = -1; dx <= 1; dx++)
            for (int dy = -1; dy <= 1; dy++)
                for (int dz = -1; dz <= 1; dz++) {
                    if (!dx && !dy && !dz)
                        continue;
                    vec3 d = vec3_scale(vec3_unit(vec3_make(dx, dy, dz)), step);
                    mat3 m = mat3_mul(rot_exp(d), best);
                    double c = rotavg_cost(r, w, n, m);
                    if (c < bc - 1e-15) {
                        bc = c;
                        best = m;
                        improved = 1;
                    }
                }
        if (!improved)
            step *= 0.5;
    }
    return best;
}

static void test_log_exp(pose_rng *g)
{
    double worst = 0, worst_pi = 0;
    for (int k = 0; k < 2000; k++) {
        mat3 r = random_rotation(g);
        vec3 w = rot_log(r);
        CHECK(vec3_norm(w) <= PI + 1e-12);
        worst = fmax(worst, rot_angdist(r, rot_exp(w)));
        /* near the identity and near pi */
        vec3 ax = random_unit(g);
        double small = 1e-9 * pose_rng_uniform(g), big = PI - 1e-7 * pose_rng_uniform(g);
        mat3 rs = rot_exp(vec3_scale(ax, small)), rb = rot_exp(vec3_scale(ax, big));
        worst = fmax(worst, vec3_norm(vec3_sub(rot_log(rs), vec3_scale(ax, small))));
        vec3 wb = rot_log(rb);
        /* at pi the axis sign is free */
        double e = fmin(vec3_norm(vec3_sub(wb, vec3_scale(ax, big))), vec3_norm(vec3_add(wb, vec3_scale(ax, big))));
        worst_pi = fmax(worst_pi, e);
    }
    printf("log/exp: round trip %.2g rad, near pi %.2g rad\n", worst, worst_pi);
    CHECK(worst < 1e-12);
    CHECK(worst_pi < 1e-6);
    CHECK(vec3_norm(rot_log(mat3_identity())) == 0.0);
}

/* Rotations about one axis within +-60 deg of r0: angdist is |a - a_i|, so
 * the L1 median is the rotation by the median angle (odd n), exactly. */
static void test_one_axis(pose_rng *g)
{
    double worst = 0;
    for (int trial = 0; trial < 50; trial++) {
        mat3 r0 = random_rotation(g);
        vec3 ax = random_unit(g);
        enum { N = 15 };
        mat3 r[N];
        double a[N];
        for (int i = 0; i < N; i++) {
            a[i] = (pose_rng_uniform(g) * 2 - 1) * PI / 3;
            r[i] = mat3_mul(rot_exp(vec3_scale(ax, a[i])), r0);
        }
        double s[N];
        for (int i = 0; i < N; i++)
            s[i] = a[i];
        for (int i = 0; i < N; i++)
            for (int j = i + 1; j < N; j++)
                if (s[j] < s[i]) {
                    double t = s[i];
                    s[i] = s[j];
                    s[j] = t;
                }
        mat3 want = mat3_mul(rot_exp(vec3_scale(ax, s[N / 2])), r0), got;
        rotavg_info info;
        CHECK(rotavg_l1_median(r, NULL, N, &got, &info, NULL) == SD_OK);
        worst = fmax(worst, rot_angdist(got, want));
    }
    printf("one axis: median angle reproduced to %.2g rad\n", worst);
    CHECK(worst < 1e-9);
}

static void test_random_sets(pose_rng *g)
{
    static const size_t sizes[] = {3, 5, 10, 25, 60, 100};
    static const double outlier_share[] = {0.0, 0.2, 0.4};
    double worst_cost = -INFINITY, worst_angle = 0, worst_shift = 0;
    int cases = 0, iters_max = 0;
    for (size_t si = 0; si < sizeof sizes / sizeof *sizes; si++)
        for (size_t oi = 0; oi < 3; oi++)
            for (int trial = 0; trial < 6; trial++) {
                size_t n = sizes[si];
                mat3 r[100];
                mat3 r0 = random_rotation(g);
                double spread = (5 + 20 * pose_rng_uniform(g)) * PI / 180;
                size_t nout = (size_t)floor(outlier_share[oi] * (double)n);
                for (size_t i = 0; i < n; i++)
                    r[i] = i < nout ? random_rotation(g) : perturb(g, r0, spread);
                mat3 m;
                rotavg_info info;
                CHECK(rotavg_l1_median(r, NULL, n, &m, &info, NULL) == SD_OK);
                CHECK(info.converged);
                iters_max = info.iterations > iters_max ? info.iterations : iters_max;
                mat3 b = brute_median(r, NULL, n, g, 3000);
                double cw = rotavg_cost(r, NULL, n, m), cb = rotavg_cost(r, NULL, n, b);
                /* Weiszfeld is at least as good as the brute force, and at the same place */
                worst_cost = fmax(worst_cost, (cw - cb) / (double)n);
                worst_angle = fmax(worst_angle, rot_angdist(m, b));
                /* robust: the outliers do not drag the median out of the cluster */
                if (outlier_share[oi] <= 0.2 && n >= 10)
                    worst_shift = fmax(worst_shift, rot_angdist(m, r0) / spread);
                cases++;
            }
    printf("random sets: %d cases, Weiszfeld cost - brute-force cost <= %.2g rad per rotation, "
           "median within %.2g rad of the brute-force minimiser, %d iterations at most; "
           "with <= 20%% outliers the median stays within %.2f spreads of the cluster centre\n",
           cases, worst_cost, worst_angle, iters_max, worst_shift);
    CHECK(worst_cost <= 1e-10);
    CHECK(worst_angle < 1e-5);
    CHECK(worst_shift < 1.0);
}

static void test_weights_and_edges(pose_rng *g)
{
    /* weight 2 == the rotation twice */
    mat3 r[7], rr[8];
    double w[7];
    mat3 r0 = random_rotation(g);
    for (int i = 0; i < 7; i++) {
        r[i] = perturb(g, r0, 0.5);
        rr[i] = r[i];
        w[i] = 1.0;
    }
    rr[7] = r[3];
    w[3] = 2.0;
    mat3 a, b;
    CHECK(rotavg_l1_median(r, w, 7, &a, NULL, NULL) == SD_OK);
    CHECK(rotavg_l1_median(rr, NULL, 8, &b, NULL, NULL) == SD_OK);
    CHECK_NEAR(rot_angdist(a, b), 0.0, 1e-8);

    /* one rotation: itself; two: a point of the geodesic between them */
    CHECK(rotavg_l1_median(r, NULL, 1, &a, NULL, NULL) == SD_OK);
    CHECK_NEAR(rot_angdist(a, r[0]), 0.0, 1e-12);
    CHECK(rotavg_l1_median(r, NULL, 2, &a, NULL, NULL) == SD_OK);
    CHECK_NEAR(rot_angdist(a, r[0]) + rot_angdist(a, r[1]), rot_angdist(r[0], r[1]), 1e-9);

    /* identical inputs */
    mat3 same[5] = {r0, r0, r0, r0, r0};
    CHECK(rotavg_l1_median(same, NULL, 5, &a, NULL, NULL) == SD_OK);
    CHECK_NEAR(rot_angdist(a, r0), 0.0, 1e-12);

    /* a majority at one rotation is the median whatever the others */
    mat3 maj[7] = {r0, r0, r0, r0, random_rotation(g), random_rotation(g), random_rotation(g)};
    CHECK(rotavg_l1_median(maj, NULL, 7, &a, NULL, NULL) == SD_OK);
    CHECK_NEAR(rot_angdist(a, r0), 0.0, 1e-9);

    /* errors */
    sd_error err;
    CHECK(rotavg_l1_median(r, NULL, 0, &a, NULL, &err) == SD_EDATA);
    w[0] = -1;
    CHECK(rotavg_l1_median(r, w, 7, &a, NULL, &err) == SD_EDATA);
    w[0] = NAN;
    CHECK(rotavg_l1_median(r, w, 7, &a, NULL, &err) == SD_EDATA);

    /* chordal mean of a symmetric pair about r0 is r0 */
    vec3 ax = random_unit(g);
    mat3 pair[2] = {mat3_mul(rot_exp(vec3_scale(ax, 0.3)), r0), mat3_mul(rot_exp(vec3_scale(ax, -0.3)), r0)};
    CHECK_NEAR(rot_angdist(rotavg_chordal_mean(pair, NULL, 2), r0), 0.0, 1e-12);
}

/* Euler angles R = Rx Ry Rz (eq. 3.36-3.39) at the gimbal cases R(1,3) = +-1. */
static void test_euler_gimbal(pose_rng *g)
{
    double worst = 0;
    for (int k = 0; k < 200; k++) {
        double s = k % 2 ? 1.0 : -1.0;
        euler_xyz e = {(2 * pose_rng_uniform(g) - 1) * PI, s * PI / 2, (2 * pose_rng_uniform(g) - 1) * PI};
        mat3 r = euler_to_mat3(e);
        euler_xyz x = euler_from_mat3(r);
        CHECK_NEAR(x.beta, s * PI / 2, 1e-7);
        CHECK(x.alpha == 0.0);
        worst = fmax(worst, rot_angdist(r, euler_to_mat3(x)));
    }
    printf("euler gimbal: beta = +-pi/2 reconstructed to %.2g rad\n", worst);
    CHECK(worst < 1e-9);
}

int main(void)
{
    pose_rng g;
    pose_rng_seed(&g, 20110101, 0);
    test_log_exp(&g);
    test_one_axis(&g);
    test_random_sets(&g);
    test_weights_and_edges(&g);
    test_euler_gimbal(&g);
    return check_done("test_rotation_average");
}
