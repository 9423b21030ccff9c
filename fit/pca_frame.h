/* Principal-component frames of the metacarpals (SPEC §4; thesis
 * eq. 3.22-3.26): origin c0 = mean of the surface (eq. 3.22), covariance
 * about it (eq. 3.23), eigenvectors sorted by eigenvalue e1 > e2 > e3
 * (eq. 3.24-3.25), y = e1, z = e2, x = e3 (eq. 3.26).
 *
 * Mean and covariance: PCA_SURFACE (default) integrates them exactly over
 * the triangles (each triangle a uniform area density: centroid
 * (a + b + c)/3, second moment (a a^T + b b^T + c c^T + s s^T)/12 with
 * s = a + b + c), i.e. eq. 3.22-3.23 for a surface sampled uniformly;
 * PCA_VERTICES takes the thesis literally (every vertex weight 1). The
 * vertex density of a marching-cubes surface is not uniform: it follows
 * the surface's orientation to the voxel grid (and an anisotropic grid),
 * so the vertex covariance turns the short axes of a rod-like bone with
 * them. Measured on the phantom's reference surfaces (seeds 1-3, 0.34 x
 * 0.38 x 0.34 mm oblique grid) against the PCA of the analytic bones: x of
 * MC1 off by 1.3-8.3 deg and of MC2 by 6-16 deg with vertex weights, 0.5
 * deg at most with the surface integral.
 * Signs (SPEC §4): y points away from the carpus, i.e. of the bone's two
 * ends along e1 (the extreme vertex projections on e1 from c0) the one
 * nearer the TZ centroid is on −y; x is chosen so that x·ref > 0 (x_TZ
 * for MC1, the palmar helper p for MC2 and MC3); z = x × y. */
#ifndef SADDLE_PCA_FRAME_H
#define SADDLE_PCA_FRAME_H

#include <stddef.h>
#include "error.h"
#include "geom.h"
#include "mesh.h"

typedef enum { PCA_SURFACE = 0, PCA_VERTICES = 1 } pca_weighting;

typedef struct {
    vec3 origin;
    vec3 x, y, z;           /* unit, right-handed */
    double eig[3];          /* eigenvalues e1 >= e2 >= e3 of the covariance / n, mm² */
    double length;          /* extent of the vertices along y, mm */
    size_t n;               /* vertices */
    int ambiguous;          /* two eigenvalues within `ambiguity` of each other */
    char why[512];          /* why ambiguous (empty otherwise) */
} pca_frame;

/* Centroid of m (surface or vertex mean); m must have faces for PCA_SURFACE. */
vec3 pca_centroid(const mesh *m, pca_weighting w);

/* The frame of m. tz_centroid decides the sign of y, x_ref that of x.
 * ambiguity: relative eigenvalue gap (e_k − e_k+1)/e_k below which the
 * frame is flagged ambiguous (SPEC: "a few %", default 0.05). Fewer than
 * 4 vertices, no area, or a flat/degenerate cloud (e2 = 0) is SD_EDATA. */
sd_status pca_frame_compute(const mesh *m, pca_weighting w, vec3 tz_centroid, vec3 x_ref, double ambiguity,
                            pca_frame *out, sd_error *err);

#endif
