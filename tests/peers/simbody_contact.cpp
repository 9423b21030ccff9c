// peer-simbody-contact: the same contact evaluated by Simbody's elastic
// foundation (CompliantContactSubsystem + ContactTrackerSubsystem with two
// ContactGeometry::TriangleMesh surfaces; the generator for a mesh pair is
// ContactForceGenerator::ElasticFoundation). Closed meshes only.
//
// Stiffness matching. Simbody 3.7's elastic foundation takes a material
// stiffness k in pressure per unit strain and, per ContactSurface, the
// thickness h of the elastic layer (strain = deformation / h); for a mesh
// pair each mesh's springs sit at its faces inside the other body, and the
// two meshes' estimates are averaged. Two equal layers of E, nu, h with
// k = ContactMaterial::calcConfinedCompressionStiffness(E, nu) =
// E(1-nu)/((1+nu)(1-2nu)) are in series, k/(2h) per unit area: exactly the
// thesis's layer stiffness c of eq. 3.46. The peer test checks this on flat
// boxes (F = c A delta) before comparing anything else.
//
// Usage: peer-simbody-contact MC1.ply TZ.ply POSE.json E_MPa NU H_MM [REPEAT]
//   Prints JSON: force and moment on MC1 (TZ frame; moment about the MC1
//   origin, N mm), the number of contacts, and with REPEAT the median
//   microseconds of one force evaluation (pose set, realized to Dynamics).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "Simbody.h"

extern "C" {
#include "jsonio.h"
#include "mesh.h"
}

using namespace SimTK;

static const double MM = 1e-3;   // Simbody runs in SI

static PolygonalMesh to_simbody(const mesh &m)
{
    PolygonalMesh pm;
    for (size_t i = 0; i < m.nv; i++)
        pm.addVertex(Vec3(m.v[3 * i], m.v[3 * i + 1], m.v[3 * i + 2]) * MM);
    for (size_t f = 0; f < m.nf; f++) {
        Array_<int> face(3);
        for (int k = 0; k < 3; k++)
            face[k] = (int)m.f[3 * f + k];
        pm.addFace(face);
    }
    return pm;
}

int main(int argc, char **argv)
{
    if (argc < 7 || argc > 8) {
        std::fprintf(stderr, "usage: peer-simbody-contact MC1.ply TZ.ply POSE.json E_MPa NU H_MM [REPEAT]\n");
        return 2;
    }
    sd_error err;
    mesh mc1 = {}, tz = {};
    json_t *pose_json = nullptr;
    double a[16];
    if (mesh_read(argv[1], &mc1, &err) || mesh_read(argv[2], &tz, &err) || jsonio_read(argv[3], &pose_json, &err) ||
        jsonio_matrix4(pose_json, "matrix", a, argv[3], &err)) {
        std::fprintf(stderr, "peer-simbody-contact: %s\n", err.msg);
        return 3;
    }
    const double E = std::atof(argv[4]) * 1e6, nu = std::atof(argv[5]), h = std::atof(argv[6]) * MM;   // SI
    const int repeat = argc == 8 ? std::atoi(argv[7]) : 0;
    try {
        MultibodySystem system;
        SimbodyMatterSubsystem matter(system);
        ContactTrackerSubsystem tracker(system);
        CompliantContactSubsystem contact(system, tracker);
        // no dissipation, no friction: the static normal force only
        ContactMaterial material(ContactMaterial::calcConfinedCompressionStiffness(E, nu), 0, 0, 0, 0);
        matter.Ground().updBody().addContactSurface(
            Transform(), ContactSurface(ContactGeometry::TriangleMesh(to_simbody(tz)), material, h));
        Body::Rigid body(MassProperties(0.027, Vec3(0), UnitInertia(1e-4)));
        body.addContactSurface(Transform(), ContactSurface(ContactGeometry::TriangleMesh(to_simbody(mc1)), material, h));
        MobilizedBody::Free mob(matter.Ground(), Transform(), body, Transform());
        system.realizeTopology();
        State state = system.getDefaultState();
        Mat33 R;
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++)
                R(i, j) = a[4 * i + j];
        Transform X(Rotation(R, true), Vec3(a[3], a[7], a[11]) * MM);
        mob.setQToFitTransform(state, X);
        system.realize(state, Stage::Dynamics);
        const SpatialVec &f = system.getRigidBodyForces(state, Stage::Dynamics)[mob.getMobilizedBodyIndex()];
        Vec3 M = f[0] / MM, F = f[1];   // N mm about the body origin, N; ground = TZ frame
        int n = contact.getNumContactForces(state);
        std::vector<double> times;
        for (int r = 0; r < repeat; r++) {
            auto t0 = std::chrono::steady_clock::now();
            mob.setQToFitTransform(state, X);   // invalidates Position and above
            system.realize(state, Stage::Dynamics);
            auto t1 = std::chrono::steady_clock::now();
            times.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
        }
        std::printf("{\"force_N\": [%.17g, %.17g, %.17g], \"moment_Nmm\": [%.17g, %.17g, %.17g], \"contacts\": %d, "
                    "\"mc1_faces\": %zu, \"tz_faces\": %zu",
                    F[0], F[1], F[2], M[0], M[1], M[2], n, mc1.nf, tz.nf);
        if (!times.empty()) {
            std::sort(times.begin(), times.end());
            std::printf(", \"repeat\": %d, \"median_us\": %.17g, \"min_us\": %.17g", repeat, times[times.size() / 2],
                        times[0]);
        }
        std::printf("}\n");
    } catch (const std::exception &e) {
        std::fprintf(stderr, "peer-simbody-contact: Simbody: %s\n", e.what());
        return 1;
    }
    json_decref(pose_json);
    mesh_free(&mc1);
    mesh_free(&tz);
    return 0;
}
