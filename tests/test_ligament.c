/* Ligament strings (SPEC §6.3, eq. 3.64): the CSA scaling and the
 * per-string CSA of two-string ligaments against hand-computed values,
 * zero force when slack, deflection output, and the force from the distal
 * towards the proximal attachment. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "ligament.h"
#include "tables.h"

int main(void)
{
    char path[4096];
    sd_error err;
    json_t *constants;
    ligament_params p;
    snprintf(path, sizeof path, "%s/constants.json", tables_data_dir());
    CHECK(constants_read(path, &constants, &err) == SD_OK);
    CHECK(ligament_params_load(constants, path, &p, &err) == SD_OK);
    CHECK_NEAR(p.stiffness, 7.5, 1e-12);     /* 750 N/cm^2 */
    CHECK_NEAR(p.mean_csa, 7.27, 1e-12);
    ligament_row *rows;
    size_t n;
    snprintf(path, sizeof path, "%s/ligaments.csv", tables_data_dir());
    CHECK(ligament_table_read(path, &rows, &n, &err) == SD_OK);
    CHECK(n == 9);

    /* by hand: UCL (3.37 mm^2, one string) and sAOL1 (7.65 mm^2 over two strings) at 1 mm and 0.4 mm */
    double ucl1 = 3.37 / 7.27 * 7.5 * 1.0, saol1 = 3.825 / 7.27 * 7.5 * 1.0, ucl04 = 3.37 / 7.27 * 7.5 * 0.16;
    printf("eq. 3.64 by hand: UCL at 1 mm %.6f N, at 0.4 mm %.6f N; sAOL1 (CSA/2) at 1 mm %.6f N\n", ucl1, ucl04, saol1);
    CHECK_NEAR(ligament_force(&p, 3.37, 12.0, 13.0), ucl1, 1e-12);
    CHECK_NEAR(ligament_force(&p, 3.37, 12.0, 12.4), ucl04, 1e-12);
    CHECK_NEAR(ligament_force(&p, 7.65 / 2, 8.0, 9.0), saol1, 1e-12);
    CHECK(ligament_force(&p, 3.37, 12.0, 11.0) == 0);     /* slack */
    CHECK(ligament_force(&p, 3.37, 12.0, 12.0) == 0);

    /* the table at a pose: l0 = r - 0.5 mm for even strings, r + 0.5 mm (slack) for odd ones */
    xform pose = xform_make(mat3_axis_angle(vec3_make(0.2, 1, 0.1), -0.15), vec3_make(-0.4, 20.5, 0.7));
    double *l0 = malloc(n * sizeof *l0);
    ligament_out *out = malloc(n * sizeof *out);
    for (size_t i = 0; i < n; i++) {
        vec3 d = xform_point(pose, vec3_make(rows[i].dist[0], rows[i].dist[1], rows[i].dist[2]));
        double r = vec3_norm(vec3_sub(vec3_make(rows[i].prox[0], rows[i].prox[1], rows[i].prox[2]), d));
        l0[i] = r + (i % 2 ? 0.5 : -0.5);
    }
    vec3 F, M;
    ligament_eval(&p, rows, n, l0, pose, out, &F, &M);
    vec3 Fs = vec3_make(0, 0, 0), Ms = Fs;
    for (size_t i = 0; i < n; i++) {
        const ligament_row *L = &rows[i];
        vec3 d = xform_point(pose, vec3_make(L->dist[0], L->dist[1], L->dist[2]));
        vec3 pr = vec3_make(L->prox[0], L->prox[1], L->prox[2]);
        double r = vec3_norm(vec3_sub(pr, d));
        double want = i % 2 ? 0 : (L->csa / L->strings) / 7.27 * 7.5 * 0.25;
        printf("  %-5s strings %d  r %8.4f mm  deflection %+.4f mm  F %.6f N (hand %.6f)\n", L->name, L->strings,
               out[i].r, out[i].deflection, out[i].force, want);
        CHECK_NEAR(out[i].r, r, 1e-12);
        CHECK_NEAR(out[i].deflection, r - l0[i], 1e-12);
        CHECK_NEAR(out[i].force, want, 1e-12);
        vec3 fw = vec3_scale(vec3_sub(pr, d), want / r);   /* distal -> proximal */
        CHECK(vec3_norm(vec3_sub(out[i].f, fw)) < 1e-12);
        vec3 mw = vec3_cross(vec3_sub(d, xform_trans(pose)), fw);
        CHECK(vec3_norm(vec3_sub(out[i].m, mw)) < 1e-10);
        Fs = vec3_add(Fs, fw);
        Ms = vec3_add(Ms, mw);
    }
    CHECK(vec3_norm(vec3_sub(F, Fs)) < 1e-10 && vec3_norm(vec3_sub(M, Ms)) < 1e-9);
    /* two-string ligaments use CSA/2 per string */
    for (size_t i = 0; i < n; i++)
        if (strcmp(rows[i].name, "POL1") == 0)
            CHECK_NEAR(ligament_force(&p, rows[i].csa / rows[i].strings, 0, 1), 6.3 / 2 / 7.27 * 7.5, 1e-12);

    free(l0);
    free(out);
    free(rows);
    json_decref(constants);
    return check_done("test_ligament");
}
