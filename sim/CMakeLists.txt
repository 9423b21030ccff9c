# Force elements, model, equilibrium, simulation (SPEC §5-7).
saddle_folder(saddle_sim DEPS saddle_fit saddle_sundials PkgConfig::NLOPT)
