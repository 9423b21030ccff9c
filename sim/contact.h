/* Cartilage contact: the modified polygonal contact model (PCM) of the
 * thesis (§2.3.2, §3.2.2; SPEC §6.1) between the cartilage surfaces of MC1
 * (moving) and TZ (fixed; its frame is the ground frame).
 *
 * A pass takes one surface as master and the other as slave. Each master
 * triangle e (centroid C_e, unit outward normal n_e, area A_k) casts a ray
 * from C_e along -n_e, transformed into the slave's body frame, where the
 * slave's tree was built once. The nearest slave triangle f met within the
 * search distance makes e active when n_e . n_f < 0 (and so C_e lies on the
 * inner side of f); u = |C_e - I| is the penetration, the contact point is
 * C_k = C_e - lambda u n_e (eq. 3.45, 2.32), the normal force
 * F_n = max(0, F_c(u) + d A_k du/dt) (eq. 2.36-2.38, 3.48-3.50) acts on the
 * master against n_e, friction (eq. 2.39) against the master's tangential
 * velocity relative to the slave at C_k. Force and moment on MC1 are the
 * sums over elements (eq. 2.40-2.43), moments about the MC1 frame origin.
 * Two-pass mode (default) averages the MC1-master and TZ-master passes.
 *
 * Elements partly in contact (option partial_elements, off by default: a
 * quadrature refinement of the same element force, SPEC §6.1): where the contact boundary
 * crosses a master triangle, centroid x area misjudges the element (its
 * centroid may be just outside or just inside). The penetration along
 * -n_e is affine over the triangle against the plane of the slave
 * triangle f that the centroid's ray meets (ahead, u > 0, or behind, at a
 * gap g = -u within the triangle's circumradius-like size r_e = max
 * |V_i - C_e|, with n_e . n_f < 0 either way); its values at the three
 * vertices u_i = u + (V_i - C_e) . n_f / (n_e . n_f). When some u_i < 0
 * the element uses the part of the triangle with u > 0: area A+ (for A_k),
 * mean penetration U / A+ with U the exact integral of max(0, u) (so the
 * linear law gives c U exactly), and the pressure centroid of that part in
 * place of C_e. Elements whose vertices all penetrate are unchanged. It
 * halves or better the error of a sphere pressed into a plane at coarse
 * meshes (tests/test_contact.c prints both tables) and costs about a third
 * more time per evaluation (the rays also look r_e behind the centroid).
 *
 * Rim fade (option rim_fade, off by default; the pipeline's constants turn
 * it on): the patches are cartilage cropped near the other bone (SPEC §3),
 * so their rims are cuts, not the cartilage's end. By SPEC §6.1's rule an
 * element whose ray slides off the slave's rim while penetrating drops its
 * whole force at once, a jump that makes the integrator fail its error test
 * again and again (most of the failed steps of the phantom's flexion).
 * With a fade width w > 0, A_k is multiplied by the weights of the master
 * centroid's and of the hit point's distance from their surfaces' rims
 * (the vertices' distances from the boundary edges, interpolated over the
 * triangle): 0 at a rim, 1 from w inward, continuous between
 * (contact_rim.h). Elements farther than w from both rims are unchanged;
 * elements whose weight is 0 are not active.
 *
 * Units: mm, N, s, rad. No global state; evaluation allocates nothing and
 * cannot fail, so it is safe to call from an integrator's right-hand side. */
#ifndef SADDLE_CONTACT_H
#define SADDLE_CONTACT_H

#include <stddef.h>
#include <jansson.h>

#include "error.h"
#include "geom.h"
#include "mesh.h"

typedef enum { CONTACT_TWO_PASS = 0, CONTACT_MC1_MASTER = 1, CONTACT_TZ_MASTER = 2 } contact_mode;

typedef struct {
    int nonlinear;          /* 1: eq. 3.50 (default), 0: eq. 3.48 */
    contact_mode mode;      /* [two-pass] */
    double h;               /* layer thickness, mm */
    double c;               /* combined layer stiffness, N/mm^3 (eq. 3.46 from E, nu, h) */
    double lambda;          /* contact point position, eq. 3.45 */
    double tangent_fraction;/* of 2h, where the nonlinear law goes on its tangent */
    double damping;         /* d, N s/mm^3 (eq. 2.37) */
    double mu;              /* friction coefficient, 0 = off (eq. 2.39) */
    double vbar;            /* friction regularisation velocity, mm/s */
    double search_distance; /* longest ray, mm */
    int partial_elements;   /* 1: an element partly in contact integrates its penetration over the
                             * part in contact (see below); 0 (default): its centroid alone decides */
    double rim_fade;        /* mm; 0 (default): off. Else an element's force (and A_k) is weighed by
                             * contact_rim_weight of the distance from each surface's rim, at the master
                             * centroid and at the ray's hit on the slave (see below) */
    int lanes;              /* the passes' SIMD width: 0 (default) the widest the processor has (4 with
                             * AVX2, else 2), 2 the x86-64 baseline; the same bits either way */
} contact_params;

/* From the "contact" section of data/constants.json (units checked):
 * layer_thickness, youngs_modulus, poisson_ratio (c by eq. 3.46),
 * contact_point_lambda, tangent_continuation, damping,
 * friction_coefficient, friction_regularisation_velocity, and the
 * optional search_distance (mm; absent: 4h, twice the combined thickness
 * of the two layers). Nonlinear law, two-pass mode. */
sd_status contact_params_load(const json_t *constants, const char *where, contact_params *p, sd_error *err);
/* SD_EUSAGE naming the first parameter out of range. */
sd_status contact_params_check(const contact_params *p, sd_error *err);

/* One surface in its body frame: per face the centroid, unit normal
 * (eq. 3.3) and area, and the ray tree. Faces of zero area are never
 * master elements nor hit. m is not kept. SD_EDATA for a mesh without
 * faces or with non-finite coordinates (name starts the message). */
typedef struct contact_surface contact_surface;
sd_status contact_surface_new(const mesh *m, const char *name, contact_surface **out, sd_error *err);
void contact_surface_free(contact_surface *s);
size_t contact_surface_faces(const contact_surface *s);     /* faces of the mesh */

typedef struct {
    xform pose;             /* MC1 surface frame -> TZ surface frame: the pose of MC1 in TZ */
    vec3 v;                 /* velocity of the MC1 frame origin relative to TZ, TZ frame, mm/s */
    vec3 w;                 /* angular velocity of MC1 relative to TZ, MC1 frame, rad/s */
} contact_motion;

typedef struct {
    size_t active;          /* active elements (u > 0) */
    size_t tangent;         /* of those, beyond tangent_fraction 2h (on the tangent line) */
    double area;            /* contact area: sum of A_k over active elements, mm^2 */
    double max_pen;         /* largest u, mm */
    double mean_pen;        /* area-weighted mean u, mm */
    double normal_force;    /* sum of F_n, N */
    vec3 force, moment;     /* on MC1, TZ frame; moment about the MC1 frame origin (N, N mm) */
    vec3 force_mc1, moment_mc1; /* the same vectors in the MC1 frame */
    vec3 cop;               /* centre of pressure, TZ frame: sum F_n C_k / sum F_n (0 without force) */
} contact_result;

/* Temporal coherence (optional, for integrators that evaluate again and
 * again at nearby states): for each master element the cache remembers the
 * few slave triangles that may come within `radius` of its ray segment (a
 * conservative bound, contact_bvh_near_lb), each with a lower bound of its
 * distance from the segment, valid while a bound on how far any ray
 * segment has moved since stays below the radius. A valid entry replaces
 * the tree search by exact tests of those of its triangles that the
 * motion so far may have brought to the ray (none for an element near the
 * slave but not touching it): the same answer, bit for bit. Entries are
 * renewed as they expire. The cache belongs to one pair of surfaces;
 * results never depend on it. The simulations use a radius of 0.2 mm
 * (their steps move the rays by a few micrometres each). */
typedef struct contact_cache contact_cache;
sd_status contact_cache_new(const contact_surface *mc1, const contact_surface *tz, double radius, contact_cache **out,
                            sd_error *err);
void contact_cache_free(contact_cache *c);
/* threads 2: contact_eval with this cache shares its two passes' elements
 * between the caller's thread and a helper thread the cache owns (in
 * units that the two claim from either end until they meet; each unit
 * summed on its own and the units added in order whatever the threads,
 * so the results are the same bit for bit); the helper spins briefly
 * between evaluations: for one simulation on an otherwise idle machine,
 * not for many at once. 1 (the default): no helper. */
sd_status contact_cache_set_threads(contact_cache *c, int threads, sd_error *err);
/* Elements answered from the cache and elements that needed the tree. */
void contact_cache_stats(const contact_cache *c, size_t *warm, size_t *cold);

/* Evaluate at one state (cache may be NULL). total: the result of p->mode; in two-pass mode
 * force, moment, normal force and area are the means of the two passes,
 * active and tangent the sums of their elements, max_pen the larger,
 * mean_pen and cop over the elements of both. pass (may be NULL) gets each
 * pass separately ([0]: MC1 master, [1]: TZ master; forces on MC1 in both);
 * a pass the mode does not run is zeroed. */
void contact_eval(const contact_surface *mc1, const contact_surface *tz, const contact_params *p,
                  const contact_motion *m, contact_cache *cache, contact_result *total, contact_result pass[2]);

/* Per-element details of one pass (for tests and inspection), indexed by
 * the master mesh's faces. origin and dir are the ray (C_e and -n_e) in
 * the slave's body frame; slave_face is the nearest slave face the ray
 * meets within the search distance (-1: none) at distance t; active as
 * above, with u, F_n and C_k (slave frame) of an active element. */
typedef struct {
    double origin[3], dir[3];
    long slave_face;
    double t;
    int active, tangent;
    double u, fn, point[3];
    double area;            /* A_k of an active element: its area, or A+ when partial */
    int partial;            /* active, partly in contact (see above) */
} contact_element;
void contact_elements(const contact_surface *mc1, const contact_surface *tz, const contact_params *p,
                      const contact_motion *m, int mc1_master, contact_element *el);

#endif
