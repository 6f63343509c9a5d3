// The `safetune` executable: a thin main over safetune_server.
#include <malloc.h>

#include "server/cli/commands.h"
#include "server/cli/mpi_runtime.h"

namespace {

// Clp allocates and frees its factorisation arrays at every branch-and-bound node; with glibc's
// defaults the heap top goes back to the kernel each time and the page faults made MILP solves
// 2-3x slower (docs/performance/milp.md). Keep freed memory in the process instead; set once,
// before any thread starts, for every command (the server's suggestions and the benchmarks).
void ConfigureAllocatorForSolvers() {
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  mallopt(M_TOP_PAD, 64 << 20);
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
}

}  // namespace

int main(int argc, char** argv) {
  ConfigureAllocatorForSolvers();
  // Under mpirun (and with MPI in the build): MPI from here to the return; otherwise nothing.
  safetune::cli::MpiRuntime mpi(&argc, &argv);
  return mpi.Finish(safetune::cli::RunCli(argc, argv));
}
