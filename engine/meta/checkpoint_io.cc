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

void WriteDqnState(CheckpointWriter* w, const DqnState& s) {
  w->Vector(s.online);
  w->Vector(s.target);
  w->Vector(s.adam_m);
  w->Vector(s.adam_v);
  w->Pod<std::int32_t>(s.adam_steps);
  w->Pod<std::int64_t>(s.updates);
  w->Pod<std::int64_t>(s.buffer_added);
  w->Pod<std::int64_t>(static_cast<std::int64_t>(s.buffer.size()));
  for (const Transition& t : s.buffer) {
    w->Matrix(t.state);
    w->Vector(t.action);
    w->Pod(t.reward);
    w->Pod<std::uint8_t>(t.terminal ? 1 : 0);
    w->Matrix(t.next_state);
    w->Matrix(t.next_candidates);
    w->Vector(t.next_bonus);
  }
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
  for (Transition& t : s->buffer) {
    std::uint8_t term = 0;
    ok = r->Matrix(&t.state) && r->Vector(&t.action) && r->Pod(&t.reward) && r->Pod(&term) &&
         r->Matrix(&t.next_state) && r->Matrix(&t.next_candidates) && r->Vector(&t.next_bonus);
    t.terminal = term != 0;
    if (!ok) return false;
  }
  return true;
}

}  // namespace safetune::meta
