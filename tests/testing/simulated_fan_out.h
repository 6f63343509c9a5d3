// SimulatedFanOut: K in-process "ranks" of a meta::FanOut for tests, without MPI. Each part is
// driven by its own thread running the same computation (as mpirun runs the same program K
// times); AllGather exchanges the parts' results through shared slots between two barriers, the
// way MpiFanOut (server/cli/mpi_runtime.cc) exchanges them over MPI_Allgatherv.
//
//   SimulatedFanOut fan(2);
//   std::thread t([&] { r1 = Train(fan.part(1)); });
//   r0 = Train(fan.part(0));
//   t.join();
#pragma once

#include <barrier>
#include <memory>
#include <string>
#include <vector>

#include "engine/meta/fan_out.h"

namespace safetune::meta {

class SimulatedFanOut {
 public:
  explicit SimulatedFanOut(int parts) : sync_(parts), slots_(static_cast<std::size_t>(parts)) {
    for (int p = 0; p < parts; ++p) parts_.push_back(std::make_unique<Part>(this, p, parts));
  }
  const FanOut* part(int p) const { return parts_[static_cast<std::size_t>(p)].get(); }

 private:
  class Part final : public FanOut {
   public:
    Part(SimulatedFanOut* owner, int part, int parts) : owner_(owner), part_(part), parts_(parts) {}
    int parts() const override { return parts_; }
    int part() const override { return part_; }
    std::vector<std::string> AllGather(int n, std::vector<std::string> mine) const override {
      owner_->slots_[static_cast<std::size_t>(part_)] = std::move(mine);
      owner_->sync_.arrive_and_wait();
      std::vector<std::string> out(static_cast<std::size_t>(n));
      std::vector<std::size_t> next(static_cast<std::size_t>(parts_), 0);
      for (int i = 0; i < n; ++i) {
        const std::size_t p = static_cast<std::size_t>(OwnerOf(i, parts_));
        out[static_cast<std::size_t>(i)] = owner_->slots_[p][next[p]++];
      }
      owner_->sync_.arrive_and_wait();  // nobody refills a slot before every part has read it
      return out;
    }

   private:
    SimulatedFanOut* owner_;
    int part_, parts_;
  };

  mutable std::barrier<> sync_;
  std::vector<std::vector<std::string>> slots_;
  std::vector<std::unique_ptr<Part>> parts_;
};

}  // namespace safetune::meta
