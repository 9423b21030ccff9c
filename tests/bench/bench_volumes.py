"""Foundation benchmarks: phantom generation, ingest of a label volume (with
nibabel + scipy.ndimage doing the same job as the peer) and voxelisation of
the real bone meshes."""
import os
import shutil

import nibabel as nib
import numpy as np
from scipy import ndimage

import benchlib as B

work = os.path.join(B.TMP, "volumes")
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)
ph = os.path.join(work, "phantom")

t = B.median_command([B.exe("phantom"), "--seed", "1", ph], runs=3)
B.record("phantom_generation_wall", t, "s", runs=3)

ref = os.path.join(ph, "reference.nii.gz")
nvox = int(np.prod(nib.load(ref).shape[:3]))
out = os.path.join(work, "ingested.nii.gz")
t = B.median_command([B.exe("ingest"), "--bones", "tz,mc1,mc2,mc3", ref, out])


def peer_ingest():
    img = nib.load(ref)
    lab = np.asanyarray(img.dataobj).astype(np.uint16)
    keep = np.zeros_like(lab)
    for L in (1, 2, 3, 4):
        cc, n = ndimage.label(lab == L)
        if n:
            sizes = np.bincount(cc.ravel())
            sizes[0] = 0
            keep[cc == sizes.argmax()] = L
    keep = np.pad(keep, 1)
    aff = img.affine.copy()
    aff[:3, 3] -= aff[:3, :3] @ np.ones(3)
    nib.save(nib.Nifti1Image(keep.astype(np.uint8), aff), os.path.join(work, "peer.nii.gz"))


tp = B.median_wall(peer_ingest)
B.record("ingest_reference_throughput", nvox / t, "voxels/s", peer="nibabel+scipy.ndimage.label",
         peer_value=nvox / tp, higher_is_better=True)

real = os.path.join(B.SHARED, "data", "opensim-hand")
if os.path.isdir(real):
    vout = os.path.join(work, "real.nii.gz")
    cmd = [B.exe("voxelize"), "--voxel", "0.34,0.38,0.34", vout] + \
          [f"{i + 1}={os.path.join(real, b + '.ply')}" for i, b in enumerate(("tz", "mc1", "mc2", "mc3"))]
    t = B.median_command(cmd)
    n = int(np.prod(nib.load(vout).shape[:3]))
    B.record("voxelize_real_bones_throughput", n / t, "voxels/s")
