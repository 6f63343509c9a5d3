// Binary checkpoint I/O for DQN training (exact doubles, little-endian host order, fixed field
// order): a writer and a reader over std streams, and the DqnState (θ, φ, Adam's moments, the
// replay buffer) in one block, so that every model type's trainer saves and resumes the engine's
// state the same way and only adds its own fields around it. Written by both trainers
// (models/admets/admets_training.h, models/aircraft/aircraft_training.h); the transition block is
// also the wire form of a fanned-out episode (meta_trainer.h EncodeEpisode).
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
#include <cstring>
#include <functional>
#include <istream>
#include <ostream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "engine/meta/dqn_trainer.h"
#include "engine/meta/meta_trainer.h"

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
  // The length (int64) and the bytes.
  void Bytes(const std::string& s);
  // As Vector (the same bytes), and int32 entries after an int64 count.
  void Doubles(const std::vector<double>& v);
  void Ints(const std::vector<int>& v);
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
  bool Bytes(std::string* s, std::int64_t max = 100000000);
  bool Doubles(std::vector<double>* v, std::int64_t max = 100000000);
  bool Ints(std::vector<int>* v, std::int64_t max = 100000000);
  // A int32 or uint8 field read into an int or bool.
  bool Int(int* v);
  bool Bool(bool* v);

 private:
  std::istream* in_;
};

void WriteTransition(CheckpointWriter* w, const Transition& t);
// False when truncated or of a size beyond the reader's limits.
bool ReadTransition(CheckpointReader* r, Transition* t);

void WriteDqnState(CheckpointWriter* w, const DqnState& s);
// False when truncated; sizes are the caller's to check against its network.
bool ReadDqnState(CheckpointReader* r, DqnState* s);

// The loop state's fields before the model's records (episodes_done, seconds, normalization,
// dqn) and after them (best parameters, episode, score); Read* false when truncated.
void WriteStateHead(CheckpointWriter* w, const MetaTrainingState& s);
bool ReadStateHead(CheckpointReader* r, MetaTrainingState* s);
void WriteStateTail(CheckpointWriter* w, const MetaTrainingState& s);
bool ReadStateTail(CheckpointReader* r, MetaTrainingState* s);
// Whether the state's vectors have the sizes of a network with `net_parameters` parameters and
// `step_size` step entries.
bool StateFits(const MetaTrainingState& s, int net_parameters, int step_size);

// A model's training checkpoint (meta_trainer.h MetaCheckpoint) on a stream: the 4-byte magic,
// the version, episodes_done, seconds, the normalization, the DqnState, the validation records
// (count, then each by the model's own record I/O), the best parameters, episode and score.
// Read returns false (and *why) for another magic or version, a truncated stream, or sizes other
// than `net_parameters` (θ, φ, Adam, the best parameters) and `step_size` (the normalization).
template <typename Record>
void WriteMetaCheckpoint(std::ostream* out, const char (&magic)[4], std::uint32_t version,
                         const MetaCheckpoint<Record>& c,
                         const std::function<void(CheckpointWriter*, const Record&)>& record) {
  CheckpointWriter w(out);
  out->write(magic, 4);
  w.Pod(version);
  WriteStateHead(&w, c);
  w.Pod<std::int64_t>(static_cast<std::int64_t>(c.validation.size()));
  for (const Record& r : c.validation) record(&w, r);
  WriteStateTail(&w, c);
}

template <typename Record>
bool ReadMetaCheckpoint(std::istream* in, const char (&magic)[4], std::uint32_t version,
                        int net_parameters, int step_size,
                        const std::function<bool(CheckpointReader*, Record*)>& record,
                        MetaCheckpoint<Record>* c, std::string* why) {
  char m[4];
  if (!in->read(m, 4) || std::memcmp(m, magic, 4) != 0) {
    *why = "not a training checkpoint of this model type";
    return false;
  }
  CheckpointReader r(in);
  std::uint32_t v = 0;
  if (!r.Pod(&v) || v != version) {
    *why = "unsupported version";
    return false;
  }
  std::int64_t n = 0;
  *why = "truncated";
  if (!ReadStateHead(&r, c) || !r.Pod(&n) || n < 0 || n > 1000000) return false;
  c->validation.resize(static_cast<std::size_t>(n));
  for (Record& rec : c->validation)
    if (!record(&r, &rec)) return false;
  if (!ReadStateTail(&r, c)) return false;
  *why = "written for another network size";
  return StateFits(*c, net_parameters, step_size);
}

}  // namespace safetune::meta
