/* Point-to-plane ICP (Chen and Medioni 1992) refining a detail -> reference
 * pose (SPEC §4: "refine it with point-to-plane ICP; the thesis did not, and
 * paid for it"). The reference surface's vertices and normals are indexed
 * once in a uniform grid (mesh/spatial_grid.h) for exact nearest-vertex
 * queries; each iteration pairs every detail point with its nearest
 * reference vertex and minimises Σ ((R p + t - q) . n_q)^2 over the pairs
 * linearised about the current pose (Gauss-Newton, rotation about the
 * points' centroid).
 *
 * Trimming: the detail image's field of view cuts the bone (its surface is
 * closed by a cap where the image ends) and the two surfaces differ near
 * sharp rims, so a pair counts only if it is closer than a threshold and the
 * normals agree within max_normal_deg. The threshold starts at start_dist
 * and shrinks each iteration to max(min_dist, 4 sigma), sigma = 1.4826 x the
 * median |point-to-plane residual| (a robust scale), never growing. The
 * overlap fraction is the share of detail points paired at the end. */
#ifndef SADDLE_ICP_H
#define SADDLE_ICP_H

#include <stddef.h>
#include "error.h"
#include "geom.h"
#include "mesh.h"
#include "spatial_grid.h"

typedef struct {
    double start_dist;      /* mm [3] */
    double min_dist;        /* mm [0.8] */
    double max_normal_deg;  /* [60] */
    int max_iterations;     /* [60] */
    double tol;             /* mm: stop when no point moves more than this, or three
                             * steps in a row less than 1000 x this [1e-6] */
    int exact_finish;       /* confirm convergence with exact partners [1] */
} icp_params;

void icp_defaults(icp_params *p);

/* The reference side, built once: the vertices in a grid for exact
 * nearest-vertex queries and the mesh's 1-rings. A point's partner is found
 * by walking over the rings to the nearest of the neighbours until none is
 * nearer, from its previous partner (the motion between iterations is
 * small), at first from a vertex in the point's grid cell. Convergence is
 * only accepted after an iteration with exact grid queries (unless
 * exact_finish is 0). */
typedef struct {
    const double *v, *n;    /* borrowed vertices and unit normals */
    size_t nv;
    sgrid grid;
    mesh_rings rings;
} icp_target;

sd_status icp_target_build(icp_target *t, const mesh *m, sd_error *err);
/* From vertex `start`, step to the nearest 1-ring neighbour while that is
 * nearer to q: a local minimum of the distance over the mesh graph (the
 * nearest vertex when start is near it). Sets *d2 to its squared distance. */
size_t icp_target_walk(const icp_target *t, const double q[3], size_t start, double *d2);
void icp_target_free(icp_target *t);

/* Detail points with normals (borrowed by icp_run). */
typedef struct {
    const double *p, *n;
    size_t np;
} icp_source;

typedef struct {
    mat3 r;
    vec3 t;
    int iterations, converged;
    size_t pairs;           /* paired points at the end */
    double overlap;         /* pairs / np */
    double rms;             /* point-to-plane RMS of the pairs, mm */
    double dist;            /* final pairing threshold, mm */
    /* Truncated cost at min_dist (tau): (Σ_pairs min(r^2, tau^2) +
     * unpaired x tau^2) / (np tau^2), in [0, 1]; lower is a better fit.
     * Comparable between starts, as it does not depend on the threshold
     * schedule. */
    double cost;
    /* Conditioning: eigenvalues (ascending) and eigenvectors (columns) of
     * the 6x6 information matrix J^T J / pairs at the end, with the rotation
     * part in mm (rotation about the centroid of the paired points, times
     * rho = their RMS radius), so all six are in mm^2 per mm^2 of motion. */
    double eig[6];
    double eigvec[6][6];
    double rho;
    vec3 centre;
} icp_result;

/* Refine (r0, t0). SD_EDATA if fewer than 6 pairs are found. */
sd_status icp_run(const icp_target *tg, const icp_source *src, const icp_params *p, mat3 r0, vec3 t0,
                  icp_result *out, sd_error *err);

/* Symmetric eigen-decomposition of an n x n matrix (n <= 6) by Jacobi:
 * eigenvalues ascending in w, eigenvectors as the columns of v. */
void icp_sym_eigen(int n, double a[6][6], double w[6], double v[6][6]);

/* Solve the SPD 6x6 system a x = b by Cholesky (a is overwritten); a tiny
 * ridge keeps a singular direction at zero motion. Returns 0 on failure. */
int icp_solve6(double a[6][6], const double b[6], double x[6]);

#endif
