// Subject: a simulated rat that the replay (and, later, meta-training) stimulates.
//
// A subject answers two questions: the true mean discrimination score at an amplitude (used only
// for scoring: the true safe optimum, unsafe flags, regret) and one noisy observation there (what
// a policy gets to see). Both the GP twins of real rats (rat_twin.h) and the procedural synthetic
// rats (synthetic_rat.h) sit behind it, so one replay loop serves both.
//
// Implementations are immutable after construction: MeanDs and Observe are const and may be
// called from several threads at once, each thread with its own generator.
//
//   SyntheticSubject rat("synthetic-7", SampleSyntheticRat(SyntheticRatOptions{}, rng));
//   double truth = rat.MeanDs(1.5);
//   double seen = rat.Observe(1.5, rng);   // in [-1, 1]
#pragma once

#include <random>
#include <string>

#include "models/admets/synthetic_rat.h"

namespace safetune::admets {

class Subject {
 public:
  virtual ~Subject() = default;
  virtual const std::string& id() const = 0;
  // The noise-free DS at `amplitude` (volts), in [-1, 1].
  virtual double MeanDs(double amplitude) const = 0;
  // One observation at `amplitude`: MeanDs plus the subject's noise, clipped to [-1, 1].
  virtual double Observe(double amplitude, std::mt19937_64& rng) const = 0;
  // The subject's observation noise std (DS units), for reports.
  virtual double noise_std() const = 0;
};

class SyntheticSubject final : public Subject {
 public:
  SyntheticSubject(std::string id, const SyntheticRat& rat) : id_(std::move(id)), rat_(rat) {}
  const std::string& id() const override { return id_; }
  double MeanDs(double amplitude) const override { return rat_.MeanDs(amplitude); }
  double Observe(double amplitude, std::mt19937_64& rng) const override {
    return rat_.Observe(amplitude, rng);
  }
  double noise_std() const override { return rat_.noise_std; }
  const SyntheticRat& rat() const { return rat_; }

 private:
  std::string id_;
  SyntheticRat rat_;
};

}  // namespace safetune::admets
