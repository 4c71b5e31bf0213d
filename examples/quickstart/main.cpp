// The quickstart: the most complete end-to-end path through lrft that exists so far.
// Normalizes a recorded sample of robot actions and shows the statistics and a round trip.

#include <lrft/lrft.hpp>

#include <filesystem>
#include <iomanip>
#include <iostream>

int main(int argc, char** argv) {
  namespace core = lrft::core;
  const std::filesystem::path actions_path =
      argc > 1 ? argv[1] : std::filesystem::path(LRFT_QUICKSTART_DATA);
  try {
    const auto array = core::read_npy(actions_path);
    if (array.shape.size() != 2) throw core::FileError(actions_path.string(), "shape", "expected N x D");
    const auto n = static_cast<core::Index>(array.shape[0]);
    const auto d = static_cast<core::Index>(array.shape[1]);
    Eigen::MatrixXd samples(n, d);
    for (core::Index i = 0; i < n; ++i) {
      for (core::Index k = 0; k < d; ++k) samples(i, k) = array.data[static_cast<std::size_t>(i * d + k)];
    }
    const auto normalizer = core::QuantileNormalizer::fit(samples);
    std::cout << "lrft " << lrft::kVersion << " quickstart\n"
              << "actions: " << actions_path.filename().string() << " (" << n << " steps x " << d
              << " dimensions)\n\n"
              << "dimension        q01        q99\n";
    for (core::Index k = 0; k < d; ++k) {
      std::cout << std::setw(9) << k << std::setw(11) << std::setprecision(4)
                << normalizer.q01()[static_cast<std::size_t>(k)] << std::setw(11)
                << normalizer.q99()[static_cast<std::size_t>(k)] << "\n";
    }
    const core::ActionChunk first = samples.topRows(std::min<core::Index>(n, 10));
    const auto normalized = normalizer.normalize<double>(first);
    const auto back = normalizer.unnormalize<double>(*normalized);
    std::cout << "\nfirst 10 steps normalized to [" << normalized->minCoeff() << ", "
              << normalized->maxCoeff() << "]; round-trip error "
              << (*back - first).cwiseAbs().maxCoeff() << "\n";
  } catch (const std::exception& e) {
    std::cerr << "quickstart: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
