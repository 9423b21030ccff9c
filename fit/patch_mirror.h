/* V_S completed to be mirror-symmetric along the concave direction (an
 * option of the TZ frame, SPEC §4 step 2).
 *
 * V_S is where MC1 happens to lie close, so it covers one rim of the
 * saddle's concave valley further than the other, and where the TZ block
 * rounds off that lopsidedness places the vertex off along the valley:
 * on the phantom (seeds 1-9, with and without noise, quartic terms, no
 * window) -0.19 mm on average along z_TZ. Trimming V_S to be symmetric
 * would shrink the patch, and along the valley the vertex is the least
 * determined part of the fit (a turn about the concave centre of curvature
 * changes the patch only at third order), so trimming scatters it more
 * than it unbiases it. Completing does the opposite: given the fit on V_S,
 * a TZ vertex outside V_S is added when
 *   - its mirror image through the vertex along y_P, (x, -y) in the
 *     paraboloid frame, falls in a `bin` x `bin` mm cell of the xy-plane
 *     that a vertex of V_S occupies, and
 *   - it lies within `tol` mm of the fitted surface (along z_P),
 * i.e. the surface that continues the patch where its mirror image is
 * covered. On the phantom this adds about 5 % and brings the mean along
 * z_TZ to 0.00 mm (SD 0.07). */
#ifndef SADDLE_PATCH_MIRROR_H
#define SADDLE_PATCH_MIRROR_H

#include <stddef.h>
#include <stdint.h>
#include "articular.h"
#include "error.h"
#include "mesh.h"
#include "paraboloid.h"

/* The TZ vertex indices of V_S (vs, selected on tz) and the vertices that
 * complete it, ascending, in *index (malloc'd, *n of them; the caller
 * frees). bin, tol > 0 (mm). */
sd_status patch_mirror_complete(const mesh *tz, const artic_patch *vs, const parab_fit *f, double bin, double tol,
                                uint32_t **index, size_t *n, sd_error *err);

#endif
