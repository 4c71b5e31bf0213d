// A consumer of lrft: includes everything and uses a little of it.
#include <lrft/ceres.hpp>

#include <iostream>

int main() {
  lrft::core::ActionChunk chunk(2, 1);
  chunk << 0.0, 1.0;
  const auto normalizer = lrft::core::QuantileNormalizer::fit(chunk);
  const auto normalized = normalizer.normalize<double>(chunk);
  if (!normalized || normalized->rows() != 2) return 1;
  std::cout << "lrft consumer ok " << lrft::kVersion << "\n";
  return 0;
}
