#include "engine/meta/checkpoint_io.h"

namespace safetune::meta {

void CheckpointWriter::Vector(const Eigen::VectorXd& v) {
  Pod<std::int64_t>(v.size());
  out_->write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * 8));
}

void CheckpointWriter::Matrix(const Eigen::MatrixXd& m) {
  Pod<std::int64_t>(m.rows());
  Pod<std::int64_t>(m.cols());
  out_->write(reinterpret_cast<const char*>(m.data()), static_cast<std::streamsize>(m.size() * 8));
}

void CheckpointWriter::Bytes(const std::string& s) {
  Pod<std::int64_t>(static_cast<std::int64_t>(s.size()));
  out_->write(s.data(), static_cast<std::streamsize>(s.size()));
}

bool CheckpointReader::Bytes(std::string* s, std::int64_t max) {
  std::int64_t n = 0;
  if (!Pod(&n) || n < 0 || n > max) return false;
  s->resize(static_cast<std::size_t>(n));
  return static_cast<bool>(in_->read(s->data(), n));
}

void CheckpointWriter::Doubles(const std::vector<double>& v) {
  Vector(Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size())));
}

void CheckpointWriter::Ints(const std::vector<int>& v) {
  Pod<std::int64_t>(static_cast<std::int64_t>(v.size()));
  for (int x : v) Pod<std::int32_t>(x);
}

bool CheckpointReader::Doubles(std::vector<double>* v, std::int64_t max) {
  Eigen::VectorXd x;
  if (!Vector(&x, max)) return false;
  v->assign(x.data(), x.data() + x.size());
  return true;
}

bool CheckpointReader::Ints(std::vector<int>* v, std::int64_t max) {
  std::int64_t n = 0;
  if (!Pod(&n) || n < 0 || n > max) return false;
  v->resize(static_cast<std::size_t>(n));
  for (int& x : *v)
    if (!Int(&x)) return false;
  return true;
}

bool CheckpointReader::Int(int* v) {
  std::int32_t i = 0;
  const bool ok = Pod(&i);
  *v = i;
  return ok;
}

bool CheckpointReader::Bool(bool* v) {
  std::uint8_t b = 0;
  const bool ok = Pod(&b);
  *v = b != 0;
  return ok;
}

bool CheckpointReader::Vector(Eigen::VectorXd* v, std::int64_t max) {
  std::int64_t n = 0;
  if (!Pod(&n) || n < 0 || n > max) return false;
  v->resize(n);
  return static_cast<bool>(in_->read(reinterpret_cast<char*>(v->data()), n * 8));
}

bool CheckpointReader::Matrix(Eigen::MatrixXd* m, std::int64_t max_rows, std::int64_t max_cols) {
  std::int64_t r = 0, c = 0;
  if (!Pod(&r) || !Pod(&c) || r < 0 || c < 0 || r > max_rows || c > max_cols) return false;
  m->resize(r, c);
  return static_cast<bool>(in_->read(reinterpret_cast<char*>(m->data()), r * c * 8));
}

void WriteTransition(CheckpointWriter* w, const Transition& t) {
  w->Matrix(t.state);
  w->Vector(t.action);
  w->Pod(t.reward);
  w->Pod<std::uint8_t>(t.terminal ? 1 : 0);
  w->Matrix(t.next_state);
  w->Matrix(t.next_candidates);
  w->Vector(t.next_bonus);
}

bool ReadTransition(CheckpointReader* r, Transition* t) {
  std::uint8_t term = 0;
  const bool ok = r->Matrix(&t->state) && r->Vector(&t->action) && r->Pod(&t->reward) &&
                  r->Pod(&term) && r->Matrix(&t->next_state) && r->Matrix(&t->next_candidates) &&
                  r->Vector(&t->next_bonus);
  t->terminal = term != 0;
  return ok;
}

void WriteDqnState(CheckpointWriter* w, const DqnState& s) {
  w->Vector(s.online);
  w->Vector(s.target);
  w->Vector(s.adam_m);
  w->Vector(s.adam_v);
  w->Pod<std::int32_t>(s.adam_steps);
  w->Pod<std::int64_t>(s.updates);
  w->Pod<std::int64_t>(s.buffer_added);
  w->Pod<std::int64_t>(static_cast<std::int64_t>(s.buffer.size()));
  for (const Transition& t : s.buffer) WriteTransition(w, t);
}

bool ReadDqnState(CheckpointReader* r, DqnState* s) {
  std::int32_t i32 = 0;
  std::int64_t n = 0;
  bool ok = r->Vector(&s->online) && r->Vector(&s->target) && r->Vector(&s->adam_m) &&
            r->Vector(&s->adam_v) && r->Pod(&i32);
  s->adam_steps = i32;
  ok = ok && r->Pod(&s->updates) && r->Pod(&s->buffer_added) && r->Pod(&n);
  if (!ok || n < 0 || n > 10000000) return false;
  s->buffer.resize(static_cast<std::size_t>(n));
  for (Transition& t : s->buffer)
    if (!ReadTransition(r, &t)) return false;
  return true;
}

void WriteStateHead(CheckpointWriter* w, const MetaTrainingState& s) {
  w->Pod<std::int32_t>(s.episodes_done);
  w->Pod(s.seconds);
  w->Vector(s.normalization.shift);
  w->Vector(s.normalization.scale);
  WriteDqnState(w, s.dqn);
}

bool ReadStateHead(CheckpointReader* r, MetaTrainingState* s) {
  std::int32_t i32 = 0;
  const bool ok = r->Pod(&i32) && r->Pod(&s->seconds) && r->Vector(&s->normalization.shift) &&
                  r->Vector(&s->normalization.scale) && ReadDqnState(r, &s->dqn);
  s->episodes_done = i32;
  return ok;
}

void WriteStateTail(CheckpointWriter* w, const MetaTrainingState& s) {
  w->Vector(s.best_parameters);
  w->Pod<std::int32_t>(s.best_episodes);
  w->Pod(s.best_score);
}

bool ReadStateTail(CheckpointReader* r, MetaTrainingState* s) {
  std::int32_t i32 = 0;
  const bool ok = r->Vector(&s->best_parameters) && r->Pod(&i32) && r->Pod(&s->best_score);
  s->best_episodes = i32;
  return ok;
}

bool StateFits(const MetaTrainingState& s, int net_parameters, int step_size) {
  const DqnState& d = s.dqn;
  return d.online.size() == net_parameters && d.target.size() == net_parameters &&
         d.adam_m.size() == net_parameters && d.adam_v.size() == net_parameters &&
         s.normalization.shift.size() == step_size && s.normalization.scale.size() == step_size &&
         (s.best_parameters.size() == 0 || s.best_parameters.size() == net_parameters);
}

}  // namespace safetune::meta
