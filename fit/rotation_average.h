/* Averages of rotations for the repeated pose estimation (SPEC §4, thesis
 * eq. 3.40-3.44): the geodesic L1 median R̄ = argmin Σ angdist(R̄, R_i)
 * (eq. 3.41) by Weiszfeld's algorithm on SO(3) (Hartley, Aftab and Trumpf,
 * "L1 rotation averaging using the Weiszfeld algorithm", CVPR 2011), the
 * chordal L2 mean, and the SO(3) exponential and logarithm they use. */
#ifndef SADDLE_ROTATION_AVERAGE_H
#define SADDLE_ROTATION_AVERAGE_H

#include <stddef.h>
#include "error.h"
#include "geom.h"

/* Rotation vector (unit axis times angle, angle in [0, pi]) of r, from its
 * quaternion so it is accurate near 0 and pi. */
vec3 rot_log(mat3 r);
/* The rotation of a rotation vector (Rodrigues). */
mat3 rot_exp(vec3 w);

/* Σ w_i angdist(m, r_i) (eq. 3.40, 3.41), w NULL for unit weights. */
double rotavg_cost(const mat3 *r, const double *w, size_t n, mat3 m);

/* Chordal L2 mean: the rotation nearest (Frobenius) to Σ w_i r_i. */
mat3 rotavg_chordal_mean(const mat3 *r, const double *w, size_t n);

typedef struct {
    int iterations;     /* Weiszfeld steps taken */
    int converged;      /* step below tolerance */
    double cost;        /* Σ angdist(R̄, R_i), radians */
} rotavg_info;

/* Geodesic L1 median (eq. 3.41) of n >= 1 rotations with optional positive
 * weights. Start: the input rotation of least cost (the medoid), so the
 * start is already robust to outliers; then Weiszfeld steps
 * R̄ <- exp(Σ w_i v_i/|v_i| / Σ w_i/|v_i|) R̄ with v_i = log(R_i R̄^T); an
 * input coinciding with R̄ (|v_i| < 1e-12) is handled as in Weiszfeld's
 * modified algorithm (it is the minimum unless the others pull harder than
 * its weight). A step that does not lower the cost is halved. SD_EDATA for
 * n = 0 or a weight that is not positive and finite. */
sd_status rotavg_l1_median(const mat3 *r, const double *w, size_t n, mat3 *out, rotavg_info *info,
                           sd_error *err);

#endif
