// FanOut: the seam through which indexed tasks (training episodes, validation subjects, bench
// trials) are spread over several processes, each of which gets every result back in index
// order. The engine only sees this interface; the communication behind it (MPI, in
// server/cli/mpi_fan_out.h) lives outside the engine. With no FanOut (nullptr) or one part, the
// tasks run on this process's threads and nothing is encoded.
//
// Task i belongs to part OwnerOf(i, parts) = i mod parts (strided, so that a round's episodes,
// which grow in length together, are balanced). Every part must make the same calls in the same
// order with the same n (the calls are collective), and a task's result must be a function of i
// alone: then the results, and whatever is reduced from them in index order, are bit-identical
// for any number of parts and threads.
//
//   std::vector<Outcome> all = meta::MapIndexed<Outcome>(fan_out, meta::ThreadedFor(workers), n,
//       [&](int i) { return RunEpisode(i); }, EncodeOutcome, DecodeOutcome);
#pragma once

#include <cassert>
#include <functional>
#include <string>
#include <vector>

#include "engine/meta/dqn_trainer.h"

namespace safetune::meta {

class FanOut {
 public:
  virtual ~FanOut() = default;
  // The number of processes sharing the tasks (>= 1), and this one's index in [0, parts()).
  virtual int parts() const = 0;
  virtual int part() const = 0;
  // Collective. `mine` holds the encoded results of this part's tasks of [0, n), in ascending
  // index order; returns all n encoded results in index order, on every part.
  virtual std::vector<std::string> AllGather(int n, std::vector<std::string> mine) const = 0;
};

inline int OwnerOf(int index, int parts) { return index % parts; }

// The single-process FanOut (one part): AllGather returns `mine`.
class LocalFanOut final : public FanOut {
 public:
  int parts() const override { return 1; }
  int part() const override { return 0; }
  std::vector<std::string> AllGather(int n, std::vector<std::string> mine) const override {
    assert(static_cast<int>(mine.size()) == n);
    (void)n;
    return mine;
  }
};

// task(i) for every i in [0, n), results in index order on every part: this part's tasks run on
// `local` (its threads), the others' arrive encoded. encode/decode must round-trip exactly.
template <typename T>
std::vector<T> MapIndexed(const FanOut* fan_out, const ParallelFor& local, int n,
                          const std::function<T(int)>& task,
                          const std::function<std::string(const T&)>& encode,
                          const std::function<T(const std::string&)>& decode) {
  std::vector<T> out(static_cast<std::size_t>(n));
  if (fan_out == nullptr || fan_out->parts() <= 1) {
    local(n, [&](int i) { out[static_cast<std::size_t>(i)] = task(i); });
    return out;
  }
  const int parts = fan_out->parts();
  std::vector<int> owned;
  for (int i = 0; i < n; ++i)
    if (OwnerOf(i, parts) == fan_out->part()) owned.push_back(i);
  std::vector<std::string> mine(owned.size());
  local(static_cast<int>(owned.size()), [&](int k) {
    mine[static_cast<std::size_t>(k)] = encode(task(owned[static_cast<std::size_t>(k)]));
  });
  const std::vector<std::string> all = fan_out->AllGather(n, std::move(mine));
  assert(static_cast<int>(all.size()) == n);
  for (int i = 0; i < n; ++i)
    out[static_cast<std::size_t>(i)] = decode(all[static_cast<std::size_t>(i)]);
  return out;
}

}  // namespace safetune::meta
