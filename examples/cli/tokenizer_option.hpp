#pragma once
// The --tokenizer option of `lrft encode`, `decode` and `score`: the FAST tokenizer directory a
// command loads. A caller that has the tokenizer loaded already (a program that runs many
// commands, a fuzz target) passes it instead, and the command then takes no --tokenizer.

#include "cli/args.hpp"

#include <lrft/tokenizer/fast.hpp>

#include <functional>
#include <optional>
#include <set>
#include <string>

namespace lrft::cli {

/// Where a command's tokenizer comes from: `preloaded` when non-null, else --tokenizer.
class TokenizerOption {
 public:
  explicit TokenizerOption(const tokenizer::FastTokenizer* preloaded) : preloaded_(preloaded) {}

  /// The options that take a value: `valued`, with "tokenizer" unless the tokenizer is preloaded.
  [[nodiscard]] std::set<std::string, std::less<>> options(
      std::set<std::string, std::less<>> valued) const {
    if (preloaded_ == nullptr) valued.insert("tokenizer");
    return valued;
  }

  /// The tokenizer: the preloaded one, or the directory --tokenizer names, loaded on the first
  /// call (throws UsageError without --tokenizer, FileError for a bad directory).
  [[nodiscard]] const tokenizer::FastTokenizer& get(const Args& args) {
    if (preloaded_ != nullptr) return *preloaded_;
    if (!loaded_) loaded_.emplace(tokenizer::FastTokenizer::load(args.required("tokenizer")));
    return *loaded_;
  }

 private:
  const tokenizer::FastTokenizer* preloaded_;
  std::optional<tokenizer::FastTokenizer> loaded_;
};

}  // namespace lrft::cli
