// Binary checkpoint I/O for DQN training (exact doubles, little-endian host order, fixed field
// order): a writer and a reader over std streams, and the DqnState (θ, φ, Adam's moments, the
// replay buffer) in one block, so that every model type's trainer saves and resumes the engine's
// state the same way and only adds its own fields around it. Written by the aircraft trainer
// (models/aircraft/aircraft_training.h); the ADMETS trainer has its own copy of the same layout
// (models/admets/admets_training.cc) that can move here.
//
//   std::ofstream out(tmp, std::ios::binary);
//   meta::CheckpointWriter w(&out);
//   w.Pod<std::int32_t>(episodes);  meta::WriteDqnState(&w, trainer.State());
//   ...
//   std::ifstream in(file, std::ios::binary);
//   meta::CheckpointReader r(&in);
//   meta::DqnState s;  bool ok = r.Pod(&episodes) && meta::ReadDqnState(&r, &s);
#pragma once

#include <cstdint>
#include <istream>
#include <ostream>

#include <Eigen/Core>

#include "engine/meta/dqn_trainer.h"

namespace safetune::meta {

class CheckpointWriter {
 public:
  explicit CheckpointWriter(std::ostream* out) : out_(out) {}
  template <typename T>
  void Pod(const T& v) {
    out_->write(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void Vector(const Eigen::VectorXd& v);
  void Matrix(const Eigen::MatrixXd& m);
  bool ok() const { return static_cast<bool>(*out_); }

 private:
  std::ostream* out_;
};

class CheckpointReader {
 public:
  explicit CheckpointReader(std::istream* in) : in_(in) {}
  template <typename T>
  bool Pod(T* v) {
    return static_cast<bool>(in_->read(reinterpret_cast<char*>(v), sizeof(T)));
  }
  // False for a truncated stream or a size beyond the limits (a foreign file).
  bool Vector(Eigen::VectorXd* v, std::int64_t max = 100000000);
  bool Matrix(Eigen::MatrixXd* m, std::int64_t max_rows = 100000, std::int64_t max_cols = 100000);

 private:
  std::istream* in_;
};

void WriteDqnState(CheckpointWriter* w, const DqnState& s);
// False when truncated; sizes are the caller's to check against its network.
bool ReadDqnState(CheckpointReader* r, DqnState* s);

}  // namespace safetune::meta
