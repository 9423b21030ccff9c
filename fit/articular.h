/* The articular vertices V_S of the trapezium (SPEC §4, TZ step 1; the
 * thesis chose them by hand, §3.2.1 before eq. 3.27).
 *
 * Default (ARTIC_DISTANCE): the TZ vertices within `distance` of the MC1
 * surface (exact point-to-triangle distance) whose vertex normal faces MC1
 * (n_i · (c_i − v_i) > 0, c_i the nearest point of MC1), with `distance`
 * = the smallest TZ-vertex-to-MC1 distance + `extra` (2 mm) unless given.
 * Overrides: the vertices inside a sphere (ARTIC_SPHERE) or a list of
 * vertex indices (ARTIC_VERTICES). In every mode the patch is the largest
 * edge-connected set of faces whose three vertices are selected (size by
 * area; ties: lowest face index), and V_S its vertices. */
#ifndef SADDLE_ARTICULAR_H
#define SADDLE_ARTICULAR_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"
#include "mesh.h"

typedef enum { ARTIC_DISTANCE = 0, ARTIC_SPHERE = 1, ARTIC_VERTICES = 2 } artic_mode;

typedef struct {
    artic_mode mode;
    double distance;            /* mm; NAN (default): smallest distance + extra */
    double extra;               /* mm beyond the smallest distance [2] */
    double sphere[4];           /* cx cy cz r, ARTIC_SPHERE */
    const uint32_t *vertices;   /* ARTIC_VERTICES: TZ vertex indices (borrowed) */
    size_t nvertices;
} artic_params;

typedef struct {
    size_t n;                   /* patch vertices |V_S| */
    uint32_t *index;            /* n TZ vertex indices, ascending */
    double *p;                  /* 3n positions, mm */
    double *nrm;                /* 3n unit vertex normals of the whole TZ surface (eq. 3.4) */
    size_t nf;                  /* patch faces */
    uint32_t *f;                /* 3nf patch-local vertex indices */
    size_t nloop;               /* vertices of the outer boundary loop (0: none) */
    uint32_t *loop;             /* patch-local indices, in order around the loop */
    size_t loops;               /* boundary loops of the patch (1 for a disc) */
    double area;                /* mm^2 */
    size_t candidates;          /* vertices passing the criterion */
    size_t components;          /* edge-connected face components among them */
    double min_distance;        /* smallest TZ-vertex-to-MC1 distance (ARTIC_DISTANCE), mm */
    double distance_used;       /* the select distance applied (ARTIC_DISTANCE), mm */
} artic_patch;

void artic_defaults(artic_params *p);

/* Select V_S on `tz` (normals are computed on a copy if absent). `mc1` is
 * needed for ARTIC_DISTANCE only. No face selected is SD_EDATA. */
sd_status artic_select(const mesh *tz, const mesh *mc1, const artic_params *p, artic_patch *out, sd_error *err);

/* A patch from an open triangle mesh as it is (every vertex and face),
 * e.g. an analytic test surface; normals from the mesh (eq. 3.4). */
sd_status artic_from_mesh(const mesh *m, artic_patch *out, sd_error *err);

void artic_free(artic_patch *p);

#endif
