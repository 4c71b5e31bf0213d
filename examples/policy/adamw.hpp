#pragma once
/// \file
/// AdamW (decoupled weight decay, bias-corrected moments) over a flat parameter vector, as
/// torch.optim.AdamW computes it, and clipping of a gradient by its global L2 norm, as
/// torch.nn.utils.clip_grad_norm_.

#include <lrft/core/errors.hpp>
#include <lrft/core/types.hpp>

#include <Eigen/Core>

#include <cmath>
#include <cstdint>
#include <string>

namespace lrft::examples::policy {

/// AdamW's hyperparameters; the defaults are torch.optim.AdamW's.
struct AdamWOptions {
  double learning_rate = 1e-3;  ///< lr.
  double beta1 = 0.9;           ///< Decay of the first moment.
  double beta2 = 0.999;         ///< Decay of the second moment.
  double epsilon = 1e-8;        ///< Added to sqrt(v_hat).
  double weight_decay = 1e-2;   ///< Decoupled decay, applied where the decay mask is 1.

  /// Throws core::InvalidArgument naming the first field out of range.
  void validate() const {
    if (!(learning_rate >= 0.0) || !std::isfinite(learning_rate)) {
      throw core::InvalidArgument("AdamWOptions: learning_rate must be finite and >= 0");
    }
    if (!(beta1 >= 0.0 && beta1 < 1.0) || !(beta2 >= 0.0 && beta2 < 1.0)) {
      throw core::InvalidArgument("AdamWOptions: beta1 and beta2 must lie in [0, 1)");
    }
    if (!(epsilon > 0.0) || !std::isfinite(epsilon)) {
      throw core::InvalidArgument("AdamWOptions: epsilon must be finite and > 0");
    }
    if (!(weight_decay >= 0.0) || !std::isfinite(weight_decay)) {
      throw core::InvalidArgument("AdamWOptions: weight_decay must be finite and >= 0");
    }
  }
};

/// AdamW on a flat parameter vector. One step, for t = step() + 1 (torch.optim.AdamW):
///
///     p <- p - lr * wd * mask * p                     (decoupled weight decay)
///     m <- beta1 m + (1 - beta1) g,  v <- beta2 v + (1 - beta2) g^2
///     p <- p - lr * (m / (1 - beta1^t)) / (sqrt(v / (1 - beta2^t)) + eps)
template <typename Scalar>
class AdamW {
 public:
  /// A dynamic column vector of Scalar.
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  /// An optimizer for `size` parameters; `decay_mask` (1 where weight decay applies, else 0)
  /// empty means decay everywhere, as torch does for a single parameter group.
  AdamW(core::Index size, AdamWOptions options, Vector decay_mask = {})
      : options_((options.validate(), options)),
        m_(Vector::Zero(size)),
        v_(Vector::Zero(size)),
        mask_(decay_mask.size() == 0 ? Vector::Ones(size) : std::move(decay_mask)) {
    if (mask_.size() != size) {
      throw core::InvalidArgument("AdamW: decay mask has " + std::to_string(mask_.size()) +
                                  " entries for " + std::to_string(size) + " parameters");
    }
  }

  /// Applies one step to `params` with gradient `gradient`. Throws InvalidArgument on a size
  /// mismatch or a non-finite gradient (the parameters are then left unchanged).
  void step(Eigen::Ref<Vector> params, const Eigen::Ref<const Vector>& gradient) {
    if (params.size() != m_.size() || gradient.size() != m_.size()) {
      throw core::InvalidArgument(
          "AdamW::step: expected " + std::to_string(m_.size()) + " parameters and gradients, got " +
          std::to_string(params.size()) + " and " + std::to_string(gradient.size()));
    }
    if (!gradient.allFinite()) throw core::InvalidArgument("AdamW::step: non-finite gradient");
    ++step_;
    const double t = static_cast<double>(step_);
    const auto lr = static_cast<Scalar>(options_.learning_rate);
    const auto b1 = static_cast<Scalar>(options_.beta1);
    const auto b2 = static_cast<Scalar>(options_.beta2);
    const auto bc1 = static_cast<Scalar>(1.0 - std::pow(options_.beta1, t));
    const auto bc2_sqrt = static_cast<Scalar>(std::sqrt(1.0 - std::pow(options_.beta2, t)));
    const auto eps = static_cast<Scalar>(options_.epsilon);
    const auto decay = static_cast<Scalar>(options_.learning_rate * options_.weight_decay);
    params.array() -= decay * mask_.array() * params.array();
    m_ = b1 * m_ + (Scalar(1) - b1) * gradient;
    v_ = b2 * v_ + (Scalar(1) - b2) * gradient.cwiseAbs2();
    // torch: denom = sqrt(v) / sqrt(bias_correction2) + eps; p -= lr / bias_correction1 * m /
    // denom.
    params.array() -= (lr / bc1) * m_.array() / (v_.array().sqrt() / bc2_sqrt + eps);
  }

  /// The hyperparameters.
  [[nodiscard]] const AdamWOptions& options() const noexcept { return options_; }
  /// Changes the learning rate (schedules).
  void set_learning_rate(double lr) {
    AdamWOptions o = options_;
    o.learning_rate = lr;
    o.validate();
    options_ = o;
  }
  /// Steps taken so far.
  [[nodiscard]] std::int64_t step() const noexcept { return step_; }
  /// The first moments.
  [[nodiscard]] const Vector& first_moment() const noexcept { return m_; }
  /// The second moments.
  [[nodiscard]] const Vector& second_moment() const noexcept { return v_; }
  /// The weight-decay mask.
  [[nodiscard]] const Vector& decay_mask() const noexcept { return mask_; }
  /// Restores a saved state (checkpoints); throws InvalidArgument on a size mismatch.
  void restore(std::int64_t step, Vector m, Vector v) {
    if (m.size() != m_.size() || v.size() != v_.size() || step < 0) {
      throw core::InvalidArgument("AdamW::restore: state does not fit the optimizer");
    }
    step_ = step;
    m_ = std::move(m);
    v_ = std::move(v);
  }

 private:
  AdamWOptions options_;
  Vector m_;
  Vector v_;
  Vector mask_;
  std::int64_t step_ = 0;
};

/// Scales `gradient` in place so that its global L2 norm is at most `max_norm`, as
/// torch.nn.utils.clip_grad_norm_: coef = max_norm / (norm + 1e-6), applied when coef < 1.
/// Returns the norm before clipping (a non-finite norm is returned and nothing is scaled).
template <typename Scalar>
double clip_grad_norm(Eigen::Ref<Eigen::Matrix<Scalar, Eigen::Dynamic, 1>> gradient,
                      double max_norm) {
  if (!(max_norm > 0.0)) throw core::InvalidArgument("clip_grad_norm: max_norm must be positive");
  const double norm = std::sqrt(gradient.template cast<double>().squaredNorm());
  if (!std::isfinite(norm)) return norm;
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1.0) gradient *= static_cast<Scalar>(coef);
  return norm;
}

/// The weight-decay mask of a layout: 1 on the tensors marked `decay` (weight matrices), 0 on
/// biases, LayerNorm parameters and embeddings (nanoGPT's grouping).
template <typename Scalar, typename Layout>
Eigen::Matrix<Scalar, Eigen::Dynamic, 1> decay_mask(const Layout& layout) {
  Eigen::Matrix<Scalar, Eigen::Dynamic, 1> mask =
      Eigen::Matrix<Scalar, Eigen::Dynamic, 1>::Zero(layout.size);
  for (const auto& t : layout.tensors) {
    if (t.decay) mask.segment(t.offset, t.size()).setOnes();
  }
  return mask;
}

}  // namespace lrft::examples::policy
