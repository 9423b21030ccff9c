/* libFuzzer target: the mesh reader. PLY goes through our own parser
 * (mesh_io.c); input that is not PLY is also handed to assimp as STL, which
 * exercises assimp's loaders and our scene conversion and exact-position
 * weld. Every mesh that reads is validated, checked for topology, and gets
 * normals and 1-rings. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "mesh.h"

static void exercise(const mesh *m)
{
    sd_error err;
    mesh_topology t;
    if (mesh_validate(m, "fuzz", &err) != SD_OK)
        return;
    mesh_topology_check(m, &t, &err);
    mesh c;
    if (mesh_copy(m, &c, &err) != SD_OK)
        return;
    mesh_compute_normals(&c, &err);
    mesh_rings r;
    if (mesh_rings_build(&c, &r, &err) == SD_OK)
        mesh_rings_free(&r);
    mesh_free(&c);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mesh m;
    sd_error err;
    if (mesh_read_memory(data, size, "ply", &m, &err) == SD_OK) {
        exercise(&m);
        mesh_free(&m);
    }
    if (size >= 3 && memcmp(data, "ply", 3) != 0 && mesh_read_memory(data, size, "stl", &m, &err) == SD_OK) {
        exercise(&m);
        mesh_free(&m);
    }
    return 0;
}
