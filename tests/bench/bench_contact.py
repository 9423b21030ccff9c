"""Contact element benchmarks (issue 5 acceptance 6), timed inside
saddle-contact (--repeat: per-evaluation clock, no process start-up):

- a two-pass evaluation of the phantom's cartilage patches at the
  reference pose (made by the surface stages; analytic saddle patches of
  the same size if the stages are missing, said in the record names):
  cold (every ray searches the tree), warm (the coherence cache at this
  pose) and along an integrator-like path (a steady screw motion of
  0.002 deg + 0.002 mm per evaluation, cache on; its mean includes the
  evaluations that renew expired cache entries), and evaluations per second;
- the scaling with triangle count: the patches refined 1x, 4x, 16x
  (midpoint subdivision), cold and walk, with the growth exponent;
- Simbody's elastic foundation (peer-simbody-contact) on the same joint;
  Simbody takes closed meshes only, so the peer times the dilated,
  uncropped cartilage surfaces at the reference pose, and so do we there.

Everything human-readable goes to stderr; stdout carries only records."""
import json
import math
import os
import statistics
import subprocess
import sys

import numpy as np

import benchlib as B

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "peers"))
import contact_phantom as cp  # noqa: E402
import surface_tools as st  # noqa: E402


def say(*a):
    print(*a, file=sys.stderr, flush=True)


def timing(mc1, tz, pose, repeat, threads=1):
    """Medians over B.RUNS runs of saddle-contact --repeat: cold, warm, walk
    (medians of the evaluations) and walk_mean (us), cached fraction."""
    (res, out), = timing_rounds([(mc1, tz, repeat)], pose, threads)
    return res, out


def timing_rounds(cases, pose, threads=1):
    """timing() for several (mc1, tz, repeat) cases, their runs interleaved
    (round r runs every case once), so that the machine's busy and quiet
    spells fall on all of them alike: a list of (medians, last output)."""
    res = [{"cold": [], "warm": [], "walk": [], "walk_mean": [], "cached": []} for _ in cases]
    outs = [None] * len(cases)
    for _ in range(B.RUNS):
        for c, (mc1, tz, repeat) in enumerate(cases):
            p = subprocess.run([B.exe("contact"), "--repeat", str(repeat), "--threads", str(threads), mc1, tz, pose],
                               capture_output=True, text=True, check=True)
            out = outs[c] = json.loads(p.stdout)
            for k in ("cold", "warm", "walk"):
                res[c][k].append(out["timing"][k]["median_us"])
            res[c]["walk_mean"].append(out["timing"]["walk"]["mean_us"])
            res[c]["cached"].append(out["timing"]["walk"]["cached_fraction"])
    return [({k: statistics.median(v) for k, v in r.items()}, o) for r, o in zip(res, outs)]


def refine(v, f):
    """Midpoint subdivision: every triangle into four (same surface)."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    mid = len(v) + inv
    nf = len(f)
    m01, m12, m20 = mid[:nf], mid[nf:2 * nf], mid[2 * nf:]
    v2 = np.vstack([v, 0.5 * (v[uniq[:, 0]] + v[uniq[:, 1]])])
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    f2 = np.vstack([np.column_stack(x) for x in ((a, m01, m20), (b, m12, m01), (c, m20, m12), (m01, m12, m20))])
    return v2, f2


def saddle_patches(work):
    """Analytic stand-ins: the SPEC §10 saddles offset by the 1.2 mm layers, gridded like the phantom's patches."""
    def surf(fn, xs, zs, up):
        X, Z = np.meshgrid(xs, zs, indexing="xy")
        v = np.column_stack([X.ravel(), fn(X.ravel(), Z.ravel()), Z.ravel()])
        n = len(xs)
        f = []
        for j in range(len(zs) - 1):
            for i in range(n - 1):
                a = j * n + i
                q = (a, a + 1, a + n + 1, a + n)
                f += [(q[0], q[3], q[2]), (q[0], q[2], q[1])] if up else [(q[0], q[2], q[3]), (q[0], q[1], q[2])]
        return v, np.array(f)
    vt, ft = surf(lambda x, z: np.sqrt(400 - x * x) + z * z / 28 + 1.2, np.linspace(-8, 8, 29), np.linspace(-9, 9, 33),
                  True)
    vm, fm = surf(lambda x, z: np.sqrt(22.2 ** 2 - x * x) + z * z / 25.2 - 1.2, np.linspace(-7.5, 7.5, 25),
                  np.linspace(-8.5, 8.5, 29), False)
    out = {"patch_tz": os.path.join(work, "saddle_tz.ply"), "patch_mc1": os.path.join(work, "saddle_mc1.ply"),
           "pose": os.path.join(work, "saddle_pose.json")}
    st.write_ply(out["patch_tz"], vt, ft)
    st.write_ply(out["patch_mc1"], vm, fm)
    cp.write_pose(out["pose"], np.eye(4))
    return out


def main():
    work = os.path.join(B.TMP, "contact")
    os.makedirs(work, exist_ok=True)
    surf, why = cp.phantom_surfaces(os.path.join(work, "phantom"), log=say)
    if surf is None:
        say("contact bench: phantom surfaces unavailable (%s); analytic saddle patches instead" % why)
        surf, tag = saddle_patches(work), "analytic_saddle_patches"
    else:
        tag = "phantom_patches"
    vm, fm = st.read_ply(surf["patch_mc1"])
    vt, ft = st.read_ply(surf["patch_tz"])
    n0 = len(fm) + len(ft)
    t, out = timing(surf["patch_mc1"], surf["patch_tz"], surf["pose"], 2000)
    say("contact bench: %s, MC1 %d + TZ %d faces, %d active elements, |F| %.3f N" %
        (tag, len(fm), len(ft), out["active_elements"], out["force_magnitude_N"]))
    B.record("contact_2pass_%s_reference_pose_cold" % tag, t["cold"], "us")
    B.record("contact_2pass_%s_reference_pose_warm_cache" % tag, t["warm"], "us")
    B.record("contact_2pass_%s_integrator_path_median" % tag, t["walk"], "us")
    B.record("contact_2pass_%s_integrator_path_mean" % tag, t["walk_mean"], "us")
    B.record("contact_2pass_%s_integrator_path_throughput" % tag, 1e6 / t["walk_mean"], "evaluations/s",
             higher_is_better=True)
    say("  integrator path: %.1f%% of the elements answered by the cache" % (100 * t["cached"]))
    B.record("contact_2pass_%s_cold_throughput" % tag, 1e6 / t["cold"], "evaluations/s", higher_is_better=True)
    t2, _ = timing(surf["patch_mc1"], surf["patch_tz"], surf["pose"], 2000, threads=2)
    B.record("contact_2pass_%s_warm_cache_two_threads" % tag, t2["warm"], "us", peer="one thread",
             peer_value=t["warm"])
    B.record("contact_2pass_%s_integrator_path_mean_two_threads" % tag, t2["walk_mean"], "us", peer="one thread",
             peer_value=t["walk_mean"])

    # scaling with triangle count
    meshes = [(vm, fm, vt, ft)]
    for _ in range(2):
        a, b, c, d = meshes[-1]
        meshes.append(refine(a, b) + refine(c, d))
    cases = []
    for k, (a, b, c, d) in enumerate(meshes):
        factor = 4 ** k
        pm, pt = os.path.join(work, "ref%d_mc1.ply" % factor), os.path.join(work, "ref%d_tz.ply" % factor)
        st.write_ply(pm, a, b)
        st.write_ply(pt, c, d)
        cases.append((pm, pt, max(20, 2000 // factor)))
    base = None
    for k, ((tk, _), (a, b, c, d)) in enumerate(zip(timing_rounds(cases, surf["pose"]), meshes)):
        factor = 4 ** k
        n = len(b) + len(d)
        B.record("contact_2pass_%s_refined_%dx_cold" % (tag, factor), tk["cold"], "us")
        B.record("contact_2pass_%s_refined_%dx_path_mean" % (tag, factor), tk["walk_mean"], "us")
        if base is None:
            base = (n, tk)
        else:
            for mode in ("cold", "walk_mean"):
                ex = math.log(tk[mode] / base[1][mode]) / math.log(n / base[0])
                nlogn = (n * math.log(n)) / (base[0] * math.log(base[0]))
                say("  %dx refined (%d faces) %s: %.1f us, %.2fx the 1x time (n log n: %.2fx), exponent %.2f" %
                    (factor, n, mode, tk[mode], tk[mode] / base[1][mode], nlogn, ex))
            B.record("contact_2pass_%s_refined_%dx_cost_growth_vs_nlogn" % (tag, factor),
                     (tk["cold"] / base[1]["cold"]) / ((n * math.log(n)) / (base[0] * math.log(base[0]))), "ratio")

    # Simbody peer on the closed cartilage surfaces
    if "cart_mc1" in surf and os.access(cp.exe("peer-simbody-contact"), os.X_OK):
        tc, oc = timing(surf["cart_mc1"], surf["cart_tz"], surf["pose"], 200)
        ps = [cp.run_simbody(surf["cart_mc1"], surf["cart_tz"], surf["pose"], repeat=10) for _ in range(B.RUNS)]
        sb = statistics.median(p["median_us"] for p in ps)
        say("  closed cartilage surfaces (MC1 %d + TZ %d faces): saddle |F| %.4f N (nonlinear law; the forces are "
            "compared in test_contact_simbody); Simbody %.0f us per evaluation" % (oc["mc1_faces"], oc["tz_faces"],
                                                                             oc["force_magnitude_N"], sb))
        B.record("contact_2pass_phantom_closed_cartilage_cold", tc["cold"], "us", peer="simbody-3.7-elastic-foundation",
                 peer_value=sb)
        B.record("contact_2pass_phantom_closed_cartilage_path_mean", tc["walk_mean"], "us",
                 peer="simbody-3.7-elastic-foundation", peer_value=sb)
    else:
        say("contact bench: Simbody peer not timed (%s)" % ("no closed phantom surfaces" if "cart_mc1" not in surf
                                                           else "peer-simbody-contact not built"))
    say("contact bench: target 50 us per two-pass evaluation of the phantom patches at the reference pose (issue 5 "
        "acceptance 6): %.1f us with the cache warm (%s), %.0f us from cold, %.1f us (median) along the integrator "
        "path; load average %.2f (this bench is 1 of it)" %
        (t["warm"], "within" if t["warm"] <= 50 else "OVER", t["cold"], t["walk"], os.getloadavg()[0]))


if __name__ == "__main__":
    main()
