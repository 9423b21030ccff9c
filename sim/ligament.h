/* Ligaments (thesis §2.2.2, §3.4; SPEC §6.3): each string a quadratic
 * spring scaled by its cross-section,
 *   F = (CSA_i / CSA_avg) K (r - l0)^2 for r > l0, else 0   (eq. 3.64),
 * CSA_i = CSA / strings (sAOL and POL have two strings), acting on MC1
 * from the distal towards the proximal attachment. */
#ifndef SADDLE_LIGAMENT_H
#define SADDLE_LIGAMENT_H

#include <stddef.h>
#include <jansson.h>

#include "error.h"
#include "geom.h"
#include "tables.h"

typedef struct {
    double stiffness;       /* K, N/mm^2 (750 N/cm^2) */
    double mean_csa;        /* CSA_avg, mm^2 */
} ligament_params;

/* The "ligament" section of data/constants.json (units checked). */
sd_status ligament_params_load(const json_t *constants, const char *where, ligament_params *p, sd_error *err);

/* Eq. 3.64 for one string of cross-section csa_string. */
double ligament_force(const ligament_params *p, double csa_string, double l0, double r);

typedef struct {
    double r;               /* attachment distance, mm */
    double deflection;      /* r - l0, mm (negative when slack) */
    double force;           /* N, >= 0 */
    vec3 f, m;              /* on MC1, TZ frame; moment about the MC1 frame origin */
} ligament_out;

/* Every string of the table at pose (MC1 frame -> TZ frame) with resting
 * lengths l0[i]; out[i] per string (may be NULL); F, M: the sums. */
void ligament_eval(const ligament_params *p, const ligament_row *rows, size_t n, const double *l0, xform pose,
                   ligament_out *out, vec3 *F, vec3 *M);

#endif
