# Code every stage shares: errors, CLI conventions, atomic writes, JSON/CSV,
# geometry, NIfTI volumes, meshes.
saddle_folder(saddle_pipeline DEPS PkgConfig::JANSSON PkgConfig::ASSIMP saddle_nifti ZLIB::ZLIB m)
