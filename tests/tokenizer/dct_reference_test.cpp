// DCT and quantization against scipy.fft.dct / idct (norm="ortho") and numpy.around, through
// Debian's /usr/bin/python3.
#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/dct.hpp>
#include <lrft/tokenizer/quantize.hpp>

#include "support/process.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace {

using lrft::testing_support::run_python;

constexpr const char* kScript = R"PY(
import sys
import numpy as np
from scipy.fft import dct, idct
data = sys.stdin.read().split()
pos = 0
out = []
count = int(data[pos]); pos += 1
for _ in range(count):
    h, d = int(data[pos]), int(data[pos + 1]); pos += 2
    scale = float(data[pos]); pos += 1
    x = np.array([float(v) for v in data[pos:pos + h * d]]).reshape(h, d); pos += h * d
    c = dct(x, axis=0, norm="ortho")
    b = idct(x, axis=0, norm="ortho")
    q = np.around(c * scale)
    out.append(" ".join(repr(float(v)) for v in np.concatenate([c.ravel(), b.ravel(), q.ravel()])))
print("\n".join(out))
)PY";

struct Case {
  Eigen::MatrixXd x;
  double scale;
};

std::vector<Case> make_cases() {
  lrft::core::Rng rng(20251213);
  std::vector<Case> cases;
  for (int h : {1, 2, 3, 5, 7, 10, 16, 25, 50, 64, 100}) {
    for (int d : {1, 2, 7, 14}) {
      Eigen::MatrixXd random(h, d);
      Eigen::MatrixXd smooth(h, d);
      for (int j = 0; j < d; ++j) {
        const double phase = rng.uniform(0.0, 6.28);
        const double freq = rng.uniform(0.1, 2.0);
        for (int t = 0; t < h; ++t) {
          random(t, j) = rng.normal(0.0, 1.0);
          smooth(t, j) = std::sin(phase + freq * t / std::max(1, h - 1) * 3.14159) * 0.8;
        }
      }
      cases.push_back({random, 10.0});
      cases.push_back({smooth, 10.0});
      cases.push_back({smooth, 255.0});
    }
  }
  // Values on exact halves after scaling: half to even decides them.
  Eigen::MatrixXd halves(4, 1);
  halves << 0.05, 0.15, 0.25, -0.35;
  cases.push_back({halves, 10.0});
  return cases;
}

std::string render(const std::vector<Case>& cases) {
  std::ostringstream text;
  text.precision(17);
  text << cases.size() << "\n";
  for (const auto& c : cases) {
    text << c.x.rows() << " " << c.x.cols() << " " << c.scale << "\n";
    for (Eigen::Index t = 0; t < c.x.rows(); ++t) {
      for (Eigen::Index j = 0; j < c.x.cols(); ++j) text << c.x(t, j) << " ";
    }
    text << "\n";
  }
  return text.str();
}

TEST(DctReference, MatchesScipyAndNumpyAround) {
  const auto cases = make_cases();
  const std::string output = run_python(kScript, render(cases));
  std::istringstream lines(output);
  std::size_t checked = 0;
  for (const auto& c : cases) {
    const auto h = c.x.rows();
    const auto d = c.x.cols();
    std::vector<double> values(static_cast<std::size_t>(3 * h * d));
    for (double& v : values) ASSERT_TRUE(lines >> v) << "python printed too little";
    Eigen::MatrixXd coeff(h, d);
    Eigen::MatrixXd back(h, d);
    Eigen::MatrixXd q(h, d);
    lrft::tokenizer::dct_ortho<double>(c.x, coeff);
    lrft::tokenizer::idct_ortho<double>(c.x, back);
    const std::vector<double> scale{c.scale};
    lrft::tokenizer::scale_and_round<double>(coeff, scale, q);
    const double size = std::max(1.0, c.x.cwiseAbs().maxCoeff() * std::sqrt(double(h)));
    for (Eigen::Index k = 0; k < h; ++k) {
      for (Eigen::Index j = 0; j < d; ++j) {
        const auto i = static_cast<std::size_t>(k * d + j);
        EXPECT_NEAR(coeff(k, j), values[i], 1e-12 * size) << "dct H=" << h << " D=" << d;
        EXPECT_NEAR(back(k, j), values[static_cast<std::size_t>(h * d) + i], 1e-12 * size)
            << "idct H=" << h;
        // Rounding agrees unless the scaled value sits within rounding noise of a half.
        const double scaled = values[i] * c.scale;
        if (std::abs(std::abs(scaled - std::floor(scaled)) - 0.5) > 1e-9 ||
            scaled == std::floor(scaled) + 0.5) {
          EXPECT_EQ(q(k, j), values[static_cast<std::size_t>(2 * h * d) + i])
              << "around H=" << h << " D=" << d;
        }
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 10000U);
}

}  // namespace
