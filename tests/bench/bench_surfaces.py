"""Surface benchmarks (issue 3, acceptance 7): voxel smoothing (box n = 7)
and marching cubes, all four labels of a volume, single thread, as
throughput in voxels/s (4 x the volume's voxels / time), next to
scipy.ndimage.uniform_filter and VTK's vtkFlyingEdges3D doing the same job.

Like is compared with like: our time is the library call measured inside
saddle-smooth / saddle-isosurface ("seconds" in their reports: no NIfTI or
PLY I/O), the peers' time is the call itself on data already in memory
(scipy: (label == L).astype(float32) + uniform_filter; VTK: Update() of
vtkFlyingEdges3D on the smoothed float volume, normals/gradients/scalars
off, one thread). Both sides get the full volume; ours restricts itself to
each label's bounding box (smoothing: the label box grown by the kernel
radius; marching cubes: the box of the voxels above the level, found by a
scan of the whole volume), which the *_region_fraction records report.
Volumes: the real bones voxelised to ~512^3 (0.0977 x 0.1625 x 0.1129 mm),
the real bones at the reference voxel size 0.34 x 0.38 x 0.34 mm
(147 x 219 x 170, the issue's scale), and the phantom's reference image."""
import json
import os
import shutil
import statistics
import subprocess
import time

import nibabel as nib
import numpy as np
from scipy import ndimage

import benchlib as B

work = os.path.join(B.TMP, "surfaces")
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
LABELS = (1, 2, 3, 4)


def ours(verb, args, report):
    subprocess.run([B.exe(verb)] + [str(a) for a in args] + ["--report", report], check=True,
                   stdout=subprocess.DEVNULL)
    return json.load(open(report))["summary"]


def bench_volume(tag, labels_path, runs, cost_ratio=False):
    lab = np.asarray(nib.load(labels_path).dataobj)
    nvox = int(lab.size)
    present = [L for L in LABELS if (lab == L).any()]
    work_n = len(present) * nvox
    shape = "x".join(map(str, lab.shape))

    # --- voxel smoothing, box n = 7 ---
    t_ours, region = [], 0
    for r in range(runs):
        tot = 0.0
        for L in present:
            s = ours("smooth", ["--label", L, "--box", 7, labels_path, os.path.join(work, "%s-s%d.nii" % (tag, L))],
                     os.path.join(work, "%s-s%d.json" % (tag, L)))
            tot += s["seconds"]
            if r == 0:
                region += int(np.prod([h - l for l, h in zip(s["region_lo"], s["region_hi"])]))
        t_ours.append(tot)

    def scipy_job():
        for L in present:
            ndimage.uniform_filter((lab == L).astype(np.float32), size=7, mode="constant", cval=0.0)

    t_peer = B.median_wall(scipy_job, runs)
    to = statistics.median(t_ours)
    B.record("smooth_box7_%dlabels_%s_%s_throughput_inprocess" % (len(present), tag, shape), work_n / to, "voxels/s",
             peer="scipy.ndimage.uniform_filter", peer_value=work_n / t_peer, runs=runs, higher_is_better=True)
    B.record("smooth_box7_%s_region_fraction" % tag, region / work_n, "1", runs=1)
    if cost_ratio:
        # acceptance 2: the cost does not depend on n (n = 7 at most 1.3 x n = 3)
        t3 = []
        for r in range(runs):
            t3.append(sum(ours("smooth", ["--label", L, "--box", 3, labels_path, os.path.join(work, "%s-b3.nii" % tag)],
                               os.path.join(work, "%s-b3.json" % tag))["seconds"] for L in present))
        B.record("smooth_%s_time_ratio_box7_over_box3_inprocess" % tag, to / statistics.median(t3), "1", runs=runs)

    # --- marching cubes on the smoothed volumes ---
    t_ours, cells = [], 0
    for r in range(runs):
        tot = 0.0
        for L in present:
            s = ours("isosurface", [os.path.join(work, "%s-s%d.nii" % (tag, L)), os.path.join(work, "%s-%d.ply" % (tag, L))],
                     os.path.join(work, "%s-i%d.json" % (tag, L)))
            tot += s["seconds"]
            if r == 0:
                cells += s["box_cells"]
        t_ours.append(tot)

    import vtk
    from vtk.util import numpy_support as ns
    vtk.vtkSMPTools.Initialize(1)
    vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(1)
    images = []
    for L in present:
        S = np.asarray(nib.load(os.path.join(work, "%s-s%d.nii" % (tag, L))).dataobj, dtype=np.float32)
        img = vtk.vtkImageData()
        img.SetDimensions(*S.shape)
        img.GetPointData().SetScalars(ns.numpy_to_vtk(S.ravel(order="F"), deep=1, array_type=vtk.VTK_FLOAT))
        images.append(img)
        del S
    t_peer = []
    for r in range(runs):
        tot = 0.0
        for img in images:
            fe = vtk.vtkFlyingEdges3D()
            fe.SetInputData(img)
            fe.SetValue(0, 0.5)
            fe.ComputeNormalsOff()
            fe.ComputeGradientsOff()
            fe.ComputeScalarsOff()
            t0 = time.perf_counter()
            fe.Update()
            tot += time.perf_counter() - t0
            del fe
        t_peer.append(tot)
    del images
    to, tp = statistics.median(t_ours), statistics.median(t_peer)
    B.record("marching_cubes_%dlabels_%s_%s_throughput_inprocess" % (len(present), tag, shape), work_n / to,
             "voxels/s", peer="vtkFlyingEdges3D (1 thread)", peer_value=work_n / tp, runs=runs, higher_is_better=True)
    B.record("marching_cubes_%s_region_fraction" % tag, cells / work_n, "1", runs=1)
    for f in os.listdir(work):
        if f.startswith(tag + "-"):
            os.remove(os.path.join(work, f))


real = os.path.join(B.SHARED, "data", "opensim-hand")
bones = ["%d=%s" % (i + 1, os.path.join(real, b + ".ply")) for i, b in enumerate(("tz", "mc1", "mc2", "mc3"))]
if os.path.isdir(real):
    big = os.path.join(work, "real512.nii.gz")
    B.run([B.exe("voxelize"), "--voxel", "0.0977,0.1625,0.1129", big] + bones)
    bench_volume("real512", big, min(B.RUNS, 3), cost_ratio=True)
    ref = os.path.join(work, "realref.nii.gz")
    B.run([B.exe("voxelize"), "--voxel", "0.34,0.38,0.34", ref] + bones)
    bench_volume("realref", ref, B.RUNS)

ph = os.path.join(work, "phantom")
B.run([B.exe("phantom"), "--seed", "1", ph])
phref = os.path.join(ph, "reference.nii.gz")
bench_volume("phantomref", phref, B.RUNS)
if not os.path.isdir(real):
    # no real bones: a 512^3 volume from the phantom's reference image, nearest-neighbour upsampled
    img = nib.load(phref)
    lab = np.asarray(img.dataobj)
    idx = [np.minimum((np.arange(512) * s / 512).astype(int), s - 1) for s in lab.shape]
    up = lab[np.ix_(*idx)]
    aff = img.affine.copy()
    aff[:3, :3] = aff[:3, :3] @ np.diag([s / 512 for s in lab.shape])
    big = os.path.join(work, "phantom512.nii.gz")
    nib.save(nib.Nifti1Image(up.astype(np.uint8), aff), big)
    bench_volume("phantom512", big, min(B.RUNS, 3), cost_ratio=True)
shutil.rmtree(work, ignore_errors=True)
