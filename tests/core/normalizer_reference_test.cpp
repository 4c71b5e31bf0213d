// The normalizer's statistics against numpy.quantile (linear interpolation, its default).
#include "lrft/core/normalizer.hpp"
#include "lrft/core/rng.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace lrft::core {
namespace {

TEST(QuantileNormalizerReference, FitEqualsNumpyQuantile) {
  Rng rng(11);
  for (int n : {1, 2, 7, 100, 1001}) {
    Eigen::MatrixXd samples(n, 3);
    for (int i = 0; i < n; ++i) {
      samples(i, 0) = rng.normal();
      samples(i, 1) = rng.uniform(-5, 5);
      samples(i, 2) = std::round(rng.uniform(0, 4));  // ties
    }
    nlohmann::json rows = nlohmann::json::array();
    for (int i = 0; i < n; ++i) rows.push_back({samples(i, 0), samples(i, 1), samples(i, 2)});
    const std::string out = testing_support::run_python(R"(
import json, sys
import numpy as np
x = np.array(json.load(sys.stdin), dtype=np.float64)
print(json.dumps({"q01": np.quantile(x, 0.01, axis=0).tolist(),
                  "q99": np.quantile(x, 0.99, axis=0).tolist()}))
)",
                                                        rows.dump());
    const auto expected = nlohmann::json::parse(out);
    const auto fitted = QuantileNormalizer::fit(samples);
    for (int d = 0; d < 3; ++d) {
      EXPECT_NEAR(fitted.q01()[d], expected["q01"][d].get<double>(), 1e-12) << "n=" << n;
      EXPECT_NEAR(fitted.q99()[d], expected["q99"][d].get<double>(), 1e-12) << "n=" << n;
    }
  }
}

}  // namespace
}  // namespace lrft::core
