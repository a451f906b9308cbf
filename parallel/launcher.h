// parallel/launcher.h — what an MPI launcher announces in a process's environment
// (read before MPI is initialised, and in builds without MPI; behind parallel/mpi_comm.h).
#pragma once

#include <cstdlib>

namespace hn::parallel::detail {

// The first of these variables that is set, as a number; -1 when none is.
inline int env_number(const char* const* names) {
    for (const char* const* n = names; *n; ++n)
        if (const char* v = std::getenv(*n)) return std::atoi(v);
    return -1;
}

inline int launcher_rank_from_env() {
    static const char* const names[] = {"OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK", nullptr};
    return env_number(names);
}

inline int launcher_size_from_env() {
    static const char* const names[] = {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", nullptr};
    return env_number(names);
}

}  // namespace hn::parallel::detail
