/* Non-finite voxels in a float NIfTI file. libnifti's reader replaces NaN
 * and infinity in float data by 0 (so volume_read() cannot see them); the
 * stages that take float volumes (saddle-isosurface) check the file's raw
 * data first, so that such a volume is an error (issue 3, acceptance 8)
 * rather than silently changed. */
#ifndef SADDLE_NIFTI_FINITE_H
#define SADDLE_NIFTI_FINITE_H

#include "error.h"

/* SD_EDATA "<path>: non-finite value (nan) at voxel (i, j, k)" for the first
 * NaN or infinity in a float32 / float64 NIfTI-1 or NIfTI-2 file; SD_OK for
 * other data types, for a clean file and for a file libnifti cannot read
 * (volume_read() reports that). SD_EFAIL on a read error. */
sd_status nifti_check_finite(const char *path, sd_error *err);

#endif
