cmake_minimum_required(VERSION 3.20)
project(HetNet VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Heterogeneous graph neural networks and multi-agent RL, in C++")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Portable by default (an installed package runs on any x86-64); the project's scripts
# (run.sh, test.sh, bench/*.sh) build with ON: this machine's vector units, 2-4x faster kernels.
option(HETNET_NATIVE   "Compile for this machine's CPU (-march=native) instead of portable code" OFF)
option(HETNET_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(HETNET_TESTS    "Build the Catch2 test suite" ON)
option(HETNET_BENCH    "Build hetnet-bench" ON)
# Data-parallel training and sweeps over MPI (`mpirun -np N hetnet train|reproduce`):
# AUTO builds it in when MPI is found, ON requires it, OFF leaves it out.
set(HETNET_MPI AUTO CACHE STRING "Build the hetnet program with MPI: AUTO, ON or OFF")
set_property(CACHE HETNET_MPI PROPERTY STRINGS AUTO ON OFF)

include(GNUInstallDirs)
if(HETNET_MPI STREQUAL "ON")
  find_package(MPI REQUIRED COMPONENTS CXX)
elseif(HETNET_MPI STREQUAL "AUTO")
  find_package(MPI QUIET COMPONENTS CXX)
elseif(NOT HETNET_MPI STREQUAL "OFF")
  message(FATAL_ERROR "HETNET_MPI is '${HETNET_MPI}'; allowed: AUTO, ON, OFF")
endif()
if(MPI_CXX_FOUND AND NOT HETNET_MPI STREQUAL "OFF")
  set(HETNET_WITH_MPI ON)
  message(STATUS "HetNet: MPI ${MPI_CXX_VERSION} found: mpirun -np N hetnet train|reproduce runs data-parallel")
else()
  set(HETNET_WITH_MPI OFF)
  message(STATUS "HetNet: without MPI (install libopenmpi-dev for data-parallel training over processes)")
endif()
# Small products: libxsmm (Debian's libxsmm-dev) JIT-compiles kernels for the products of
# small and narrow matrices that GNN and policy steps are made of (autograd/gemm.h): AUTO uses
# it when found, ON requires it, OFF leaves it out (Eigen's products then).
set(HETNET_XSMM AUTO CACHE STRING "Float products through libxsmm: AUTO, ON or OFF")
set_property(CACHE HETNET_XSMM PROPERTY STRINGS AUTO ON OFF)
if(NOT HETNET_XSMM MATCHES "^(AUTO|ON|OFF)$")
  message(FATAL_ERROR "HETNET_XSMM is '${HETNET_XSMM}'; allowed: AUTO, ON, OFF")
endif()
set(HETNET_WITH_XSMM OFF)
if(NOT HETNET_XSMM STREQUAL "OFF")
  find_path(XSMM_INCLUDE_DIR libxsmm.h)
  find_library(XSMM_LIBRARY NAMES libxsmm.a xsmm)
  find_library(XSMM_NOBLAS_LIBRARY NAMES libxsmmnoblas.a xsmmnoblas)
  if(XSMM_INCLUDE_DIR AND XSMM_LIBRARY AND XSMM_NOBLAS_LIBRARY)
    set(HETNET_WITH_XSMM ON)
    message(STATUS "HetNet: libxsmm found (${XSMM_LIBRARY}): float products through its kernels")
  elseif(HETNET_XSMM STREQUAL "ON")
    message(FATAL_ERROR "HETNET_XSMM=ON but libxsmm was not found (apt-get install libxsmm-dev)")
  else()
    message(STATUS "HetNet: without libxsmm (install libxsmm-dev for 1.5-4x faster small products)")
  endif()
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(Threads REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# GCC 12 reports false positives inside Eigen's AVX-512 intrinsics and libstdc++'s char_traits.
set(HETNET_WARNINGS -Wall -Wextra)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  list(APPEND HETNET_WARNINGS -Wno-maybe-uninitialized -Wno-restrict)
endif()

if(HETNET_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---------------------------------------------------------------- the library
# The published evaluation starts, compiled in (env/presets.h).
set(HETNET_PUBLISHED_ENTRIES "")
foreach(set_name pcp_5x5 pp_5x5 pcp_10x10 pcp_20x20)
  file(READ env/eval_sets/published_${set_name}.csv set_text)
  string(APPEND HETNET_PUBLISHED_ENTRIES "        {\"${set_name}\", R\"csv(${set_text})csv\"},\n")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS env/eval_sets/published_${set_name}.csv)
endforeach()
configure_file(env/published_starts.cpp.in published_starts.cpp @ONLY)
if(HETNET_NATIVE)
  # -march=native for this build's libraries, programs and tests: the installed package's
  # interface carries no CPU flags (a consumer compiles for its own target), but libraries
  # built this way run only on CPUs like this one (HetNetConfig.cmake records HetNet_NATIVE).
  add_compile_options(-march=native)
else()
  message(STATUS "HetNet: portable build (no -march=native); -DHETNET_NATIVE=ON for this CPU's vector units")
endif()
set(HETNET_HEADER_DIRS autograd graph layers rl env io)
# Two libraries, the second on top of the first:
#   HetNet::graph  the generic framework: autograd, the heterogeneous graph store and its
#                  message passing, generic layers (HetGAT), file formats (safetensors, JSON, SVG)
#   HetNet::marl   the multi-agent part: environments, team graphs, the HetNet / CommNet /
#                  IC3Net policies, MAHAC training and evaluation
add_library(hetnetgraph
  autograd/tape.cpp
  autograd/tensor.cpp
  autograd/ops.cpp
  autograd/gemm.cpp
  autograd/ops_activation.cpp
  autograd/ops_binary.cpp
  autograd/nn.cpp
  autograd/optim.cpp
  autograd/schedule.cpp
  autograd/module.cpp
  autograd/random.cpp
  parallel/threads.cpp
  graph/schema.cpp
  graph/hetero_graph.cpp
  graph/message_passing.cpp
  graph/generic_ops.cpp
  graph/reference.cpp
  graph/graph_file.cpp
  graph/sampling.cpp
  graph/loader.cpp
  graph/metrics.cpp
  graph/transform.cpp
  layers/hetgat.cpp
  layers/rgcn.cpp
  layers/hetero_conv.cpp
  layers/hgt.cpp
  layers/han.cpp
  io/checksum.cpp
  io/json.cpp
  io/file.cpp
  io/metadata.cpp
  io/parse.cpp
  io/safetensors.cpp
  io/svg.cpp
)
add_library(hetnetmarl
  env/grid_world.cpp
  env/vec_env.cpp
  env/policies.cpp
  env/eval_set.cpp
  env/presets.cpp
  env/render.cpp
  env/fire_commander.cpp
  env/game.cpp
  env/games.cpp
  env/grid_game.cpp
  env/fire_game.cpp
  rl/policy/policy.cpp
  rl/policy/team_graph.cpp
  rl/policy/hetnet.cpp
  rl/policy/commnet.cpp
  rl/policy/model.cpp
  rl/policy/learned_policy.cpp
  rl/train/config.cpp
  rl/train/rollout.cpp
  rl/train/loss.cpp
  rl/train/trainer.cpp
  rl/train/optimizer.cpp
  rl/train/checkpoint.cpp
  rl/eval/evaluate.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/published_starts.cpp
)
add_library(HetNet::graph ALIAS hetnetgraph)
add_library(HetNet::marl ALIAS hetnetmarl)
foreach(lib hetnetgraph hetnetmarl)
  target_include_directories(${lib} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hetnet>)
  target_compile_options(${lib} PRIVATE ${HETNET_WARNINGS})
  set_target_properties(${lib} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endforeach()
target_link_libraries(hetnetgraph PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX Threads::Threads
                                  PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
target_link_libraries(hetnetmarl PUBLIC hetnetgraph PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
if(HETNET_WITH_XSMM)
  # static archives: a consumer of the installed package links them too (by these paths)
  target_compile_definitions(hetnetgraph PRIVATE HETNET_XSMM=1)
  target_include_directories(hetnetgraph SYSTEM PRIVATE ${XSMM_INCLUDE_DIR})
  target_link_libraries(hetnetgraph PRIVATE ${XSMM_LIBRARY} ${XSMM_NOBLAS_LIBRARY} ${CMAKE_DL_LIBS} m)
endif()
set_target_properties(hetnetgraph PROPERTIES OUTPUT_NAME hetnet_graph EXPORT_NAME graph)
set_target_properties(hetnetmarl PROPERTIES OUTPUT_NAME hetnet_marl EXPORT_NAME marl)
# HetNet::core: both, for projects written against the single library of 0.1.
add_library(hetnetcore INTERFACE)
target_link_libraries(hetnetcore INTERFACE hetnetmarl)
set_target_properties(hetnetcore PROPERTIES EXPORT_NAME core)
add_library(HetNet::core ALIAS hetnetcore)
# Eigen's alignment is part of the interface (a dynamic matrix's data is assumed aligned to
# EIGEN_MAX_ALIGN_BYTES, fixed-size members to EIGEN_MAX_STATIC_ALIGN_BYTES): fixed at 64 for
# the libraries and every user, whatever CPU flags each side compiles with.
target_compile_definitions(hetnetgraph PUBLIC EIGEN_MAX_ALIGN_BYTES=64 EIGEN_MAX_STATIC_ALIGN_BYTES=64)

# ---------------------------------------------------------------- programs
# The job's processes (parallel/comm.h): MPI when built with it, else one process.
if(HETNET_WITH_MPI)
  add_library(hetnetcomm STATIC parallel/mpi_comm.cpp)
  target_link_libraries(hetnetcomm PUBLIC MPI::MPI_CXX)
else()
  add_library(hetnetcomm STATIC parallel/no_mpi.cpp)
endif()
target_include_directories(hetnetcomm PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(hetnetcomm PRIVATE ${HETNET_WARNINGS})

# the config-file reader, its own library: the program and the tests (which fuzz it) link it
add_library(hetnetcliconfig STATIC cli/config_file.cpp)
target_link_libraries(hetnetcliconfig PUBLIC hetnetgraph)
target_compile_options(hetnetcliconfig PRIVATE ${HETNET_WARNINGS})
add_executable(hetnet cli/main.cpp cli/train.cpp cli/reproduce.cpp)
target_link_libraries(hetnet PRIVATE hetnetmarl hetnetcomm hetnetcliconfig CLI11::CLI11)
target_compile_options(hetnet PRIVATE ${HETNET_WARNINGS})
target_compile_definitions(hetnet PRIVATE HETNET_VERSION="${PROJECT_VERSION}"
  HETNET_BUILD_TYPE="${CMAKE_BUILD_TYPE}" HETNET_NATIVE_STR="$<IF:$<BOOL:${HETNET_NATIVE}>,on,off>"
  HETNET_SANITIZED=$<BOOL:${HETNET_SANITIZE}>)

if(HETNET_BENCH)
  add_executable(hetnet-bench
    bench/main.cpp
    bench/harness.cpp
    bench/bench_autograd.cpp
    bench/bench_env.cpp
    bench/bench_aggregation.cpp
    bench/bench_layer.cpp
    bench/bench_train.cpp
    bench/bench_sampling.cpp
    bench/bench_minibatch.cpp
    bench/bench_fullgraph.cpp
  )
  target_link_libraries(hetnet-bench PRIVATE hetnetmarl CLI11::CLI11)
  target_compile_options(hetnet-bench PRIVATE ${HETNET_WARNINGS})
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # the same GCC 12 false positive ("__m512 __Y = __Y" in avx512fintrin.h) in its -Wuninitialized form
    set_source_files_properties(bench/bench_layer.cpp PROPERTIES COMPILE_OPTIONS -Wno-uninitialized)
  endif()
endif()

# ---------------------------------------------------------------- examples (templates for users)
add_executable(example-node-classification examples/node_classification.cpp)
target_link_libraries(example-node-classification PRIVATE hetnetgraph CLI11::CLI11)
target_compile_options(example-node-classification PRIVATE ${HETNET_WARNINGS})
add_executable(example-your-own-gnn examples/your_own_gnn.cpp)
target_link_libraries(example-your-own-gnn PRIVATE hetnetgraph CLI11::CLI11)
target_compile_options(example-your-own-gnn PRIVATE ${HETNET_WARNINGS})
add_executable(example-minibatch-gnn examples/minibatch_gnn.cpp)
target_link_libraries(example-minibatch-gnn PRIVATE hetnetgraph CLI11::CLI11)
target_compile_options(example-minibatch-gnn PRIVATE ${HETNET_WARNINGS})
add_executable(example-your-own-game examples/your_own_game.cpp)
target_link_libraries(example-your-own-game PRIVATE hetnetmarl CLI11::CLI11)
target_compile_options(example-your-own-game PRIVATE ${HETNET_WARNINGS})
# the Debian archive reader, shared by the two Debian examples and the tests
add_library(example-debian-archive STATIC examples/debian_archive.cpp)
target_link_libraries(example-debian-archive PUBLIC hetnetgraph)
target_compile_options(example-debian-archive PRIVATE ${HETNET_WARNINGS})
add_executable(example-debian-sections examples/debian_sections.cpp)
target_link_libraries(example-debian-sections PRIVATE example-debian-archive CLI11::CLI11)
target_compile_options(example-debian-sections PRIVATE ${HETNET_WARNINGS})
add_executable(example-debian-links examples/debian_links.cpp)
target_link_libraries(example-debian-links PRIVATE example-debian-archive CLI11::CLI11)
target_compile_options(example-debian-links PRIVATE ${HETNET_WARNINGS})

# ---------------------------------------------------------------- tests
if(HETNET_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---------------------------------------------------------------- install + package config
include(CMakePackageConfigHelpers)
install(TARGETS hetnetgraph hetnetmarl hetnetcore EXPORT HetNetTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS hetnet RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# the public headers only: the ones internal to a folder (shared by its .cpp files, included
# by no public header) stay in the source tree
foreach(dir ${HETNET_HEADER_DIRS})
  install(DIRECTORY ${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hetnet/${dir}
          FILES_MATCHING PATTERN "*.h"
          PATTERN "relation_ops.h" EXCLUDE
          PATTERN "shard.h" EXCLUDE)
endforeach()
# parallel/comm.h is the interface rl/train/trainer.h trains against (the MPI side stays in the
# program), parallel/threads.h the thread helpers every kernel uses
install(FILES parallel/comm.h parallel/threads.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hetnet/parallel)
install(EXPORT HetNetTargets NAMESPACE HetNet:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/HetNet)
configure_package_config_file(cmake/HetNetConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/HetNetConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/HetNet)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/HetNetConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/HetNetConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/HetNetConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/HetNet)
