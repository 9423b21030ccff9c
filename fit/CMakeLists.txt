# Bone frames and pose estimation (SPEC §4).
saddle_folder(saddle_fit DEPS saddle_mesh PkgConfig::NLOPT)
