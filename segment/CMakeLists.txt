# Label volumes: phantom subjects, mesh voxelisation, volume summaries.
saddle_folder(saddle_segment DEPS saddle_pipeline)
