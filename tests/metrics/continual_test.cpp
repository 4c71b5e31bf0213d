#include "lrft/metrics/continual.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <optional>

namespace lrft::metrics {
namespace {

constexpr std::nullopt_t null = std::nullopt;

TEST(ContinualMetrics, ThreeStagesThreeTasksByHand) {
  // Stage 0 learns task 0, stage 1 task 1, stage 2 task 2.
  const SuccessMatrix s = {{0.8, null, null},  //
                           {0.6, 0.9, null},   //
                           {0.4, 0.7, 1.0}};
  const auto m = continual_metrics(s);
  ASSERT_EQ(m.tasks.size(), 3U);
  // Task 0: l = 0, FWT 0.8; drops 0.8-0.6 = 0.2 and 0.8-0.4 = 0.4 -> NBT 0.3; AUC (0.8+0.6+0.4)/3 =
  // 0.6.
  EXPECT_EQ(m.tasks[0].learned_stage, 0U);
  EXPECT_DOUBLE_EQ(m.tasks[0].fwt, 0.8);
  EXPECT_NEAR(m.tasks[0].nbt, 0.3, 1e-12);
  EXPECT_NEAR(m.tasks[0].auc, 0.6, 1e-12);
  // Task 1: l = 1, FWT 0.9; one drop 0.2 -> NBT 0.2; AUC (0.9+0.7)/2 = 0.8.
  EXPECT_EQ(m.tasks[1].learned_stage, 1U);
  EXPECT_NEAR(m.tasks[1].nbt, 0.2, 1e-12);
  EXPECT_NEAR(m.tasks[1].auc, 0.8, 1e-12);
  // Task 2: l = 2, the last stage: NBT 0, AUC = FWT = 1.
  EXPECT_EQ(m.tasks[2].nbt, 0.0);
  EXPECT_DOUBLE_EQ(m.tasks[2].auc, 1.0);
  // Averages: FWT (0.8+0.9+1)/3 = 0.9; NBT (0.3+0.2+0)/3 = 1/6; AUC (0.6+0.8+1)/3 = 0.8.
  EXPECT_NEAR(m.fwt, 0.9, 1e-12);
  EXPECT_NEAR(m.nbt, 1.0 / 6.0, 1e-12);
  EXPECT_NEAR(m.auc, 0.8, 1e-12);
}

TEST(ContinualMetrics, TasksLearnedTogetherAndForwardGain) {
  // Tasks 0 and 1 both learned at stage 0; task 1 improves later (negative NBT).
  const SuccessMatrix s = {{0.5, 0.2}, {0.5, 0.6}};
  const auto m = continual_metrics(s);
  // Task 0: NBT 0, AUC 0.5. Task 1: NBT 0.2 - 0.6 = -0.4, AUC (0.2+0.6)/2 = 0.4.
  EXPECT_DOUBLE_EQ(m.tasks[0].nbt, 0.0);
  EXPECT_NEAR(m.tasks[1].nbt, -0.4, 1e-12);
  EXPECT_NEAR(m.tasks[1].auc, 0.4, 1e-12);
  EXPECT_NEAR(m.fwt, 0.35, 1e-12);
  EXPECT_NEAR(m.nbt, -0.2, 1e-12);
  EXPECT_NEAR(m.auc, 0.45, 1e-12);
}

TEST(ContinualMetrics, BadInput) {
  EXPECT_THROW((void)continual_metrics({}), core::InvalidArgument);
  EXPECT_THROW((void)continual_metrics({{}}), core::InvalidArgument);
  EXPECT_THROW((void)continual_metrics({{0.1, 0.2}, {0.3}}), core::InvalidArgument);  // ragged
  EXPECT_THROW((void)continual_metrics({{0.1, null}, {0.3, null}}),
               core::InvalidArgument);  // never learned
  EXPECT_THROW((void)continual_metrics({{0.1}, {null}}),
               core::InvalidArgument);  // forgotten to null
  EXPECT_THROW((void)continual_metrics({{std::numeric_limits<double>::quiet_NaN()}}),
               core::InvalidArgument);
  try {
    (void)continual_metrics({{0.1, null}, {0.3, null}});
  } catch (const core::InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("task 1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lrft::metrics
