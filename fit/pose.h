/* Detail -> reference pose of one bone (SPEC §4, thesis "matching the
 * detailed against the reference surface", eq. 3.40-3.44), on the bone
 * surfaces of the two images:
 *
 *   shared by all runs: both surfaces subsampled to points with normals
 *   (triple_index.h), the index of reference triples by side lengths and
 *   corner normals, the reference vertices in a grid for ICP (icp.h);
 *   per run i (own random stream): pose clustering over `samples` pose
 *   samples (pose_cluster.h); ICP on the subsampled detail points from each
 *   of the densest distinct modes, the one with the lowest truncated
 *   point-to-plane cost kept (a mode that is dense only because the shape
 *   is nearly symmetric loses here), then ICP on the finer detail points:
 *   (R_i, t_i);
 *   over runs: R̄ = geodesic L1 median of R_i (eq. 3.41), t̄ = mean t_i
 *   (eq. 3.42), per-run SD and the thesis's precision (eq. 3.43-3.44,
 *   standard errors: divided by n(n-1)).
 *
 * Warnings instead of silent wrong answers (`ambiguous` with `why`): too
 * few points; a second, different pose fitting about as well (a
 * near-symmetric shape); a direction of motion the surface barely
 * constrains (ICP information matrix nearly singular, e.g. rotation about
 * the axis of a surface of revolution); runs that disagree; little
 * overlap. A prior rotation (e.g. the other bone's pose) can settle a
 * two-fold near-symmetry: among poses that fit about as well, the one
 * nearest the prior is taken. */
#ifndef SADDLE_POSE_H
#define SADDLE_POSE_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"
#include "geom.h"
#include "icp.h"
#include "mesh.h"
#include "pose_labels.h"
#include "volume.h"

typedef struct {
    long samples;           /* pose samples per run [100000] */
    int runs;               /* [100] */
    uint64_t seed;          /* [1] */
    double spacing;         /* mm, triple points; 0: detail RMS radius / 7 */
    double side_min;        /* mm; 0: 0.5 x detail RMS radius */
    double side_max;        /* mm; 0: 1.2 x detail RMS radius */
    long index_triples;     /* reference triples drawn for the index [1000000] */
    double kernel;          /* mm, pose-space bin and kernel; 0: = spacing */
    double icp_spacing;     /* mm, the fine detail points for ICP [0.6] */
    int candidates;         /* modes tried by ICP per run [3] */
    double candidate_ratio; /* ... with density >= this x the densest [0.5] */
    double tie_ratio;       /* two ICP fits within this cost ratio are a tie [1.5]
                             * (the two poses of a two-fold symmetric bone fit within
                             * ~1.15 of each other, a wrong
                             * pose of a near-symmetric bone at >= 2.4) */
    double tie_angle_deg;   /* ... if at least this far apart [5] */
    int have_prior;
    mat3 prior;             /* a tie goes to the pose nearest this rotation */
    int have_start;
    xform start;            /* refine this pose by ICP only, no clustering */
    int threads;            /* runs in parallel; the result does not depend on it [1] */
    icp_params icp;
    /* The detail image's labels (borrowed; NULL: none) and the bone's
     * label: the averaged pose is then refined against them
     * (pose_labels.h), unless that moves it by more than max_deg / max_mm
     * (kept as a note: the labels and the surface disagree). */
    const volume *labels;
    int label;
    label_fit_params label_fit;
    double label_max_deg, label_max_mm;     /* [2, 0.5] */
} pose_params;

void pose_defaults(pose_params *p);

typedef struct {
    xform pose;             /* [R̄ t̄; 0 0 0 1] */
    double sd_deg, sd_mm;   /* per-run SD of angdist(R̄, R_i) and |t̄ - t_i| */
    double sem_deg, sem_mm; /* eq. 3.43, 3.44 */
    double sd_centroid_mm;  /* per-run SD of the moved detail centroid */
    int runs;
    vec3 centroid;          /* detail vertices' centroid */
    double rho;             /* their RMS radius, mm */
    /* fit of the final pose */
    double icp_rms, overlap, icp_dist;
    size_t icp_pairs;
    double condition;       /* smallest / largest eigenvalue of the ICP information matrix */
    vec3 weak_rotation;     /* rotation axis of the weakest direction (unit), if rotational */
    double weak_rotation_share; /* how much of the weakest direction is rotation, 0..1 */
    /* clustering (medians over runs) */
    double cluster_samples; /* pose samples per run */
    double cluster_share;   /* samples within the kernel of the chosen mode / samples */
    double cluster_ratio;   /* density of the runner-up mode / the densest */
    /* RMS over runs of the clustered pose (before ICP) from the final one:
     * angle, and the distance of the moved detail centroid */
    double cluster_rms_deg, cluster_rms_mm;
    /* near-symmetry */
    int tie_runs;           /* runs with two different poses fitting about as well */
    double tie_angle_deg;   /* median angle between them */
    int prior_runs;         /* runs whose tie the prior settled */
    int mode_changed_runs;  /* runs where ICP preferred a less dense mode */
    /* sizes */
    size_t detail_vertices, reference_vertices;
    size_t detail_points, reference_points, icp_points;
    size_t index_size;
    double spacing, side_min, side_max, kernel;
    /* the refinement against the detail labels (labels given) */
    int label_refined;      /* applied to the pose */
    label_fit_result label_fit;
    xform icp_pose;         /* the pose before it */
    char label_note[512];   /* why it was not applied (empty: it was, or no labels; then also
                             * a warning: ambiguous, why) */
    int ambiguous;
    char why[1024];
    /* per run, allocated (runs entries): angdist(R̄, R_i) in degrees and |t_i - t̄| */
    double *run_angle_deg, *run_shift_mm;
} pose_result;

/* Estimate the pose. Normals are computed if absent. Returns SD_EDATA for
 * meshes that are empty or not finite; too few points is not an error but
 * an ambiguous result (the pose is then the centroid translation). */
sd_status pose_estimate(mesh *detail, mesh *reference, const pose_params *p, pose_result *r, sd_error *err);
void pose_result_free(pose_result *r);

/* pose_json.c: the stage's output object (R, t, matrix, euler_deg, sd_deg,
 * sd_mm, sem_deg, sem_mm, runs, seed, samples, icp_rms_mm, overlap,
 * ambiguous, why, diagnostics, per-run figures) and the reading of a
 * prior rotation from a JSON file with "R" (3x3) or "matrix" (4x4), such
 * as another bone's output. */
#include <jansson.h>
json_t *pose_result_json(const pose_result *r, const pose_params *p);
sd_status pose_prior_read(const char *path, mat3 *r, sd_error *err);
/* A start pose: "matrix" (4x4), or "R" and "t". */
sd_status pose_start_read(const char *path, xform *x, sd_error *err);

#endif
