// Internal: the LSTM forward step as a plain loop kernel (used by engine/nn/lstm.cc).
//
// The decision-time budget (encoder over 30 steps + one Q evaluation <= 50 µs) is dominated by
// the 4H·T sigmoid/tanh evaluations and the recurrent matrix-vector products. This kernel is
// written as simple loops over raw arrays, with a division-free polynomial exp, so that GCC
// vectorizes it, and it is compiled twice (target_clones: AVX2 and baseline x86-64) with the
// version picked at load time. Both clones perform the same IEEE operations in the same order (no
// FMA contraction under -std=c++20), so results are bit-identical on every x86-64 machine.
#pragma once

namespace safetune::nn::internal {

// exp(x) with x clamped to [−708, 708]; relative error <= 4e-16 inside that range.
double KernelExp(double x);

// One LSTM step, gates stacked [i; f; g; o]:
//   a    (4h, in/out): in: W x_t + b; out: activated gates (σ, σ, tanh, σ)
//   a   += U h_prev first when has_recurrence (U: 4h × h column-major)
//   c    = f ⊙ c_prev + i ⊙ g;   tanh_c = tanh(c);   h_out = o ⊙ tanh_c
// Arrays must not overlap except as documented (a is updated in place).
void LstmStepForward(int h, const double* recurrent_weight, const double* h_prev,
                     const double* c_prev, bool has_recurrence, double* a, double* c,
                     double* tanh_c, double* h_out);

}  // namespace safetune::nn::internal
