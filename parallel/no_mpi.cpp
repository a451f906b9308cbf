// parallel/no_mpi.cpp — parallel/mpi_comm.h in a build without MPI: every job is one process.
#include "parallel/mpi_comm.h"

namespace hn::parallel {

bool mpi_built() { return false; }

std::unique_ptr<Comm> launch(double) {
    const int n = detail::launcher_size_from_env();
    if (n > 1)
        throw JobError("this hetnet was built without MPI, but an MPI launcher started " + std::to_string(n) +
                       " copies of it (each would run the whole job alone); install Open MPI (libopenmpi-dev "
                       "openmpi-bin) and rebuild with -DHETNET_MPI=ON, or run one process");
    return nullptr;
}

}  // namespace hn::parallel
