// The example policy: gradients against finite differences (every tensor, both backward
// passes), batching and causality, KV-cached sampling against recomputation, AdamW, clipping,
// the word vocabulary, checkpoints and bad input.
#include "policy/policy.hpp"
#include "support/policy_configs.hpp"
#include "support/process.hpp"

#include <lrft/core/errors.hpp>
#include <lrft/core/rng.hpp>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

namespace {

using lrft::core::FileError;
using lrft::core::Index;
using lrft::core::InvalidArgument;
using lrft::core::Rng;
using lrft::core::TokenId;
using lrft::core::TokenIds;
using lrft::testing_support::tiny_policy_config;
using namespace lrft::examples::policy;
using ::testing::HasSubstr;

// Sets every parameter to a random value (gains near 1), so that biases, gains and attention
// are all away from their special initial values.
template <typename Scalar>
void randomize(TransformerPolicy<Scalar>& policy, std::uint64_t seed, double stddev = 0.4) {
  Rng rng(seed);
  for (const TensorInfo& t : policy.layout().tensors) {
    const bool gain = t.name.find("gain") != std::string::npos;
    for (Index i = 0; i < t.size(); ++i) {
      policy.parameters()(t.offset + i) =
          static_cast<Scalar>((gain ? 1.0 : 0.0) + rng.normal(0.0, stddev));
    }
  }
}

// A fixed batch of three sequences of different lengths, one with a weight mask.
template <typename Scalar>
struct Fixture {
  std::vector<std::vector<Scalar>> states = {{0.5, -1.0, 0.25}, {-0.3, 0.8, 1.2}, {1.0, 0.0, -0.7}};
  std::vector<std::vector<std::int32_t>> words = {{2, 3, 4}, {1}, {}};
  std::vector<TokenIds> completions = {{3, 1, 4, 1, 5, 7}, {2, 7}, {6, 6, 0, 1}};
  std::vector<std::vector<Scalar>> weights = {{}, {1.0, 0.5}, {0.0, 1.0, 2.0, 1.0}};

  std::vector<Sequence<Scalar>> batch() const {
    std::vector<Sequence<Scalar>> out;
    for (std::size_t i = 0; i < states.size(); ++i) {
      out.push_back({{states[i], words[i]}, completions[i], weights[i]});
    }
    return out;
  }
  std::vector<Prompt<Scalar>> prompts() const {
    std::vector<Prompt<Scalar>> out;
    for (std::size_t i = 0; i < states.size(); ++i) out.push_back({states[i], words[i]});
    return out;
  }
};

// Checks `analytic` against central differences of `loss` for every element of every tensor.
template <typename LossFn>
void expect_gradient_matches(TransformerPolicy<double>& policy, const Eigen::VectorXd& analytic,
                             LossFn&& loss) {
  const double h = 1e-5;
  ASSERT_EQ(analytic.size(), policy.parameter_count());
  for (const TensorInfo& t : policy.layout().tensors) {
    double worst = 0.0;
    double largest = 0.0;
    for (Index i = 0; i < t.size(); ++i) {
      double& p = policy.parameters()(t.offset + i);
      const double saved = p;
      p = saved + h;
      const double up = loss();
      p = saved - h;
      const double down = loss();
      p = saved;
      const double numeric = (up - down) / (2 * h);
      const double a = analytic(t.offset + i);
      worst = std::max(worst, std::abs(a - numeric) / std::max(1.0, std::abs(numeric)));
      largest = std::max(largest, std::abs(numeric));
    }
    EXPECT_LT(worst, 1e-7) << "tensor " << t.name;
    // Every tensor must actually influence the loss, or the check proves nothing about it.
    EXPECT_GT(largest, 1e-6) << "tensor " << t.name << " has no effect on the loss";
  }
}

TEST(PolicyGradient, CrossEntropyMatchesFiniteDifferencesForEveryTensor) {
  TransformerPolicy<double> policy(tiny_policy_config(), 1);
  policy.set_threads(1);
  randomize(policy, 2);
  Fixture<double> fx;
  const auto batch = fx.batch();
  Tape<double> tape;
  Eigen::VectorXd gradient;
  const double loss = policy.cross_entropy(batch, &gradient, tape);
  EXPECT_TRUE(std::isfinite(loss));
  Tape<double> scratch;
  expect_gradient_matches(policy, gradient,
                          [&] { return policy.cross_entropy(batch, nullptr, scratch); });
}

TEST(PolicyGradient, LogProbBackwardMatchesFiniteDifferencesForEveryTensor) {
  TransformerPolicy<double> policy(tiny_policy_config(), 3);
  policy.set_threads(1);
  randomize(policy, 4);
  Fixture<double> fx;
  fx.weights = {{}, {}, {}};
  const auto batch = fx.batch();
  const double temperature = 0.7;
  Tape<double> tape;
  const Eigen::MatrixXd logp = policy.log_probs(batch, temperature, tape);
  ASSERT_EQ(logp.rows(), 3);
  ASSERT_EQ(logp.cols(), 6);
  // loss = sum_bj J_bj logp_bj with a fixed random J (zero past each completion's end).
  Rng rng(5);
  Eigen::MatrixXd J = Eigen::MatrixXd::NullaryExpr(3, 6, [&] { return rng.normal(); });
  for (Index b = 0; b < 3; ++b) {
    for (Index j = static_cast<Index>(fx.completions[static_cast<std::size_t>(b)].size()); j < 6;
         ++j)
      J(b, j) = 0;
  }
  Eigen::VectorXd gradient;
  policy.backward_log_probs(tape, J, gradient);
  Tape<double> scratch;
  expect_gradient_matches(policy, gradient, [&] {
    return policy.log_probs(batch, temperature, scratch).cwiseProduct(J).sum();
  });
}

TEST(PolicyForward, CrossEntropyIsTheWeightedMeanOfNegativeLogProbs) {
  TransformerPolicy<double> policy(tiny_policy_config(), 6);
  randomize(policy, 7);
  Fixture<double> fx;
  const auto batch = fx.batch();
  Tape<double> tape;
  const Eigen::MatrixXd logp = policy.log_probs(batch, 1.0, tape);
  double total = 0.0, weight = 0.0;
  for (std::size_t b = 0; b < 3; ++b) {
    for (std::size_t j = 0; j < fx.completions[b].size(); ++j) {
      const double w = fx.weights[b].empty() ? 1.0 : fx.weights[b][j];
      total -= w * logp(static_cast<Index>(b), static_cast<Index>(j));
      weight += w;
    }
  }
  EXPECT_NEAR(policy.cross_entropy(batch, nullptr, tape), total / weight, 1e-12);
}

TEST(PolicyForward, BatchingAndPaddingDoNotChangeASequencesLogProbs) {
  TransformerPolicy<double> policy(tiny_policy_config(), 8);
  randomize(policy, 9);
  Fixture<double> fx;
  const auto batch = fx.batch();
  Tape<double> tape;
  const Eigen::MatrixXd together = policy.log_probs(batch, 0.9, tape);
  for (std::size_t b = 0; b < batch.size(); ++b) {
    const Eigen::MatrixXd alone = policy.log_probs(std::span(&batch[b], 1), 0.9, tape);
    for (Index j = 0; j < alone.cols(); ++j) {
      EXPECT_NEAR(alone(0, j), together(static_cast<Index>(b), j), 1e-12) << "sequence " << b;
    }
  }
}

TEST(PolicyForward, IsCausalAndConditionedOnStateAndWords) {
  TransformerPolicy<double> policy(tiny_policy_config(), 10);
  randomize(policy, 11);
  Fixture<double> fx;
  Tape<double> tape;
  auto batch = fx.batch();
  const Eigen::MatrixXd base = policy.log_probs(std::span(batch.data(), 1), 1.0, tape);
  // Changing token 3 changes the log-probabilities from token 4 on, never before.
  TokenIds changed = fx.completions[0];
  changed[3] = 2;
  batch[0].completion = changed;
  const Eigen::MatrixXd after = policy.log_probs(std::span(batch.data(), 1), 1.0, tape);
  for (Index j = 0; j < 3; ++j) EXPECT_DOUBLE_EQ(after(0, j), base(0, j)) << j;
  EXPECT_GT(std::abs(after(0, 4) - base(0, 4)), 1e-9);
  // The state and the words reach the very first prediction.
  batch = fx.batch();
  std::vector<double> other_state = {0.5, -1.0, 0.3};
  batch[0].prompt.state = other_state;
  EXPECT_GT(std::abs(policy.log_probs(std::span(batch.data(), 1), 1.0, tape)(0, 0) - base(0, 0)),
            1e-9);
  batch = fx.batch();
  std::vector<std::int32_t> other_words = {2, 4, 4};
  batch[0].prompt.words = other_words;
  EXPECT_GT(std::abs(policy.log_probs(std::span(batch.data(), 1), 1.0, tape)(0, 0) - base(0, 0)),
            1e-9);
}

#if defined(LRFT_HAVE_OPENMP)
TEST(PolicyDataParallel, ResultsDependOnTheShardCountNotOnTheThreads) {
  TransformerPolicy<double> policy(tiny_policy_config(), 33);
  randomize(policy, 34);
  Fixture<double> fx;
  const auto batch = fx.batch();
  Rng rng(35);
  const Eigen::MatrixXd J = Eigen::MatrixXd::NullaryExpr(3, 6, [&] { return rng.normal(); });
  const int threads_before = omp_get_max_threads();
  const auto pass = [&](int threads) {
    omp_set_num_threads(threads);
    ShardedTape<double> state;
    Eigen::VectorXd ce_gradient;
    Eigen::VectorXd logp_gradient;
    const double loss =
        data_parallel_cross_entropy(policy, std::span(batch), &ce_gradient, state, 3);
    const Eigen::MatrixXd logp =
        data_parallel_log_prob_backward(policy, std::span(batch), 0.7, J, logp_gradient, state, 3);
    return std::tuple{loss, ce_gradient, logp, logp_gradient};
  };
  const auto one = pass(1);
  const auto two = pass(2);
  omp_set_num_threads(threads_before);
  EXPECT_EQ(std::get<0>(one), std::get<0>(two));
  EXPECT_TRUE(std::get<1>(one) == std::get<1>(two));
  EXPECT_TRUE(std::get<2>(one) == std::get<2>(two));
  EXPECT_TRUE(std::get<3>(one) == std::get<3>(two));
  // With one thread the shards run on the calling thread (no count forced per shard).
  TransformerPolicy<float> sampler_policy(tiny_policy_config(), 36);
  randomize(sampler_policy, 37, 0.6);
  Fixture<float> fs;
  const auto prompts = fs.prompts();
  std::mutex mutex;
  std::set<std::thread::id> seen;
  SamplingOptions<float> options;
  options.temperature = 1.0;
  options.logits_processor = [&](Index, lrft::core::TokenSpan, std::span<float>) {
    const std::lock_guard lock(mutex);
    seen.insert(std::this_thread::get_id());
  };
  omp_set_num_threads(1);
  Rng rng_sample(38);
  std::vector<KvCache<float>> caches;
  (void)sample_parallel(sampler_policy, std::span(prompts), options, rng_sample, caches, 3);
  omp_set_num_threads(threads_before);
  EXPECT_EQ(seen, (std::set<std::thread::id>{std::this_thread::get_id()}));
}
#endif

TEST(PolicyDataParallel, ShardedPassesEqualTheSingleBatchPass) {
  TransformerPolicy<double> policy(tiny_policy_config(), 30);
  randomize(policy, 31);
  Fixture<double> fx;
  const auto batch = fx.batch();
  Tape<double> tape;
  Eigen::VectorXd expected;
  const double loss = policy.cross_entropy(batch, &expected, tape);
  const Eigen::MatrixXd logp = policy.log_probs(batch, 0.7, tape);
  Rng rng(32);
  const Eigen::MatrixXd J = Eigen::MatrixXd::NullaryExpr(3, 6, [&] { return rng.normal(); });
  Eigen::VectorXd expected_logp_gradient;
  policy.backward_log_probs(tape, J, expected_logp_gradient);
  ShardedTape<double> state;
  for (int shards : {1, 2, 3, 5}) {
    Eigen::VectorXd gradient;
    EXPECT_NEAR(data_parallel_cross_entropy(policy, std::span(batch), &gradient, state, shards),
                loss, 1e-12);
    EXPECT_TRUE(gradient.isApprox(expected, 1e-12)) << shards;
    const Eigen::MatrixXd sharded =
        data_parallel_log_prob_backward(policy, std::span(batch), 0.7, J, gradient, state, shards);
    EXPECT_TRUE(sharded.isApprox(logp, 1e-12)) << shards;
    EXPECT_TRUE(gradient.isApprox(expected_logp_gradient, 1e-12)) << shards;
  }
  // A shard whose weights are all zero contributes nothing, and input errors still surface.
  auto zero_first = fx.batch();
  std::vector<double> zeros(6, 0.0);
  zero_first[0].weights = zeros;
  Eigen::VectorXd single, sharded;
  const double l1 = policy.cross_entropy(zero_first, &single, tape);
  EXPECT_NEAR(data_parallel_cross_entropy(policy, std::span<const Sequence<double>>(zero_first),
                                          &sharded, state, 3),
              l1, 1e-12);
  EXPECT_TRUE(sharded.isApprox(single, 1e-12));
  std::vector<double> bad_state = {1.0};
  zero_first[0].prompt.state = bad_state;
  EXPECT_THROW((void)data_parallel_cross_entropy(
                   policy, std::span<const Sequence<double>>(zero_first), &sharded, state, 3),
               InvalidArgument);
}

TEST(PolicySampling, CachedSamplingEqualsRecomputationByTeacherForcing) {
  PolicyConfig config = tiny_policy_config();
  TransformerPolicy<double> policy(config, 12);
  randomize(policy, 13, 0.6);
  Fixture<double> fx;
  const auto prompts = fx.prompts();
  // Capture the logits the cached sampler sees at each step.
  std::vector<std::vector<std::vector<double>>> seen(prompts.size());
  SamplingOptions<double> options;
  options.temperature = 0.8;
  options.logits_processor = [&](Index b, lrft::core::TokenSpan so_far, std::span<double> logits) {
    EXPECT_EQ(seen[static_cast<std::size_t>(b)].size(), so_far.size());
    seen[static_cast<std::size_t>(b)].emplace_back(logits.begin(), logits.end());
  };
  Rng rng(14);
  const auto completions = sample(policy, std::span(prompts), options, rng);
  ASSERT_EQ(completions.size(), prompts.size());
  Tape<double> tape;
  for (std::size_t b = 0; b < prompts.size(); ++b) {
    const auto& c = completions[b];
    ASSERT_FALSE(c.ids.empty());
    ASSERT_EQ(c.ids.size(), c.logp.size());
    EXPECT_EQ(c.ended, c.ids.back() == static_cast<TokenId>(config.eos_id()));
    if (!c.ended) {
      EXPECT_EQ(static_cast<Index>(c.ids.size()), config.max_completion());
    }
    const Sequence<double> seq{prompts[b], c.ids, {}};
    const Eigen::MatrixXd logp = policy.log_probs(std::span(&seq, 1), 0.8, tape);
    const auto& logits = tape.logits;
    for (std::size_t j = 0; j < c.ids.size(); ++j) {
      EXPECT_NEAR(c.logp[j], logp(0, static_cast<Index>(j)), 1e-10) << b << "," << j;
      for (Index k = 0; k < config.output_vocab(); ++k) {
        EXPECT_NEAR(seen[b][j][static_cast<std::size_t>(k)], logits(k, static_cast<Index>(j)),
                    1e-10);
      }
    }
  }
}

TEST(PolicySampling, GreedyPicksTheArgmaxOfTheRecomputedLogits) {
  TransformerPolicy<double> policy(tiny_policy_config(), 15);
  randomize(policy, 16, 0.6);
  Fixture<double> fx;
  const auto prompts = fx.prompts();
  SamplingOptions<double> options;
  options.temperature = 0.0;
  Rng rng(17);
  const auto completions = sample(policy, std::span(prompts), options, rng);
  Tape<double> tape;
  for (std::size_t b = 0; b < prompts.size(); ++b) {
    const Sequence<double> seq{prompts[b], completions[b].ids, {}};
    policy.forward(std::span(&seq, 1), tape);
    for (std::size_t j = 0; j < completions[b].ids.size(); ++j) {
      Index best = 0;
      tape.logits.col(static_cast<Index>(j)).maxCoeff(&best);
      EXPECT_EQ(completions[b].ids[j], best) << b << "," << j;
    }
  }
}

TEST(PolicySampling, IsDeterministicForASeedAndHonoursConstraints) {
  PolicyConfig config = tiny_policy_config();
  TransformerPolicy<float> policy(config, 18);
  randomize(policy, 19, 0.6);
  Fixture<float> fx;
  const auto prompts = fx.prompts();
  SamplingOptions<float> options;
  options.temperature = 1.5;
  Rng a(20), b(20), c(21);
  const auto first = sample(policy, std::span(prompts), options, a);
  const auto again = sample(policy, std::span(prompts), options, b);
  const auto other = sample(policy, std::span(prompts), options, c);
  bool any_difference = false;
  for (std::size_t i = 0; i < prompts.size(); ++i) {
    EXPECT_EQ(first[i].ids, again[i].ids);
    EXPECT_EQ(first[i].logp, again[i].logp);
    any_difference = any_difference || first[i].ids != other[i].ids;
  }
  EXPECT_TRUE(any_difference);
  // Sharded sampling gives the same completions as one batch, whatever the shard count.
  for (int shards : {1, 2, 3}) {
    Rng same(20);
    std::vector<KvCache<float>> caches;
    const auto sharded = sample_parallel(policy, std::span(prompts), options, same, caches, shards);
    ASSERT_EQ(sharded.size(), first.size());
    for (std::size_t i = 0; i < prompts.size(); ++i) {
      EXPECT_EQ(sharded[i].ids, first[i].ids) << shards;
      // Smaller batches change the products' summation order, so logp agree to rounding.
      ASSERT_EQ(sharded[i].logp.size(), first[i].logp.size());
      for (std::size_t t = 0; t < first[i].logp.size(); ++t)
        EXPECT_NEAR(sharded[i].logp[t], first[i].logp[t], 1e-5f);
    }
  }

  // Exactly 5 tokens: eos forbidden before 5, and at most 5.
  options.min_tokens = 5;
  options.max_tokens = 5;
  options.logits_processor = [](Index, lrft::core::TokenSpan, std::span<float> logits) {
    logits[2] = -std::numeric_limits<float>::infinity();  // token 2 is never allowed
  };
  for (int round = 0; round < 20; ++round) {
    for (const auto& completion : sample(policy, std::span(prompts), options, a)) {
      ASSERT_EQ(completion.ids.size(), 5u);
      for (TokenId id : completion.ids) {
        EXPECT_NE(id, 2);
        EXPECT_NE(id, static_cast<TokenId>(config.eos_id()));
      }
    }
  }
  options.logits_processor = [](Index, lrft::core::TokenSpan, std::span<float> logits) {
    for (float& z : logits) z = -std::numeric_limits<float>::infinity();
  };
  EXPECT_THROW((void)sample(policy, std::span(prompts), options, a), InvalidArgument);
  options.logits_processor = {};
  options.max_tokens = config.max_completion() + 1;
  EXPECT_THROW((void)sample(policy, std::span(prompts), options, a), InvalidArgument);
}

TEST(PolicyTraining, AdamWOverfitsATinyDatasetThatGreedySamplingThenReproduces) {
  PolicyConfig config = tiny_policy_config();
  config.d_model = 16;
  config.d_ff = 32;
  TransformerPolicy<float> policy(config, 22);
  Fixture<float> fx;
  fx.weights = {{}, {}, {}};
  fx.completions[2].push_back(static_cast<TokenId>(config.eos_id()));
  const auto batch = fx.batch();
  AdamWOptions options;
  options.learning_rate = 1e-2;
  AdamW<float> adam(policy.parameter_count(), options, decay_mask<float>(policy.layout()));
  Tape<float> tape;
  Eigen::VectorXf gradient;
  const float initial = policy.cross_entropy(batch, &gradient, tape);
  float loss = initial;
  for (int step = 0; step < 150; ++step) {
    loss = policy.cross_entropy(batch, &gradient, tape);
    clip_grad_norm<float>(gradient, 1.0);
    adam.step(policy.parameters(), gradient);
  }
  EXPECT_GT(initial, 1.5f);
  EXPECT_LT(loss, 0.05f);
  SamplingOptions<float> greedy;
  greedy.temperature = 0.0;
  Rng rng(23);
  const auto prompts = fx.prompts();
  const auto out = sample(policy, std::span(prompts), greedy, rng);
  for (std::size_t b = 0; b < prompts.size(); ++b) EXPECT_EQ(out[b].ids, fx.completions[b]) << b;
}

TEST(AdamW, FollowsTorchsUpdateRule) {
  AdamWOptions options;
  options.learning_rate = 0.1;
  options.weight_decay = 0.5;
  // Decay applies to the first element only.
  AdamW<double> adam(2, options, Eigen::Vector2d(1.0, 0.0));
  Eigen::VectorXd p(2);
  p << 2.0, -3.0;
  Eigen::VectorXd g(2);
  g << 0.4, -0.2;
  adam.step(p, g);
  // Step 1: m_hat = g, v_hat = g^2, so the Adam part moves each coordinate by lr * sign(g)
  // (up to eps); the decay multiplies the first by (1 - lr * wd) before.
  EXPECT_NEAR(p(0), 2.0 * (1 - 0.05) - 0.1, 1e-7);
  EXPECT_NEAR(p(1), -3.0 + 0.1, 1e-7);
  // Step 2 with gradient (0.4, 0.2), moments written out by hand.
  g << 0.4, 0.2;
  const Eigen::Vector2d before = p;
  adam.step(p, g);
  // After step 1: m = 0.1 g, v = 0.001 g^2 with g = (0.4, -0.2).
  const double m0 = 0.9 * (0.1 * 0.4) + 0.1 * 0.4, v0 = 0.999 * (0.001 * 0.16) + 0.001 * 0.16;
  const double m1 = 0.9 * (0.1 * -0.2) + 0.1 * 0.2, v1 = 0.999 * (0.001 * 0.04) + 0.001 * 0.04;
  const double bc1 = 1 - 0.81, bc2 = 1 - 0.999 * 0.999;
  EXPECT_NEAR(p(0), before(0) * 0.95 - 0.1 * (m0 / bc1) / (std::sqrt(v0 / bc2) + 1e-8), 1e-9);
  EXPECT_NEAR(p(1), before(1) - 0.1 * (m1 / bc1) / (std::sqrt(v1 / bc2) + 1e-8), 1e-9);
  EXPECT_EQ(adam.step(), 2);
  g(0) = std::nan("");
  EXPECT_THROW(adam.step(p, g), InvalidArgument);
  EXPECT_THROW(AdamW<double>(2, AdamWOptions{.learning_rate = -1.0}), InvalidArgument);
}

TEST(ClipGradNorm, ScalesToTheMaximumNormOnlyWhenAbove) {
  Eigen::VectorXf g(3);
  g << 3.0f, 4.0f, 0.0f;
  EXPECT_NEAR(clip_grad_norm<float>(g, 1.0), 5.0, 1e-6);
  EXPECT_NEAR(g.norm(), 1.0, 1e-5);
  EXPECT_NEAR(g(0) / g(1), 0.75, 1e-6);
  g << 0.3f, 0.4f, 0.0f;
  EXPECT_NEAR(clip_grad_norm<float>(g, 1.0), 0.5, 1e-6);
  EXPECT_FLOAT_EQ(g(1), 0.4f);
  EXPECT_THROW(clip_grad_norm<float>(g, 0.0), InvalidArgument);
}

TEST(WordVocabulary, BuildsSortedLowercaseWordsWithPadAndUnknown) {
  const std::vector<std::string> instructions = {"Put the bowl on the plate.", "open the drawer"};
  const auto vocab = WordVocabulary::build(instructions);
  EXPECT_EQ(vocab.words(), (std::vector<std::string>{"<pad>", "<unk>", "bowl", "drawer", "on",
                                                     "open", "plate", "put", "the"}));
  EXPECT_EQ(vocab.encode("put THE spoon"),
            (std::vector<std::int32_t>{7, 8, WordVocabulary::kUnknown}));
  EXPECT_EQ(WordVocabulary::from_words(vocab.words()), vocab);
  EXPECT_THROW(WordVocabulary::from_words({"<pad>", "<unk>", "a", "a"}), InvalidArgument);
  EXPECT_THROW(WordVocabulary::from_words({"a"}), InvalidArgument);
}

// --- checkpoints -------------------------------------------------------------------------------

struct CheckpointFixture {
  PolicyConfig config = [] {
    PolicyConfig c = tiny_policy_config();
    c.word_vocab = 9;
    return c;
  }();
  WordVocabulary words = WordVocabulary::build(
      std::vector<std::string>{"Put the bowl on the plate.", "open the drawer"});
  TransformerPolicy<float> policy{config, 24};
  AdamW<float> adam{policy.parameter_count(), AdamWOptions{}, decay_mask<float>(policy.layout())};
  Fixture<float> fx;

  void train(int steps) {
    Tape<float> tape;
    Eigen::VectorXf gradient;
    const auto batch = fx.batch();
    for (int i = 0; i < steps; ++i) {
      (void)policy.cross_entropy(batch, &gradient, tape);
      adam.step(policy.parameters(), gradient);
    }
  }
};

TEST(Checkpoint, RoundTripsAndResumedTrainingEqualsUninterrupted) {
  lrft::testing_support::TempDir dir;
  const auto path = dir / "policy.ckpt";
  CheckpointFixture a;
  a.train(3);
  save_checkpoint(path, a.policy, &a.adam, fingerprint("tokenizer-json"), a.words, {{"stage", 2}});
  EXPECT_FALSE(std::filesystem::exists(path.string() + ".tmp"));
  const auto loaded = load_checkpoint<float>(path, fingerprint("tokenizer-json"));
  EXPECT_EQ(loaded.config, a.config);
  EXPECT_EQ(loaded.words, a.words);
  EXPECT_EQ(loaded.metadata.at("stage"), 2);
  EXPECT_EQ(loaded.parameters, a.policy.parameters());
  EXPECT_EQ(loaded.optimizer_step, 3);
  CheckpointFixture b;
  b.policy = loaded.policy();
  b.adam = loaded.optimizer();
  a.train(2);
  b.train(2);
  EXPECT_EQ(a.policy.parameters(), b.policy.parameters());
  // A float checkpoint loads into a double policy with the same values.
  const auto wide = load_checkpoint<double>(path);
  EXPECT_EQ(wide.parameters.cast<float>(), loaded.parameters);
  // Without an optimizer.
  save_checkpoint<float>(path, a.policy, nullptr, "x", a.words);
  const auto bare = load_checkpoint<float>(path);
  EXPECT_FALSE(bare.optimizer_options.has_value());
  EXPECT_THROW((void)bare.optimizer(), InvalidArgument);
}

// save_checkpoint writes format_checkpoint's bytes and load_checkpoint parses the file's bytes:
// in memory, the same checkpoint, and errors name the file given.
TEST(Checkpoint, InMemoryBytesAreTheFile) {
  lrft::testing_support::TempDir dir;
  const auto path = dir / "policy.ckpt";
  CheckpointFixture a;
  a.train(2);
  save_checkpoint(path, a.policy, &a.adam, "fp", a.words, {{"stage", 1}});
  const std::string bytes = format_checkpoint(a.policy, &a.adam, "fp", a.words, {{"stage", 1}});
  EXPECT_EQ(bytes, lrft::testing_support::read_file(path));
  const auto parsed = parse_checkpoint<float>(bytes, "in-memory.ckpt", "fp");
  const auto loaded = load_checkpoint<float>(path, "fp");
  EXPECT_EQ(parsed.parameters, loaded.parameters);
  EXPECT_EQ(parsed.first_moment, loaded.first_moment);
  EXPECT_EQ(parsed.second_moment, loaded.second_moment);
  EXPECT_EQ(parsed.metadata, loaded.metadata);
  EXPECT_EQ(parsed.optimizer_step, loaded.optimizer_step);
  try {
    (void)parse_checkpoint<float>(std::string_view(bytes).substr(0, bytes.size() - 1),
                                  "in-memory.ckpt");
    ADD_FAILURE() << "a truncated checkpoint parsed";
  } catch (const FileError& e) {
    EXPECT_EQ(e.file(), "in-memory.ckpt");
    EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
  }
}

std::string error_of(const std::filesystem::path& path, std::string_view expected_fp = {}) {
  try {
    (void)load_checkpoint<float>(path, expected_fp);
  } catch (const FileError& e) {
    EXPECT_EQ(e.file(), path.string());
    return e.what();
  }
  ADD_FAILURE() << "no FileError for " << path;
  return {};
}

TEST(Checkpoint, RefusesMissingTruncatedCorruptedAndMismatchedFiles) {
  lrft::testing_support::TempDir dir;
  CheckpointFixture a;
  const auto path = dir / "policy.ckpt";
  save_checkpoint(path, a.policy, &a.adam, fingerprint("tokenizer A"), a.words);
  const std::string good = lrft::testing_support::read_file(path);

  EXPECT_THAT(error_of(dir / "missing.ckpt"), HasSubstr("cannot open"));

  const auto truncated = dir / "truncated.ckpt";
  lrft::testing_support::write_file(truncated, good.substr(0, good.size() - 10));
  EXPECT_THAT(error_of(truncated), HasSubstr("checksum"));
  lrft::testing_support::write_file(truncated, good.substr(0, 30));
  EXPECT_THAT(error_of(truncated), HasSubstr("truncated"));

  const auto corrupted = dir / "corrupted.ckpt";
  std::string bad = good;
  bad[bad.size() / 2] = static_cast<char>(bad[bad.size() / 2] ^ 0x10);
  lrft::testing_support::write_file(corrupted, bad);
  EXPECT_THAT(error_of(corrupted), HasSubstr("checksum mismatch"));

  EXPECT_THAT(error_of(path, fingerprint("tokenizer B")),
              HasSubstr("field 'tokenizer_fingerprint'"));
  EXPECT_NO_THROW((void)load_checkpoint<float>(path, fingerprint("tokenizer A")));

  const auto other = dir / "other.ckpt";
  lrft::testing_support::write_file(other, "something else entirely\n");
  EXPECT_THAT(error_of(other), HasSubstr("not an lrft policy checkpoint"));
  std::string future = good;
  future.replace(future.find(" 1\n"), 3, " 9\n");
  lrft::testing_support::write_file(other, future);
  EXPECT_THAT(error_of(other), HasSubstr("unsupported checkpoint version"));

  // A vocabulary that does not fit the config is refused at save time.
  EXPECT_THROW(save_checkpoint<float>(path, a.policy, nullptr, "x", WordVocabulary()),
               InvalidArgument);
  // The good file is still intact after the refused save.
  EXPECT_EQ(lrft::testing_support::read_file(path), good);
}

// A header whose config asks for more than the payload holds is refused before any of it is built
// (the policy checkpoint fuzzer found `"layers": 21111111111`: the layout was built first, 2 x
// 10^10 tensors, before the parameter count was compared). The body is rewritten with its
// checksum, so that the config is what is read.
TEST(Checkpoint, RefusesAConfigLargerThanItsPayloadBeforeBuildingIt) {
  CheckpointFixture a;
  const std::string good = format_checkpoint(a.policy, &a.adam, "fp", a.words);
  const std::string body = good.substr(good.find('\n', good.find('\n') + 1) + 1);
  auto with_field = [&](const std::string& key, const std::string& value) {
    const std::string field = "\"" + key + "\":";  // the header is compact JSON
    std::string edited = body;
    const std::size_t at = edited.find(field);
    EXPECT_NE(at, std::string::npos) << key;
    const std::size_t start = at + field.size();
    edited.replace(start, edited.find_first_of(",}", start) - start, value);
    return "lrft-policy-checkpoint 1\nfnv1a64 " + fingerprint(edited) + "\n" + edited;
  };
  auto error = [](const std::string& text) {
    try {
      (void)parse_checkpoint<float>(text, "edited.ckpt");
    } catch (const FileError& e) {
      return std::string(e.what());
    }
    ADD_FAILURE() << "an edited checkpoint loaded";
    return std::string();
  };
  EXPECT_NO_THROW((void)parse_checkpoint<float>(with_field("layers", "2"), "edited.ckpt"));
  EXPECT_THAT(error(with_field("layers", "21111111111")),
              HasSubstr("field 'config': PolicyConfig: layers must be in [1, 16777216], got "
                        "21111111111"));
  EXPECT_THAT(error(with_field("d_model", "4611686018427387904")),
              HasSubstr("d_model must be in [1, 16777216]"));
  // Within the bounds but beyond the payload: the layout stops at the payload's count.
  EXPECT_THAT(error(with_field("layers", "16777216")),
              HasSubstr("field 'parameter_count': " + std::to_string(a.policy.parameter_count()) +
                        " is fewer than the config needs"));
  EXPECT_THAT(error(with_field("parameter_count", "1000000000000")),
              HasSubstr("truncated or padded payload"));

  // A config within the bounds whose layout passes Index (w_state: 2^24 x 2^23 rows of 2^24
  // columns) is refused, not overflowed (UBSan would report it in the asan preset).
  PolicyConfig huge = tiny_policy_config();
  huge.d_model = PolicyConfig::kMaxSize;
  huge.state_tokens = PolicyConfig::kMaxSize / 2;
  huge.state_dim = PolicyConfig::kMaxSize;
  huge.max_words = 0;
  huge.context = PolicyConfig::kMaxSize;
  huge.validate();
  EXPECT_THROW(ParameterLayout{huge}, InvalidArgument);
}

// --- bad input ---------------------------------------------------------------------------------

TEST(PolicyBadInput, NamesTheSequenceAndTheProblem) {
  TransformerPolicy<double> policy(tiny_policy_config(), 25);
  Tape<double> tape;
  Fixture<double> fx;
  auto expect_error = [&](std::vector<Sequence<double>> batch, const std::string& text) {
    try {
      policy.forward(batch, tape);
      ADD_FAILURE() << "no error for " << text;
    } catch (const InvalidArgument& e) {
      EXPECT_THAT(e.what(), HasSubstr(text));
    }
  };
  expect_error({}, "empty batch");
  std::vector<double> short_state = {1.0};
  auto batch = fx.batch();
  batch[1].prompt.state = short_state;
  expect_error(batch, "sequence 1: state has 1 values");
  std::vector<double> nan_state = {1.0, std::nan(""), 0.0};
  batch = fx.batch();
  batch[2].prompt.state = nan_state;
  expect_error(batch, "sequence 2: state value 1 is not finite");
  std::vector<std::int32_t> many = {1, 2, 3, 4};
  batch = fx.batch();
  batch[0].prompt.words = many;
  expect_error(batch, "4 words");
  std::vector<std::int32_t> bad_word = {5};
  batch[0].prompt.words = bad_word;
  expect_error(batch, "word 0 has id 5");
  batch = fx.batch();
  batch[0].completion = {};
  expect_error(batch, "completion has 0 tokens");
  TokenIds too_long(9, 1);
  batch[0].completion = too_long;
  expect_error(batch, "completion has 9 tokens");
  TokenIds bad_token = {1, 8};
  batch[0].completion = bad_token;
  expect_error(batch, "token 1 is 8");
  batch = fx.batch();
  std::vector<double> two_weights = {1.0, 1.0};
  batch[0].weights = two_weights;
  expect_error(batch, "2 weights for 6 tokens");
  std::vector<double> zero = {0.0, 0.0};
  batch = fx.batch();
  batch.resize(2);
  TokenIds two_tokens = {1, 2};
  batch[0].completion = two_tokens;
  batch[0].weights = zero;
  batch[1].weights = zero;
  EXPECT_THROW((void)policy.cross_entropy(batch, nullptr, tape), InvalidArgument);
  EXPECT_THROW((void)policy.log_probs(fx.batch(), 0.0, tape), InvalidArgument);
  (void)policy.log_probs(fx.batch(), 1.0, tape);
  Eigen::VectorXd gradient;
  EXPECT_THROW(policy.backward_log_probs(tape, Eigen::MatrixXd::Zero(2, 2), gradient),
               InvalidArgument);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(3, 6);
  J(0, 0) = std::nan("");
  EXPECT_THROW(policy.backward_log_probs(tape, J, gradient), InvalidArgument);

  PolicyConfig config = tiny_policy_config();
  config.heads = 3;
  EXPECT_THROW(TransformerPolicy<double>(config, 0), InvalidArgument);
  config = tiny_policy_config();
  config.context = config.prefix_length();
  EXPECT_THROW(TransformerPolicy<double>(config, 0), InvalidArgument);
}

}  // namespace
