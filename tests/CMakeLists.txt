find_package(Catch2 2 REQUIRED)
include(Catch)

# Catch2's main, compiled once.
add_library(hetnet_catch_main OBJECT catch_main.cpp)
target_link_libraries(hetnet_catch_main PUBLIC Catch2::Catch2)

add_executable(hetnet-tests
  test_tape.cpp
  test_ops.cpp
  test_nn.cpp
  test_optim.cpp
  test_env.cpp
  test_fire.cpp
  test_game.cpp
  test_metrics.cpp
  test_graph.cpp
  test_hetgat.cpp
  test_checkpoint.cpp
  test_hetnet.cpp
  test_commnet.cpp
  test_train.cpp
  test_io.cpp
  test_fuzz.cpp
  test_debian.cpp
  test_rgcn.cpp
  test_comm.cpp
  test_blocks.cpp
  test_loader.cpp
  test_hgt.cpp
  test_han.cpp
  test_generic_ops.cpp
  test_parallel.cpp
)
# the config-file reader (fuzzed in-process) and the Debian example's archive reader
target_link_libraries(hetnet-tests PRIVATE hetnet_catch_main hetnetmarl hetnetcliconfig example-debian-archive Catch2::Catch2)
target_compile_definitions(hetnet-tests PRIVATE HETNET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(hetnet-tests PRIVATE ${HETNET_WARNINGS})
catch_discover_tests(hetnet-tests)

# The CLI: exit codes and one-line errors.
add_test(NAME cli_help COMMAND hetnet --help)
add_test(NAME cli_unknown_subcommand COMMAND hetnet no-such-command)
set_tests_properties(cli_unknown_subcommand PROPERTIES WILL_FAIL TRUE)
add_test(NAME cli_errors COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_errors.sh $<TARGET_FILE:hetnet>)
add_test(NAME cli_files COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_files.sh $<TARGET_FILE:hetnet>)
add_test(NAME cli_fuzz_rundir COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_fuzz_rundir.sh $<TARGET_FILE:hetnet> 40)
# A whole run through the CLI: train two tiny epochs, resume to three, evaluate the checkpoint.
add_test(NAME cli_train_resume_eval COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_train.sh $<TARGET_FILE:hetnet>)

# The reuse example trains to its accuracy threshold.
add_test(NAME example_node_classification COMMAND example-node-classification)
add_test(NAME example_node_classification_hgt COMMAND example-node-classification hgt)
add_test(NAME example_your_own_gnn COMMAND example-your-own-gnn)
add_test(NAME example_minibatch_gnn COMMAND example-minibatch-gnn)
# The graph benchmarks' own checks (each case is verified before it is timed: a loss that falls,
# outputs of the right shape, a gradient), on small sizes; not a measurement.
if(TARGET hetnet-bench)
  add_test(NAME bench_graph_cases_checked
           COMMAND hetnet-bench fullgraph minibatch --quick --threads 1 --min-runs 1 --min-seconds 0)
endif()
add_test(NAME example_your_own_game COMMAND example-your-own-game)
add_test(NAME example_your_own_game_refuses COMMAND example-your-own-game --doors 1)
set_tests_properties(example_your_own_game_refuses PROPERTIES WILL_FAIL TRUE)
# The Debian example on the committed sample of `apt-cache dumpavail` (the real format).
add_test(NAME example_debian_sections
         COMMAND example-debian-sections ${PROJECT_SOURCE_DIR}/examples/data/dumpavail_sample.txt --epochs 30 --mlp-epochs 100)
set_tests_properties(example_debian_sections PROPERTIES
                     PASS_REGULAR_EXPRESSION "HetGAT on the graph +[0-9.]+ +[0-9.]+")
add_test(NAME example_options_refused
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/example_errors.sh $<TARGET_FILE:example-debian-sections>
                 $<TARGET_FILE:example-debian-links> ${PROJECT_SOURCE_DIR}/examples/data/dumpavail_sample.txt
                 $<TARGET_FILE:example-node-classification> $<TARGET_FILE:example-your-own-gnn>
                 $<TARGET_FILE:example-minibatch-gnn>)
add_test(NAME example_debian_links
         COMMAND example-debian-links ${PROJECT_SOURCE_DIR}/examples/data/dumpavail_sample.txt --steps 40 --batch 64)
set_tests_properties(example_debian_links PROPERTIES
                     PASS_REGULAR_EXPRESSION "R-GCN on sampled neighbourhoods +[0-9.]+ +[0-9.]+")

# Reuse: install the package into a scratch prefix and build a consumer against it.
if(NOT HETNET_SANITIZE)
  add_test(NAME install_and_consume
           COMMAND ${CMAKE_COMMAND}
                   -DBUILD_DIR=${CMAKE_BINARY_DIR}
                   -DCONSUMER_SRC=${CMAKE_CURRENT_SOURCE_DIR}/consumer
                   -DWORK_DIR=${CMAKE_BINARY_DIR}/consumer-test
                   -DNATIVE=${HETNET_NATIVE}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
endif()

# Data-parallel training and sweeps over MPI (mpirun -np 2), or a skip saying why.
if(HETNET_WITH_MPI)
  add_test(NAME cli_mpi COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_mpi.sh $<TARGET_FILE:hetnet>)
  # Open MPI's own allocations at exit are not ours to answer for
  set_tests_properties(cli_mpi PROPERTIES ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0" TIMEOUT 600)
else()
  add_test(NAME cli_mpi COMMAND ${CMAKE_COMMAND} -E echo
           "skipped: built without MPI (apt-get install libopenmpi-dev openmpi-bin, then -DHETNET_MPI=ON)")
  set_tests_properties(cli_mpi PROPERTIES SKIP_REGULAR_EXPRESSION "skipped:")
endif()
