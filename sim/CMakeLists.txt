# Force elements, model, equilibrium, simulation (SPEC §5-7). CGAL only for
# contact_cgal.cpp, the reference implementation of the contact's ray queries.
saddle_folder(saddle_sim DEPS saddle_fit saddle_sundials PkgConfig::NLOPT CGAL::CGAL)
# The contact pass is every simulation's hot loop: -O3 there (3 % fewer instructions per warm
# evaluation than -O2, the same results: no fast-math, and no FMA in its targets).
set_source_files_properties(contact.c PROPERTIES COMPILE_OPTIONS "-O3")
