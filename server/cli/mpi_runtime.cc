#include "server/cli/mpi_runtime.h"

#include <algorithm>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>
#include <utility>
#include <vector>

#if SAFETUNE_HAVE_MPI
#include <mpi.h>
#endif

namespace safetune::cli {

namespace {

bool LaunchedByMpi() {
  return std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr || std::getenv("PMIX_RANK") != nullptr ||
         std::getenv("PMI_RANK") != nullptr;
}

#if SAFETUNE_HAVE_MPI

[[noreturn]] void Die(const char* what) {
  std::fprintf(stderr, "safetune: MPI: %s\n", what);
  MPI_Abort(MPI_COMM_WORLD, 1);
  std::abort();
}

// The FanOut over MPI_COMM_WORLD: each rank packs its results (length + bytes each), the ranks
// exchange their sizes (MPI_Allgather) and then the bytes (MPI_Allgatherv), and every rank
// unpacks part p's k-th result as index p + k·parts (meta::OwnerOf).
class MpiFanOut final : public meta::FanOut {
 public:
  MpiFanOut(int rank, int size) : rank_(rank), size_(size) {}
  int parts() const override { return size_; }
  int part() const override { return rank_; }

  std::vector<std::string> AllGather(int n, std::vector<std::string> mine) const override {
    std::string packed;
    for (const std::string& s : mine) {
      const std::int64_t len = static_cast<std::int64_t>(s.size());
      packed.append(reinterpret_cast<const char*>(&len), sizeof(len));
      packed.append(s);
    }
    if (packed.size() > static_cast<std::size_t>(INT_MAX)) Die("a rank's results exceed 2 GiB");
    int my_bytes = static_cast<int>(packed.size());
    std::vector<int> counts(static_cast<std::size_t>(size_)), displs(counts.size());
    if (MPI_Allgather(&my_bytes, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD) !=
        MPI_SUCCESS)
      Die("MPI_Allgather failed");
    std::int64_t total = 0;
    for (std::size_t p = 0; p < counts.size(); ++p) {
      displs[p] = static_cast<int>(total);
      total += counts[p];
      if (total > INT_MAX) Die("the gathered results exceed 2 GiB");
    }
    std::string all(static_cast<std::size_t>(total), '\0');
    if (MPI_Allgatherv(packed.data(), my_bytes, MPI_BYTE, all.data(), counts.data(), displs.data(),
                       MPI_BYTE, MPI_COMM_WORLD) != MPI_SUCCESS)
      Die("MPI_Allgatherv failed");
    std::vector<std::string> out(static_cast<std::size_t>(n));
    for (int p = 0; p < size_; ++p) {
      std::size_t at = static_cast<std::size_t>(displs[static_cast<std::size_t>(p)]);
      const std::size_t end = at + static_cast<std::size_t>(counts[static_cast<std::size_t>(p)]);
      for (int i = p; i < n; i += size_) {
        std::int64_t len = 0;
        if (at + sizeof(len) > end) Die("a rank sent fewer results than it owns");
        std::memcpy(&len, all.data() + at, sizeof(len));
        at += sizeof(len);
        if (len < 0 || at + static_cast<std::size_t>(len) > end) Die("a result is truncated");
        out[static_cast<std::size_t>(i)].assign(all.data() + at, static_cast<std::size_t>(len));
        at += static_cast<std::size_t>(len);
      }
    }
    return out;
  }

 private:
  int rank_, size_;
};

struct State {
  bool initialized = false;
  int rank = 0, size = 1, local = 1;
  std::unique_ptr<MpiFanOut> fan_out;
};
State& Process() {
  static State s;
  return s;
}

#endif

}  // namespace

MpiRuntime::MpiRuntime(int* argc, char*** argv) {
#if SAFETUNE_HAVE_MPI
  if (!LaunchedByMpi()) return;
  int provided = 0;
  if (MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
    std::fprintf(stderr, "safetune: MPI_Init_thread failed\n");
    std::exit(1);
  }
  State& s = Process();
  s.initialized = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &s.rank);
  MPI_Comm_size(MPI_COMM_WORLD, &s.size);
  MPI_Comm node;
  MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node);
  MPI_Comm_size(node, &s.local);
  MPI_Comm_free(&node);
  if (s.size > 1) s.fan_out = std::make_unique<MpiFanOut>(s.rank, s.size);
#else
  (void)argc;
  (void)argv;
  if (LaunchedByMpi())
    std::fprintf(stderr,
                 "safetune: started by an MPI launcher, but this build has no MPI "
                 "(SAFETUNE_MPI off or libopenmpi-dev absent): every rank runs alone\n");
#endif
}

MpiRuntime::~MpiRuntime() {
#if SAFETUNE_HAVE_MPI
  State& s = Process();
  if (!s.initialized) return;
  s.fan_out.reset();
  MPI_Finalize();
  s.initialized = false;
#endif
}

int MpiRuntime::Finish(int exit_code) {
#if SAFETUNE_HAVE_MPI
  State& s = Process();
  if (exit_code != 0 && s.initialized && s.size > 1) MPI_Abort(MPI_COMM_WORLD, exit_code);
#endif
  return exit_code;
}

bool MpiAvailable() { return SAFETUNE_HAVE_MPI != 0; }

const meta::FanOut* ProcessFanOut() {
#if SAFETUNE_HAVE_MPI
  return Process().fan_out.get();
#else
  return nullptr;
#endif
}

int Rank() {
#if SAFETUNE_HAVE_MPI
  return Process().rank;
#else
  return 0;
#endif
}

int Ranks() {
#if SAFETUNE_HAVE_MPI
  return Process().size;
#else
  return 1;
#endif
}

int ThreadsPerRank(int workers, std::string* note) {
#if SAFETUNE_HAVE_MPI
  const int local = Process().local;
#else
  const int local = 1;
#endif
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  if (local <= 1 || local * workers <= cores) return workers;
  const int threads = std::max(1, cores / local);
  if (note != nullptr)
    *note = std::to_string(local) + " ranks on this machine x " + std::to_string(workers) +
            " workers would exceed its " + std::to_string(cores) +
            " cores: " + std::to_string(threads) +
            " worker thread(s) per rank (the result is the same)";
  return threads;
}

}  // namespace safetune::cli
