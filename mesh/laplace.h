/* Laplacian smoothing of a triangle mesh (SPEC §3 step 6, thesis eq. 3.21)
 * with the uniform ("umbrella") operator over the 1-ring:
 *
 *   (L x)_i = (1/d_i) sum_{j in N(i)} (x_j - x_i),   d_i = |N(i)|,
 *
 * i.e. L = D^-1 A - I with A the vertex adjacency and D = diag(d_i).
 * Vertices without neighbours have (L x)_i = 0 and never move. Open meshes
 * are smoothed the same way (boundary vertices move too).
 *
 * - explicit (the thesis's, the default): x <- x + lambda L x, all vertices
 *   updated together; lambda = 1 is eq. 3.21 exactly (each vertex goes to the
 *   centroid of its neighbours).
 * - taubin: per iteration one step with lambda > 0 and one with mu < 0
 *   (Taubin 1995, "lambda|mu"; defaults 0.5 and -0.53), which shrinks far
 *   less than explicit smoothing.
 * - implicit (backward Euler): solve (I - lambda L) x' = x per iteration.
 *   I - lambda L = D^-1 ((1 + lambda) D - lambda A) is not symmetric, but
 *   multiplying by D gives the equivalent system
 *       M x' = D x,   M = D + lambda (D - A),
 *   where D - A is the graph Laplacian (symmetric positive semi-definite)
 *   and D is positive for every vertex with neighbours, so M is symmetric
 *   positive definite (for lambda > 0) and is factorised once by CHOLMOD
 *   (sparse Cholesky) and reused by every iteration and coordinate. An
 *   isolated vertex gets the row x'_i = x_i. */
#ifndef SADDLE_LAPLACE_H
#define SADDLE_LAPLACE_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"

typedef enum { LAPLACE_EXPLICIT = 0, LAPLACE_TAUBIN = 1, LAPLACE_IMPLICIT = 2 } laplace_method;

typedef struct {
    laplace_method method;
    int iterations;         /* >= 0; for taubin each iteration is a lambda and a mu step */
    double lambda;          /* explicit 1, taubin 0.5, implicit 1 (laplace_defaults) */
    double mu;              /* taubin only, < 0 with |mu| > lambda; default -0.53 */
} laplace_params;

/* Defaults of a method: explicit lambda = 1 (eq. 3.21), 1 iteration;
 * taubin lambda = 0.5, mu = -0.53; implicit lambda = 1. */
void laplace_defaults(laplace_params *p, laplace_method method);

/* Parse "explicit", "taubin", "implicit"; returns 0 on success. */
int laplace_method_parse(const char *s, laplace_method *out);
const char *laplace_method_name(laplace_method m);

/* One explicit step dst = src + lambda L src over the rings (src != dst;
 * 3*nv doubles each). No allocation; this is the inner loop. */
void laplace_step(const mesh_rings *r, const double *src, double *dst, double lambda);

/* Smooth m->v in place with p; rings of m may be given (NULL: built here).
 * Normals, face normals and areas, if present, are recomputed. Iterations
 * allocate nothing: one scratch buffer (explicit, taubin) or one Cholesky
 * factor (implicit) serves them all. */
sd_status laplace_smooth(mesh *m, const mesh_rings *rings, const laplace_params *p, sd_error *err);

#endif
