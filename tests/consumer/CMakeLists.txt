# A project that uses an installed HetNet the way a user's would.
cmake_minimum_required(VERSION 3.20)
project(hetnet_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(HetNet REQUIRED)
add_executable(consumer consumer.cpp)
# the generic framework alone: no environments, no RL code
target_link_libraries(consumer PRIVATE HetNet::graph)
target_compile_options(consumer PRIVATE -Wall -Wextra)
