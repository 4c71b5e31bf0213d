// The quickstart: the most complete end-to-end path through lrft's tokenizer. Loads a recorded
// sample of robot actions (robosuite Panda teleoperation, actions.npy + episode_ends.npy beside
// it), cuts chunks of H = 10 steps within episodes, normalizes them (q01 -> -1, q99 -> +1),
// fits a FAST tokenizer (scale 10, vocabulary 1024, as UniversalActionProcessor.fit), encodes
// and decodes every chunk, and reports tokens per chunk and the reconstruction error.
//
//     lrft_quickstart [actions.npy] [output_dir]
//
// Without arguments it reads the repository's recording, data/real_actions/robosuite_v1_panda/
// actions.npy, relative to the current folder: run it from the repository's root (as
// scripts/demo does), or name the file.

#include <lrft/lrft.hpp>

#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <vector>

int main(int argc, char** argv) {
  namespace core = lrft::core;
  namespace tok = lrft::tokenizer;
  const std::filesystem::path actions_path =
      argc > 1 ? argv[1]
               : std::filesystem::path("data/real_actions/robosuite_v1_panda/actions.npy");
  const std::filesystem::path out_dir =
      argc > 2 ? argv[2] : std::filesystem::temp_directory_path() / "lrft_quickstart_fast";
  constexpr core::Index kHorizon = 10;
  try {
    const auto actions = core::read_npy(actions_path);
    if (actions.shape.size() != 2)
      throw core::FileError(actions_path.string(), "shape", "expected N x D");
    const auto n = static_cast<core::Index>(actions.shape[0]);
    const auto d = static_cast<core::Index>(actions.shape[1]);
    Eigen::MatrixXd samples(n, d);
    for (core::Index i = 0; i < n; ++i) {
      for (core::Index k = 0; k < d; ++k)
        samples(i, k) = actions.data[static_cast<std::size_t>(i * d + k)];
    }
    const auto ends_path = actions_path.parent_path() / "episode_ends.npy";
    std::vector<core::Index> ends;
    if (std::filesystem::exists(ends_path)) {
      for (double e : core::read_npy(ends_path).data) ends.push_back(static_cast<core::Index>(e));
    } else {
      ends.push_back(n);
    }

    // Normalize per dimension, then cut chunks of H steps that stay within one episode.
    const auto normalizer = core::QuantileNormalizer::fit(samples);
    const auto normalized = normalizer.normalize<double>(samples);
    if (!normalized) throw core::InvalidArgument(normalized.error().message);
    std::vector<core::ActionChunk> chunks;
    core::Index start = 0;
    for (const core::Index end : ends) {
      if (end > n || end < start)
        throw core::FileError(ends_path.string(), "", "episode ends out of order");
      for (core::Index t = start; t + kHorizon <= end; ++t)
        chunks.push_back(normalized->middleRows(t, kHorizon));
      start = end;
    }
    if (chunks.empty())
      throw core::InvalidArgument("no episode is " + std::to_string(kHorizon) + " steps long");

    const auto t0 = std::chrono::steady_clock::now();
    const auto fast = tok::FastTokenizer::fit(chunks);
    const auto t1 = std::chrono::steady_clock::now();
    fast.save(out_dir);

    // Encode and decode every chunk, reusing one Scratch (no allocation in the steady state).
    tok::FastTokenizer::Scratch scratch;
    core::TokenIds ids;
    core::ActionChunk decoded;
    std::size_t tokens = 0;
    std::size_t failures = 0;
    Eigen::VectorXd squared = Eigen::VectorXd::Zero(d);
    double worst = 0;
    const auto t2 = std::chrono::steady_clock::now();
    for (const auto& chunk : chunks) {
      if (!fast.encode_into(chunk, ids, scratch) ||
          !fast.decode_into(ids, {kHorizon, d}, decoded, scratch)) {
        ++failures;
        continue;
      }
      tokens += ids.size();
      squared += (decoded - chunk).colwise().squaredNorm().transpose();
      worst = std::max(worst, (decoded - chunk).cwiseAbs().maxCoeff());
    }
    const auto t3 = std::chrono::steady_clock::now();
    const auto ok = static_cast<double>(chunks.size() - failures);

    std::cout << "lrft " << lrft::kVersion << " quickstart: FAST on "
              << actions_path.filename().string() << " (" << n << " steps x " << d
              << " dimensions, " << ends.size() << " episodes)\n"
              << "chunks (H = " << kHorizon << "):        " << chunks.size() << "\n"
              << "alphabet [min, max]:     [" << fast.min_token() << ", "
              << fast.max_token().value_or(0) << "]\n"
              << "vocabulary:              " << fast.vocab_size() << " tokens, saved to "
              << out_dir.string() << "\n"
              << std::fixed << std::setprecision(2)
              << "tokens per chunk:        " << static_cast<double>(tokens) / ok << " (vs "
              << kHorizon * d << " coefficients)\n"
              << std::setprecision(4) << "RMSE per dimension:     ";
    for (core::Index k = 0; k < d; ++k) std::cout << " " << std::sqrt(squared[k] / (ok * kHorizon));
    std::cout << "  (normalized units)\n"
              << "largest error:           " << worst << "\n"
              << "chunks not round-tripping: " << failures << "\n"
              << std::setprecision(1) << "fit time:                "
              << std::chrono::duration<double, std::milli>(t1 - t0).count() << " ms\n"
              << "encode + decode:         "
              << std::chrono::duration<double, std::micro>(t3 - t2).count() /
                     static_cast<double>(chunks.size())
              << " us per chunk\n";
    return failures == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "lrft_quickstart: " << e.what() << "\n";
    return 1;
  }
}
