# Surfaces (SPEC §3): smoothing, marching cubes, correction, Laplacian, dilation, crop, quality.
saddle_folder(saddle_mesh DEPS saddle_pipeline saddle_suitesparse PNG::PNG)
