/* The paraboloid frame of the trapezium's articular patch (SPEC §4, TZ
 * steps 2-3; thesis eq. 3.27-3.32).
 *
 * In a trial frame (origin o, axes x, y, z) the patch's local coordinates
 * are fitted by weighted least squares with the quadric of eq. 3.27,
 *     z = p_a x² + p_b xy + p_c y² + p_d x + p_e y + p_f      (eq. 3.28-3.29),
 * and the frame's 6-D pose is searched so that p_b = p_d = p_e = p_f = 0
 * (eq. 3.30-3.31). Those are four conditions on six unknowns: every point
 * of a curved patch, with the axis along its normal there, satisfies them
 * to second order, so eq. 3.30 alone leaves a 2-D family of solutions and
 * the thesis's answer was wherever its search stopped (near the patch
 * centroid). The pose is made unique by also asking for the best fit: of
 * the poses with p_b = p_d = p_e = p_f = 0, the one whose quadric fits the
 * patch best (least weighted residual). The search separates exactly:
 *   - the residual of the fit depends only on the direction of z (any
 *     translation or turn about z maps quadrics to quadrics), so the axis
 *     z_P is found by an NLopt search (BOBYQA) over two tilt angles of z,
 *     minimising the residual, and polished and checked by Newton steps;
 *   - given z_P, the remaining four degrees of freedom solve
 *     p_b = p_d = p_e = p_f = 0 in closed form: turn about z_P to the
 *     principal directions of the fitted quadric (p_b = 0), move the origin
 *     to its stationary point (p_d = p_e = 0) and onto it (p_f = 0).
 * A patch that is a paraboloid in some pose is recovered exactly.
 *
 * Quartic terms (option, --terms quartic; the default is eq. 3.27 alone): the fit is
 *     z = p_a x² + p_b xy + p_c y² + p_d x + p_e y + p_f
 *         + p_40 x⁴ + p_31 x³y + p_22 x²y² + p_13 xy³ + p_04 y⁴,
 * with no cubic terms, and the conditions and the best fit as above on
 * p_a..p_f. A circular profile (the phantom's, and a bone's, is not a
 * parabola) puts an x⁴ misfit into the quadric which, on a patch that is
 * lopsided about the vertex, tilts the axis (1.1 deg on the lopsided
 * circular saddle of test_frame_fit.c); the quartic terms take it up
 * (0.003 deg there), while a tilt of the axis shows as cubic terms that
 * nothing absorbs, so the axis stays determined. With them the residual is
 * no longer invariant under translation: for each trial axis the origin is
 * settled on the stationary point of the quadric part by fixed-point steps
 * (p_d = p_e = p_f = 0 to 1e-12). No symmetric window is then needed: its
 * fixed point contracted slowly (16-89 iterations) and so amplified the
 * surfaces' errors several times. On a small or flat patch where the
 * quartic terms are not determined the quadric alone is fitted, with a note.
 * On the phantom (8 seeds, with and without noise) the axes are 0.3-1.4 deg
 * from the truth (0.3-3.8 deg with the quadric in the symmetric window).
 *
 * How well the vertex is determined: only by the patch's third-order shape
 * (how its curvature changes across it), since to second order every
 * point of it looks like a vertex. The phantom's reference surfaces deviate
 * from the analytic saddle by 0.01-0.03 mm rms in a pattern correlated
 * over millimetres (terraces where the normal is near a grid axis), the
 * same on the raw, corrected and smoothed surfaces; on the analytic
 * surface sampled at the same vertices the fit is exact to 0.01 deg.
 * axis_sd_deg below is what independent noise would give; the real scatter
 * is larger. Along the concave direction a turn about its centre of
 * curvature (r + kappa from the TZ origin) changes the patch only at third
 * order, so there the origin is least determined: on the phantom (seeds
 * 1-9, with and without noise, --terms quartic --window off) it lies
 * -0.19 mm (SD 0.13) off on average. Dropping the 3 % of V_S that makes it
 * lopsided in that direction about the true vertex removes the bias (17 of
 * 18 origins within 0.3 mm); the same mirror window about the fitted vertex,
 * iterated to its fixed point, does not (13 of 18), nor does a robust
 * (biweight) reweighting (8-11 of 18). Completing V_S to be symmetric in
 * that direction (patch_mirror.h, frame.h) does: 18 of 18, mean 0.00 mm.
 *
 * Symmetric window (default; --window off: all of V_S): the automatic
 * selection V_S (SPEC §4 step 1) is where MC1 happens to be close, so it
 * is lopsided about the vertex;
 * with a surface that is not exactly a quadric (a circular arc, a real
 * bone) a lopsided patch biases the axis and the vertex. The weights of
 * the fit are therefore 1 on the part of V_S that is point-symmetric and
 * mirror-symmetric about the current frame's origin and axes (a vertex
 * counts only if its mirror images in x, in y and through the origin,
 * projected on the frame's xy-plane, also fall inside the outer boundary
 * of the patch), tapered linearly to 0 over `taper` mm inside that
 * region's edge, and the fit and the window are iterated to a fixed point.
 * Where that fails (the vertex lies near the patch's edge, so that the
 * window holds less than a tenth of V_S; the iteration does not settle;
 * the window's fit is no saddle though the whole patch's is) the fit on
 * all of V_S with weight 1 is kept and the reason is noted.
 *
 * Naming (SPEC §4 step 3): z_P points out of the bone (along the mean
 * normal of the patch); x_P is the convex direction (smaller coefficient,
 * p_a < 0), y_P = z_P × x_P; a saddle has p_a·p_c < 0; r = 1/(2|p_a|)
 * (eq. 3.32). */
#ifndef SADDLE_PARABOLOID_H
#define SADDLE_PARABOLOID_H

#include <stddef.h>
#include "articular.h"
#include "error.h"
#include "geom.h"

#define PARAB_TERMS 11    /* p_a..p_f and the five quartic terms */

typedef struct {
    int quartic;            /* 1: the quadric plus the five quartic terms; 0: eq. 3.27 as it is (default) */
    int window;             /* 1: symmetric window (default); 0: every vertex of V_S, weight 1 */
    double taper;           /* mm [2] */
    int max_iter;           /* window iterations [200] */
    double tol;             /* fixed point reached when the origin moves less than tol mm and the
                               axes turn less than tol rad in one iteration [1e-9] */
    double max_tilt;        /* bound of each axis search around its start, rad [0.6] */
} parab_params;

typedef struct {
    vec3 origin;            /* paraboloid origin (the vertex), mm */
    vec3 x, y, z;           /* x_P convex, y_P, z_P out of the bone */
    double q[6];            /* p_a, p_b, p_c, p_d, p_e, p_f in this frame (1/mm, 1/mm, 1/mm, 1, 1, mm) */
    double q4[5];           /* the quartic terms x⁴, x³y, x²y², xy³, y⁴ (1/mm³; 0 without them) */
    int quartic;            /* fitted with the quartic terms */
    int saddle;             /* p_a < 0 < p_c */
    double r;               /* 1/(2|p_a|), eq. 3.32 */
    double rss, rms;        /* weighted residual sum of squares (mm²) and sqrt(rss / sum w) */
    double wsum;            /* sum of the weights */
    size_t nweighted;       /* vertices with a positive weight */
    int degenerate;         /* a principal coefficient near 0: no unique stationary point */
    double vertex_inside_mm;/* distance of the vertex inside the patch's outer boundary (negative:
                               outside, the fit extrapolates), in the xy-plane; NAN if no boundary */
    /* convergence */
    int window_used;        /* the symmetric window was used (else all of V_S, weight 1) */
    char window_note[320];  /* why not, or other notes for the report (empty: none) */
    int iterations;         /* window iterations (0 without the window) */
    int converged;          /* the searches converged (the window's fixed point or its fallback) */
    double last_move_mm;    /* origin move of the last window iteration */
    double last_turn_rad;   /* axes turn of the last window iteration */
    double coef_residual;   /* max(|p_b|·L², |p_d|·L, |p_e|·L, |p_f|) at the result, mm (L: patch size) */
    double newton_step_rad; /* length of the last Newton step of the axis polish */
    double grad;            /* |d rss/d tilt| at the result, mm²/rad */
    double hess[2];         /* eigenvalues of d² rss/d tilt², mm²/rad² (both > 0 at a minimum) */
    double axis_sd_deg;     /* sd of the axis if the residuals were independent noise */
    int evaluations;        /* residual evaluations in all NLopt searches */
    int nlopt_code;         /* the last NLopt result code */
    double *w;              /* n final weights (owned; parab_free) */
    size_t n;
} parab_fit;

void parab_defaults(parab_params *p);

/* Fit the patch. start (may be NULL): the trial frame to start from as
 * origin and rows x, y, z (the window iteration, too, starts from it);
 * NULL: SPEC §4's start (origin at the centroid, z = the mean normal, x, y
 * from the PCA of the patch in the plane normal to z). Fewer than 6
 * vertices is SD_EDATA. */
sd_status parab_fit_patch(const artic_patch *pt, const parab_params *p, const vec3 *start_origin,
                          const mat3 *start_axes, parab_fit *out, sd_error *err);

void parab_free(parab_fit *f);

/* The fitted surface's height above the paraboloid frame's xy-plane at
 * (x, y) in that frame, mm: the quadric and, if fitted, the quartic terms. */
double parab_height(const parab_fit *f, double x, double y);

/* The weighted least-squares quadric of eq. 3.29 in the frame (origin,
 * axes rows x, y, z): q[6] = p_a..p_f and the residual sum of squares.
 * w may be NULL (weight 1). */
sd_status parab_quadric(const double *pts, const double *w, size_t n, vec3 origin, mat3 axes, double q[6],
                        double *rss, sd_error *err);

/* The convex circle fitted directly (instead of eq. 3.32, which is exact
 * for a parabolic profile but puts the centre of a circular one too near:
 * the least-squares parabola of a circular arc of half-width L is more
 * curved than the circle by about 0.86 L²/(4 r²), 2-4 % for the phantom's
 * patch, 0.4-0.8 mm): in the paraboloid frame, with g = p_c y² + p_b xy +
 * p_e y the concave part, least squares over every vertex of V_S (weight
 * 1) of the distance to the circle in the x-z plane,
 *     hypot(x − c_x, z − g − c_z) − r.
 * Gives r and the circle's centre (c_x, 0, c_z) in reference mm. SD_EDATA
 * if the fit does not converge or the patch is not convex along x_P. */
sd_status parab_circle(const artic_patch *pt, const parab_fit *f, double *r, vec3 *centre, sd_error *err);

#endif
