# Force elements, model, equilibrium, simulation (SPEC §5-7). CGAL only for
# contact_cgal.cpp, the reference implementation of the contact's ray queries.
saddle_folder(saddle_sim DEPS saddle_fit saddle_sundials PkgConfig::NLOPT CGAL::CGAL)
