/* data/ tables and constants: read, checked against SPEC §6.4 values, and
 * malformed tables rejected with messages that name file, row and column. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "csvio.h"
#include "tables.h"

static void write_file(const char *path, const char *text)
{
    FILE *fp = fopen(path, "w");
    fputs(text, fp);
    fclose(fp);
}

static const ligament_row *find_lig(const ligament_row *r, size_t n, const char *name)
{
    for (size_t i = 0; i < n; i++)
        if (strcmp(r[i].name, name) == 0)
            return &r[i];
    return NULL;
}

static const muscle_row *find_mus(const muscle_row *r, size_t n, const char *name)
{
    for (size_t i = 0; i < n; i++)
        if (strcmp(r[i].name, name) == 0)
            return &r[i];
    return NULL;
}

int main(void)
{
    char path[4096];
    sd_error err;
    const char *data = tables_data_dir();

    ligament_row *lig;
    size_t nl;
    snprintf(path, sizeof path, "%s/ligaments.csv", data);
    CHECK(ligament_table_read(path, &lig, &nl, &err) == SD_OK);
    CHECK(nl == 9);
    const ligament_row *s1 = find_lig(lig, nl, "sAOL1"), *ucl = find_lig(lig, nl, "UCL");
    CHECK(s1 && s1->strings == 2 && strcmp(s1->group, "sAOL") == 0);
    CHECK(ucl && ucl->strings == 1);
    if (ucl) {
        CHECK_NEAR(ucl->prox[1], 16.6614, 1e-12);
        CHECK_NEAR(ucl->dist[0], 11.8596, 1e-12);
        CHECK_NEAR(ucl->csa, 3.37, 1e-12);
    }
    free(lig);

    muscle_row *mus;
    size_t nm;
    snprintf(path, sizeof path, "%s/muscles.csv", data);
    CHECK(muscle_table_read(path, &mus, &nm, &err) == SD_OK);
    CHECK(nm == 11);
    const muscle_row *fpl = find_mus(mus, nm, "FPL"), *ad3 = find_mus(mus, nm, "AD3");
    CHECK(fpl && fabs(fpl->ia - 0.24) < 1e-12 && fabs(fpl->l0 - 168) < 1e-12 && fabs(fpl->pcsa - 208) < 1e-12);
    CHECK(ad3 && strcmp(ad3->muscle, "AD") == 0 && strcmp(ad3->pair, "AD34") == 0 && fabs(ad3->pcsa - 97) < 1e-12);
    free(mus);

    /* Layer stiffness eq. 3.46 from the constants gives c ~ 1 N/mm^3 (eq. 3.47). */
    json_t *k;
    snprintf(path, sizeof path, "%s/constants.json", data);
    CHECK(constants_read(path, &k, &err) == SD_OK);
    double E = 0, nu = 0, h = 0, S = 0;
    CHECK(constants_value(k, "contact", "youngs_modulus", "MPa", &E, path, &err) == SD_OK);
    CHECK(constants_value(k, "contact", "poisson_ratio", "1", &nu, path, &err) == SD_OK);
    CHECK(constants_value(k, "contact", "layer_thickness", "mm", &h, path, &err) == SD_OK);
    CHECK_NEAR(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu) * 2 * h), 0.99615, 1e-5);
    CHECK(constants_value(k, "muscle", "specific_tension", "N/mm^2", &S, path, &err) == SD_OK);
    CHECK_NEAR(S, 0.354, 1e-12);
    CHECK(constants_value(k, "muscle", "specific_tension", "N/cm^2", &S, path, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "expected \"N/cm^2\"") != NULL);
    CHECK(constants_value(k, "muscle", "nonexistent", "1", &S, path, &err) == SD_EDATA);
    json_decref(k);

    /* Malformed tables. */
    const char *tmp = getenv("SADDLE_TMP") ? getenv("SADDLE_TMP") : "/tmp";
    snprintf(path, sizeof path, "%s/bad_muscles.csv", tmp);
    write_file(path, "name,muscle,pair,prox_x_mm,prox_y_mm,prox_z_mm,dist_x_mm,dist_y_mm,dist_z_mm,pcsa_mm2,l0_mm,i_a\n"
                     "FPL,FPL,,1,2,3,4,5,6,208,0.24,168\n");
    CHECK(muscle_table_read(path, &mus, &nm, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "i_a must be in (0, 1)") != NULL && strstr(err.msg, path) == err.msg);
    write_file(path, "name,muscle,pair,prox_x_mm\nFPL,FPL,,x\n");
    CHECK(muscle_table_read(path, &mus, &nm, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "\"x\" is not a number") != NULL);
    write_file(path, "a,b\n1,2,3\n");
    csv_table t;
    CHECK(csv_read(path, &t, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "has 3 fields") != NULL);
    printf("message: %s\n", err.msg);
    write_file(path, "# only a comment\n");
    CHECK(csv_read(path, &t, &err) == SD_EDATA);
    CHECK(csv_read("/nonexistent/x.csv", &t, &err) == SD_EDATA);
    remove(path);
    return check_done("test_tables");
}
