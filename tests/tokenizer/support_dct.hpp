#pragma once
// Test support for the DCT tests (dct_test.cpp with the build's flags, dct_native_test.cpp with
// -march=native): the transforms written straight from their definitions.

#include <Eigen/Core>

#include <cmath>

namespace lrft::testing_support {

// The orthonormal DCT-II basis from its definition, C(k, n) = s_k cos(pi k (2n+1) / (2H)), in
// long double.
inline Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> naive_dct_basis(Eigen::Index h) {
  Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic> c(h, h);
  const long double pi = std::acos(-1.0L);
  for (Eigen::Index k = 0; k < h; ++k) {
    const long double s = k == 0 ? std::sqrt(1.0L / h) : std::sqrt(2.0L / h);
    for (Eigen::Index n = 0; n < h; ++n) c(k, n) = s * std::cos(pi * k * (2 * n + 1) / (2.0L * h));
  }
  return c;
}

// The DCT-II, C x, summed in long double.
inline Eigen::MatrixXd naive_dct(const Eigen::MatrixXd& x) {
  return (naive_dct_basis(x.rows()) * x.cast<long double>()).cast<double>();
}

// The DCT-III (the inverse of naive_dct), C^T x, summed in long double.
inline Eigen::MatrixXd naive_idct(const Eigen::MatrixXd& x) {
  return (naive_dct_basis(x.rows()).transpose() * x.cast<long double>()).cast<double>();
}

}  // namespace lrft::testing_support
