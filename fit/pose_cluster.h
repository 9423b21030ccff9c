/* Pose clustering (SPEC §4; thesis "matching the detailed against the
 * reference surface"; Hillenbrand 2008): one run draws many pose samples,
 * each the least-squares rigid motion (Kabsch) taking a random triple of
 * the detail set onto an approximately congruent triple of the reference
 * set found through the index of triple_index.h (every compatible triple of
 * the query's bin, up to max_candidates, is a sample), and returns the
 * densest clusters of the samples in pose space.
 *
 * Pose space: a sample (R, t) is the point (R, c') with c' = R c + t the
 * image of the detail set's centroid c, so that rotation and translation
 * are decoupled; distance d^2 = (rho angdist(R1, R2))^2 + |c'1 - c'2|^2
 * (angdist eq. 3.40) with rho the detail set's RMS radius (mm per radian:
 * how far a rotation moves the points). The samples are voted into bins of
 * width h in (rho x 4 x modified Rodrigues parameters, which is rho x the
 * rotation vector to within 27 %, c'); the fullest bins (not next to a
 * fuller one) seed mean shift with the kernel (1 - d^2/h^2)+ over the
 * samples of the surrounding bins. The modes, densest first and each at
 * least 2h from the denser ones, are the result: mode[0] is the estimate,
 * mode[1] the runner-up for the ambiguity tests of pose.c. */
#ifndef SADDLE_POSE_CLUSTER_H
#define SADDLE_POSE_CLUSTER_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"
#include "geom.h"
#include "pose_rng.h"
#include "triple_index.h"

typedef struct {
    size_t samples;     /* pose samples per run */
    double kernel;      /* h, mm */
    double lever;       /* rho, mm per radian */
    int seeds;          /* fullest bins refined by mean shift (pose.c: 6) */
    int max_candidates; /* candidates checked per look-up (pose.c: 64) */
} cluster_params;

typedef struct {
    mat3 r;
    vec3 c;             /* image of the centroid */
    double density;     /* kernel density: sum of (1 - d^2/h^2)+ */
    size_t members;     /* samples within h */
} cluster_mode;

#define CLUSTER_MAX_MODES 4

typedef struct {
    /* Distinct modes (each at least 2h from the denser ones), densest
     * first; mode[0] is the estimate, mode[1] the runner-up. */
    cluster_mode mode[CLUSTER_MAX_MODES];
    int nmodes;
    size_t tries;               /* detail triples drawn */
    size_t samples;             /* pose samples obtained */
} cluster_result;

/* Buffers reused by the runs of one estimate (not shared between threads). */
typedef struct {
    size_t cap;
    float *q;           /* 4 per sample: unit quaternion, w >= 0 */
    float *c;           /* 3 per sample */
    uint64_t *code;
    uint32_t *sel;      /* samples near a seed */
    size_t nslots;
    uint64_t *slot_code;
    uint32_t *slot_count;
} cluster_work;

void cluster_work_free(cluster_work *w);

/* Kabsch for three points: the rotation minimising Σ |R (p_k - p̄) - (q_k - q̄)|^2,
 * in closed form for planar sets (align the triangle planes, then the
 * optimal in-plane angle), and t = q̄ - R p̄. Returns 0 for a degenerate
 * triangle. */
int kabsch_triple(const double *p0, const double *p1, const double *p2, const double *q0, const double *q1,
                  const double *q2, mat3 *r, vec3 *t);

/* One run of pose clustering: detail triples from det, candidates from ix
 * (built on the reference set ref), centroid c of the detail points.
 * SD_EDATA if no sample could be drawn at all. */
sd_status pose_cluster_run(const tri_set *det, const tri_set *ref, const tri_index *ix, const cluster_params *p,
                           vec3 centroid, pose_rng *rng, cluster_work *w, cluster_result *out, sd_error *err);

#endif
