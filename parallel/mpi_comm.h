// parallel/mpi_comm.h — the job `mpirun -np N` started, as a parallel::Comm.
//
// The implementation (parallel/mpi_comm.cpp) is built with MPI (-DHETNET_MPI=ON, or AUTO
// with MPI found); without it, parallel/no_mpi.cpp stands in and launch() refuses a job of
// several ranks. mpi.h stays out of this header. A plain `hetnet ...` never initialises
// MPI: launch() looks for the launcher's environment first.
//
// Collectives are non-blocking MPI calls waited on with a deadline: a rank that has not
// arrived within `timeout_s` (dead, hung, stopped) makes the others stop the job
// (MPI_Abort, exit code 3) with a message naming it. How the missing rank is found: on a
// timeout every waiting rank tells the root; the root names the ranks it did not hear
// from; when the root itself is missing, the others name it.
#pragma once

#include "parallel/comm.h"
#include "parallel/launcher.h"

#include <memory>

namespace hn::parallel {

// True when this build has MPI in it.
bool mpi_built();

// This process's rank as its launcher announced it in the environment (Open MPI,
// PMIx or PMI variables), or -1 when no MPI launcher started it. Readable before MPI
// is initialised: rank 0 alone prints argument errors.
inline int launcher_rank() { return detail::launcher_rank_from_env(); }

// The job this process belongs to: the MPI ranks when an MPI launcher started it, else
// nullptr (a one-process job). Throws when a launcher started several ranks of a build
// without MPI (each would run the whole job alone).
std::unique_ptr<Comm> launch(double timeout_s);

}  // namespace hn::parallel
