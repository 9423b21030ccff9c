/* Dilation of a bone surface to its cartilage surface (SPEC §3 step 7):
 * v_i <- v_i + t n_i with the vertex normals of eq. 3.4 (normalised mean of
 * the unit face normals around v_i), then `smooth_iterations` explicit
 * Laplacian iterations (eq. 3.21, lambda 1; SPEC: 1). A vertex whose normal
 * is zero (isolated, or only degenerate faces around it) does not move. */
#ifndef SADDLE_DILATE_H
#define SADDLE_DILATE_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"

typedef struct {
    double thickness;           /* t, mm (SPEC: 1.2); negative erodes */
    int smooth_iterations;      /* explicit Laplacian iterations after the offset (SPEC: 1) */
} dilate_params;

typedef struct {
    size_t moved;               /* vertices offset by t */
    size_t unmoved;             /* vertices without a normal */
    double volume_before, volume_after;     /* signed enclosed volumes, mm^3 */
    double area_before, area_after;         /* mm^2 */
} dilate_report;

void dilate_defaults(dilate_params *p);

/* In place; normals are recomputed at the end. rep may be NULL. */
sd_status dilate_mesh(mesh *m, const dilate_params *p, dilate_report *rep, sd_error *err);

#endif
