# Maximum Cartesian velocity: the small linear programs of paper section IV and the estimates
# (velocity.cpp: API, input checks, estimates; velocity_closed_form.cpp: closed forms;
# velocity_simplex.cpp: the programs for the simplex of box_lp.cpp).
# NLopt is a test/bench reference only and must not be linked here.
add_library(safetymap_velocity box_lp.cpp velocity.cpp velocity_closed_form.cpp velocity_simplex.cpp)
target_link_libraries(safetymap_velocity PUBLIC safetymap_common)
safetymap_warnings(safetymap_velocity)
# The LP kernel runs fixed-length row loops (rows padded to multiples of 8): -O3 unrolls and
# vectorises them.
set_source_files_properties(box_lp.cpp PROPERTIES COMPILE_OPTIONS "$<$<NOT:$<CONFIG:Debug>>:-O3>")
