// MpiRuntime: the process's MPI for `mpirun -np K safetune train|bench ...` (issue 18 item 4).
//
// main() holds one MpiRuntime for the whole run. It initializes MPI only when the build has it
// (CMake option SAFETUNE_MPI, found by find_package(MPI)) AND the process was started by an MPI
// launcher (OpenMPI's OMPI_COMM_WORLD_SIZE or PMIx's PMIX_RANK in the environment), so that
// `safetune serve` and every command run without mpirun never touch MPI; it finalizes MPI when
// it goes out of scope. Without MPI every function below answers as a single process.
//
// The commands that fan out (train, bench admets, bench aircraft) pass ProcessFanOut() to the
// engine's seam (engine/meta/fan_out.h): episodes, validation subjects and bench trials are
// spread over the ranks, each rank gets every result back in index order and reduces them
// itself, so every rank holds the same result, bit-identical to the one-process run; only the
// leader (rank 0) writes files and prints. All MPI calls are made from the main thread
// (MPI_THREAD_FUNNELED); each rank's own tasks run on its `--workers` threads.
//
// Threads: ranks on one machine × workers threads each must not exceed its cores unnoticed.
// ThreadsPerRank lowers a rank's workers to max(1, cores / ranks on this machine) when the
// product is larger, and says so; the result does not depend on the thread count.
//
//   int main(int argc, char** argv) {
//     safetune::cli::MpiRuntime mpi(&argc, &argv);
//     ...  options.hooks.fan_out = cli::ProcessFanOut();  if (cli::IsLeader()) write(...);
//     return mpi.Finish(exit_code);
//   }
#pragma once

#include <string>

#include "engine/meta/fan_out.h"

namespace safetune::cli {

class MpiRuntime {
 public:
  MpiRuntime(int* argc, char*** argv);
  ~MpiRuntime();
  MpiRuntime(const MpiRuntime&) = delete;
  MpiRuntime& operator=(const MpiRuntime&) = delete;

  // The process's exit code. A rank failing (exit_code != 0) while others may still wait in a
  // collective ends the whole job with MPI_Abort(exit_code) instead of waiting in MPI_Finalize.
  int Finish(int exit_code);
};

// True when this build was compiled with MPI.
bool MpiAvailable();
// The ranks' FanOut when MPI runs with more than one rank; nullptr otherwise.
const meta::FanOut* ProcessFanOut();
// This process's rank and the number of ranks (0 and 1 without MPI).
int Rank();
int Ranks();
// Rank 0, or no MPI: the one process that writes files and prints.
inline bool IsLeader() { return Rank() == 0; }
// Threads for one rank given the requested `workers` (see the header); *note (may be null) gets a
// one-line explanation when it lowered them, else is left alone.
int ThreadsPerRank(int workers, std::string* note);

}  // namespace safetune::cli
