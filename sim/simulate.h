/* A time simulation of the CMC joint (thesis §3.5.3, chapter 4; SPEC
 * §7.2-7.3): MC1 starts at rest in the model's start pose (the equilibrium
 * pose) and moves under its contact, ligaments and muscles, the muscles
 * activated as an experiment file says. IDA integrates the Newton-Euler
 * DAE (integrate.h); every output time gets one CSV row with the pose,
 * the Euler angles of Table 3.5 and every force element's outputs
 * (the shared simulation CSV format; simulate_csv_header lists the columns).
 *
 * Euler angles: R_rel = R(t) R(0)^T is the rotation since the start in
 * TZ-frame axes (it maps MC1's start orientation onto its orientation at
 * t); the angles are eq. 3.36-3.39 applied to its transpose, the matrix
 * that takes TZ-frame coordinates into the moved MC1's,
 *     R_rel^T = Rx(alpha) Ry(beta) Rz(gamma):
 * alpha adduction (+) / abduction (-), beta pronation (+) / supination
 * (-), gamma flexion (+) / extension (-) (Table 3.5). Why the transpose:
 * with SPEC §4's frames (x palmar) the flexors, which lie palmar (x > 0 in
 * SPEC §6.4's table), turn MC1's long axis towards +x, which is gamma < 0
 * in the decomposition of R_rel itself, while the thesis reports them as
 * flexion + (Table 4.4). So the thesis's (Simpack's) angles were those of
 * the coordinate transformation; for small angles the two readings differ
 * only in sign, and with this one the sample subjects' single-muscle signs
 * agree with Table 4.4 in 19 and 17 of 24 (with their attachment shifts;
 * 4 and 7 the other way, before those).
 *
 * Physiology checks at every output time, each reported once with its
 * time: a non-finite state; penetration beyond the cartilage (max
 * penetration > both layers, model.h's cartilage_depth); MC1 out of the joint (no
 * active contact element while its origin is more than leave_distance
 * from where it started); a muscle string whose attachments have come
 * closer than collapse_length (its MC1 point on its proximal point: the
 * point-to-point line of action has no direction there, and its force
 * flips from side to side, which IDA can only follow with ever smaller
 * steps). By default the run stops at the first. */
#ifndef SADDLE_SIMULATE_H
#define SADDLE_SIMULATE_H

#include <stdio.h>
#include <jansson.h>

#include "error.h"
#include "experiment.h"
#include "integrate.h"
#include "model.h"

typedef struct {
    integrator_params ip;       /* tolerances and steps [the model's] */
    double duration;            /* s [the experiment's] */
    integrate_jacobian jacobian;    /* [analytic] */
    int max_order;              /* [5] */
    double leave_distance;      /* mm [5] */
    double collapse_length;     /* mm [0.5] */
    int keep_going;             /* go on after a physiology problem [0] */
    double cache_radius;        /* contact coherence cache, mm; 0: no cache [0.2] */
    int threads;                /* the contact's two passes on 1 or 2 threads (2 needs the cache) [1] */
    int exact_output;           /* stop on every output time instead of interpolating there [0] */
    const char *progress;       /* progress label for a terminal, NULL: none */
    model_state start;          /* [the model's start pose, at rest] */
} simulate_options;

simulate_options simulate_defaults(const model *m, const experiment *e);

/* The overrides of an experiment file (or the command line) applied to a
 * loaded model: contact law, friction, ligament stiffness times the scale. */
void simulate_apply_overrides(model *m, const experiment_overrides *ov);
/* b's settings over a's. */
experiment_overrides simulate_merge_overrides(const experiment_overrides *a, const experiment_overrides *b);
json_t *simulate_overrides_json(const experiment_overrides *ov);

typedef struct {
    integrate_stats st;
    int complete;               /* reached the end time */
    int physiological;          /* no problem found */
    json_t *problems;           /* array of strings "t = ... s: ..." */
    double sim_s, wall_s;
    double cpu_s;               /* processor time of the integration (a benchmark on a busy machine) */
    long contact_evals;         /* model evaluations with the contact on (load, Jacobian, output rows) */
    size_t cache_warm, cache_cold;  /* contact elements answered by the coherence cache / the trees */
    euler_xyz final;            /* rad, at the last output row */
    vec3 final_position;        /* MC1 origin, TZ frame, mm */
    double final_offset;        /* |t(end) - t(0)|, mm */
    double max_penetration;     /* over the output rows, mm */
    /* MC1's fastest turn and move over the output rows (|w| rad/s, |v| mm/s) and when:
     * a snap that no physiology check stops shows here */
    double peak_w, peak_w_t, peak_v, peak_v_t;
    double max_norm_drift;      /* max | |q| - 1 | */
    char failure[1024];         /* the integrator's message when it failed */
} simulate_result;

void simulate_result_free(simulate_result *r);

void simulate_csv_header(FILE *fp, const model *m);

/* Run experiment e on model m, writing the CSV (header and rows) to csv.
 * SD_OK when the run went to its end, physiological or not (see r); the
 * integrator's failure is SD_EFAIL with the time and state in err (and in
 * r->failure); rows written before stand. SD_EDATA for an experiment
 * naming a muscle the model lacks, SD_EUSAGE for bad options. */
sd_status simulate_run(const model *m, const experiment *e, const simulate_options *o, FILE *csv,
                       simulate_result *r, sd_error *err);

/* The simulation report: stage, experiment, complete, sim_s, wall_s,
 * final_deg, final_position_mm, final_offset_mm, counts, drift, peaks
 * (MC1's fastest turn and move over the output rows, and when),
 * physiological, problems (the caller adds overrides, parameters). */
json_t *simulate_report(const experiment *e, const simulate_result *r);

#endif
