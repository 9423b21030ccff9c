/* Muscles (thesis §2.2.3, §3.3; SPEC §6.2): point-to-point Hill-type
 * strings pulling MC1 from the distal towards the proximal attachment.
 *   strain     eps = (r - r0) / l0 + eps0                        (eq. 3.55)
 *   active     F_A = alpha F_max F_l(eps) [F_v(deps/dt)]          (eq. 2.4, 3.54)
 *              F_l = exp(-((1 + eps/i_a - centre) / width)^2)    (Kaufman et al. 1991, SPEC §6.2)
 *   passive    F_P = exp(c1 eps + c2), F_P(0) = 0.065 F_max,
 *              F_P(0.3) = 0.87 F_max                              (eq. 3.56-3.58)
 *   total      F = F_A + F_P                                      (eq. 3.52-3.53)
 * with F_max = PCSA S_max (eq. 2.7). The two strings of a pair (AD1+AD2,
 * AD3+AD4) share one strain, the mean of theirs (eq. 3.59), and each
 * carries half of the forces (eq. 3.60). */
#ifndef SADDLE_MUSCLE_H
#define SADDLE_MUSCLE_H

#include <stddef.h>
#include <jansson.h>

#include "error.h"
#include "geom.h"
#include "tables.h"

typedef struct {
    double specific_tension;    /* S_max, N/mm^2 */
    double passive_zero;        /* F_P(0) / F_max */
    double passive_030;         /* F_P(0.3) / F_max */
    double fl_centre, fl_width; /* force-length curve */
    double max_strain_rate;     /* 1/s, for F_v */
    int force_velocity;         /* 0 (default, as the thesis): F_v = 1 */
} muscle_params;

/* The "muscle" section of data/constants.json (units checked); F_v off. */
sd_status muscle_params_load(const json_t *constants, const char *where, muscle_params *p, sd_error *err);

double muscle_fmax(const muscle_params *p, double pcsa);                 /* eq. 2.7 */
double muscle_force_length(const muscle_params *p, double eps, double ia);
/* Eq. 2.6 with eta' = deps/dt / eps'_max (lengthening positive):
 * 0.1433 / (0.1074 + exp(-1.409 sinh(3.2 eta' + 1.6))); 1.005 at rest. */
double muscle_force_velocity(const muscle_params *p, double strain_rate);
/* c1, c2 of eq. 3.58 from the two calibration points. */
void muscle_passive_coefficients(const muscle_params *p, double fmax, double *c1, double *c2);
double muscle_passive(double c1, double c2, double eps);                 /* eq. 3.56 */

/* The strings of a muscle table, with their reference distances r0 and
 * initial strains eps0 (0 until the equilibrium stage sets them). */
typedef struct {
    size_t n;
    const muscle_row *rows;     /* not owned; must outlive the set */
    long *partner;              /* the other string of its pair, or -1 */
    double *r0;                 /* attachment distance at the reference pose, mm */
    double *eps0;               /* initial strain (eq. 3.55) */
    double *fmax, *c1, *c2;     /* per string (PCSA of its row) */
    muscle_params p;
} muscle_set;

/* r0 from reference_pose (MC1 frame -> TZ frame); eps0 = 0. */
sd_status muscle_set_init(muscle_set *s, const muscle_row *rows, size_t n, const muscle_params *p,
                          xform reference_pose, sd_error *err);
void muscle_set_free(muscle_set *s);

/* Set alpha[i] = a for every string of muscle `muscle` (e.g. "AD" sets
 * AD1..AD4); returns how many. */
size_t muscle_set_activation(const muscle_set *s, const char *muscle, double a, double *alpha);

typedef struct {
    double r;               /* attachment distance, mm */
    double strain;          /* eps of the string (of its pair, when it has one) */
    double strain_rate;     /* 1/s */
    double fl, fv;          /* force-length, force-velocity factors */
    double active, passive; /* F_A, F_P of this string, N */
    double force;           /* F_A + F_P, N */
    vec3 f, m;              /* on MC1, TZ frame; moment about the MC1 frame origin */
} muscle_out;

/* Every string at pose with MC1 velocity v (of its origin, TZ frame) and
 * angular velocity w (MC1 frame; both only for F_v) and activations
 * alpha[i] in [0, 1] per string; out per string (may be NULL); F, M the
 * sums. */
void muscle_set_eval(const muscle_set *s, xform pose, vec3 v, vec3 w, const double *alpha, muscle_out *out,
                     vec3 *F, vec3 *M);

#endif
