// Differential test of the GRPO math against an independent NumPy transcription of TRL's
// GRPOTrainer (advantages in _generate_and_score_completions, loss in _compute_loss) and
// verl's kl_penalty / low_var_kl and compute_policy_loss (dual clip, log-ratio clamp), for every
// combination of options.
#include "lrft/rl/advantages.hpp"
#include "lrft/rl/grpo_loss.hpp"
#include "lrft/rl/grpo_options.hpp"

#include "support/process.hpp"

#include <lrft/core/rng.hpp>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <vector>

namespace lrft::rl {
namespace {

using core::Index;
using Matrix = TokenMatrix<double>;

constexpr const char* kScript = R"PY(
import json, sys
import numpy as np

out = []
for c in json.load(sys.stdin):
    o = c["options"]
    r = np.array(c["rewards"], dtype=np.float64)
    G = c["group_size"]
    grouped = r.reshape(-1, G)
    ddof = 1 if o["std"] == "sample" else 0
    mean = np.repeat(grouped.mean(axis=1), G)
    if o["scale"] == "batch":
        std = np.full_like(r, r.std(ddof=ddof))
    else:
        std = np.repeat(grouped.std(axis=1, ddof=ddof), G)
    adv = r - mean
    if o["scale"] != "none":
        adv = adv / (std + o["adv_eps"])
    lp = np.array(c["logp"]); old = np.array(c["old_logp"]); ref = np.array(c["ref_logp"])
    m = np.array(c["mask"])
    log_ratio = lp - old
    if o["importance"] == "token":
        lw = log_ratio
    elif o["importance"] == "sequence_sum":
        lw = (log_ratio * m).sum(-1, keepdims=True)
    else:  # TRL's "sequence" (GSPO): mean log-ratio
        lw = (log_ratio * m).sum(-1, keepdims=True) / np.maximum(m.sum(-1, keepdims=True), 1.0)
    if o["log_ratio_clamp"] is not None:  # verl clamps the log-ratio before exp
        lw = np.clip(lw, -o["log_ratio_clamp"], o["log_ratio_clamp"])
    c1 = np.exp(lw)
    c2 = np.clip(c1, 1 - o["clip_low"], 1 + o["clip_high"])
    a = adv[:, None]
    per_token = -np.minimum(c1 * a, c2 * a)
    if o["clip_ratio_c"] is not None:  # verl's compute_policy_loss: dual clip where A < 0
        capped = np.minimum(-a * o["clip_ratio_c"], per_token)
        per_token = np.where(a < 0, capped, per_token)
    per_token = np.broadcast_to(per_token, lp.shape)
    kind = o["kl"]
    if kind == "k1":
        kl = lp - ref
    elif kind == "k2":
        kl = 0.5 * (lp - ref) ** 2
    elif kind == "k3":
        kl = np.exp(ref - lp) - (ref - lp) - 1
    elif kind == "low_var_kl":
        d = np.clip(ref - lp, -20, 20)
        kl = np.clip(np.exp(d) - d - 1, -10, 10)
    else:
        kl = np.abs(lp - ref)
    per_token = per_token + o["kl_coef"] * kl
    t = o["loss_type"]
    if t == "grpo":
        loss = ((per_token * m).sum(-1) / np.maximum(m.sum(-1), 1.0)).mean()
    elif t == "bnpo":
        loss = (per_token * m).sum() / max(m.sum(), 1.0)
    elif t == "dr_grpo":
        loss = (per_token * m).sum() / (per_token.shape[0] * o["max_len"])
    else:
        loss = (per_token * m).sum() / max(m.sum(), 1.0)
    out.append({"advantages": adv.tolist(), "loss": float(loss),
                "kl": float((kl * m).sum() / max(m.sum(), 1.0))})
print(json.dumps(out))
)PY";

TEST(GrpoReference, EveryOptionCombinationMatchesNumpyTranscriptionOfTrl) {
  core::Rng rng(77);
  const Index n = 8, t = 6, g = 4;
  nlohmann::json cases = nlohmann::json::array();
  struct Case {
    GrpoOptions options;
    Matrix lp, old, ref, mask;
    std::vector<double> rewards;
  };
  std::vector<Case> mine;
  for (const auto std_kind : {StdKind::sample, StdKind::population}) {
    for (const auto scale : {AdvantageScale::group, AdvantageScale::batch, AdvantageScale::none}) {
      for (const auto kl : {KlEstimator::k1, KlEstimator::k2, KlEstimator::k3,
                            KlEstimator::low_var_kl, KlEstimator::abs}) {
        for (const auto loss :
             {LossType::grpo, LossType::bnpo, LossType::dr_grpo, LossType::dapo}) {
          for (const auto imp : {ImportanceLevel::token, ImportanceLevel::sequence_sum,
                                 ImportanceLevel::sequence_mean}) {
            for (const bool verl_bounds : {false, true}) {
              Case c{GrpoOptions{}, Matrix(n, t),       Matrix(n, t),
                     Matrix(n, t),  Matrix::Zero(n, t), std::vector<double>(n)};
              c.options.std = std_kind;
              c.options.scale = scale;
              c.options.kl = kl;
              c.options.loss_type = loss;
              c.options.importance = imp;
              c.options.kl_coef = 0.05;
              c.options.clip_high = 0.28;
              c.options.adv_eps = 1e-6;
              c.options.max_len = 9;
              if (verl_bounds) {  // tight enough to matter for some tokens
                c.options.clip_ratio_c = 1.25;
                c.options.log_ratio_clamp = imp == ImportanceLevel::token ? 0.4 : 0.12;
              }
              for (Index i = 0; i < n; ++i) {
                const Index len = 1 + static_cast<Index>(rng.below(t));
                for (Index k = 0; k < t; ++k) {
                  c.old(i, k) = -rng.uniform(0.05, 3.0);
                  c.lp(i, k) =
                      c.old(i, k) + rng.normal(0.0, imp == ImportanceLevel::token ? 0.3 : 0.08);
                  c.ref(i, k) =
                      c.old(i, k) + rng.normal(0.0, kl == KlEstimator::low_var_kl ? 8.0 : 0.5);
                  c.mask(i, k) = k < len ? 1.0 : 0.0;
                }
                c.rewards[static_cast<std::size_t>(i)] = rng.uniform(0.0, 1.1);
              }
              auto rows = [](const Matrix& m) {
                nlohmann::json j = nlohmann::json::array();
                for (Index i = 0; i < m.rows(); ++i)
                  j.push_back(std::vector<double>(m.row(i).begin(), m.row(i).end()));
                return j;
              };
              nlohmann::json options = to_json(c.options);
              cases.push_back({{"options", options},
                               {"rewards", c.rewards},
                               {"group_size", g},
                               {"logp", rows(c.lp)},
                               {"old_logp", rows(c.old)},
                               {"ref_logp", rows(c.ref)},
                               {"mask", rows(c.mask)}});
              mine.push_back(std::move(c));
            }
          }
        }
      }
    }
  }
  const auto text = testing_support::run_python(kScript, cases.dump());
  ASSERT_FALSE(text.empty()) << "the NumPy reference printed nothing";
  const auto expected = nlohmann::json::parse(text);
  ASSERT_EQ(expected.size(), mine.size());
  for (std::size_t k = 0; k < mine.size(); ++k) {
    const auto& c = mine[k];
    std::vector<double> adv(static_cast<std::size_t>(n));
    ASSERT_TRUE(group_advantages<double>(c.rewards, g, adv, c.options));
    for (std::size_t i = 0; i < adv.size(); ++i) {
      EXPECT_NEAR(adv[i], expected[k]["advantages"][i].get<double>(), 1e-9)
          << cases[k]["options"].dump();
    }
    const auto r = grpo_loss(GrpoBatch<double>{c.lp, c.old, c.ref, c.mask, adv}, c.options);
    ASSERT_TRUE(r);
    const double want = expected[k]["loss"].get<double>();
    EXPECT_NEAR(r->loss, want, 1e-10 + 1e-10 * std::abs(want)) << cases[k]["options"].dump();
    EXPECT_NEAR(r->kl, expected[k]["kl"].get<double>(), 1e-10) << cases[k]["options"].dump();
  }
}

}  // namespace
}  // namespace lrft::rl
