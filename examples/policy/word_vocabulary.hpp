#pragma once
/// \file
/// WordVocabulary: the small word vocabulary the policy embeds instructions with, built from
/// the instructions of a task set. Words are maximal runs of ASCII letters and digits,
/// lower-cased; id 0 is <pad> (empty word slots), id 1 is <unk> (a word not in the vocabulary);
/// the others are the distinct words in sorted order, so that the same instructions give the
/// same ids on every machine.

#include <lrft/core/errors.hpp>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <map>
#include <set>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::examples::policy {

/// A word vocabulary built from instructions (see the file comment).
class WordVocabulary {
 public:
  static constexpr std::int32_t kPad = 0;      ///< The id of an empty word slot.
  static constexpr std::int32_t kUnknown = 1;  ///< The id of a word not in the vocabulary.

  /// The vocabulary of <pad> and <unk> only.
  WordVocabulary() : words_{"<pad>", "<unk>"} {}

  /// The vocabulary of every word in `instructions`.
  static WordVocabulary build(std::span<const std::string> instructions) {
    std::set<std::string> distinct;
    for (const std::string& text : instructions) {
      for (std::string& w : split(text)) distinct.insert(std::move(w));
    }
    WordVocabulary vocabulary;
    for (const std::string& w : distinct) vocabulary.words_.push_back(w);
    vocabulary.index();
    return vocabulary;
  }

  /// A vocabulary from its word list (as saved): "<pad>", "<unk>", then distinct words.
  /// Throws InvalidArgument when the list does not have that form.
  static WordVocabulary from_words(std::vector<std::string> words) {
    if (words.size() < 2 || words[0] != "<pad>" || words[1] != "<unk>") {
      throw core::InvalidArgument("WordVocabulary: the list must start with <pad>, <unk>");
    }
    WordVocabulary vocabulary;
    vocabulary.words_ = std::move(words);
    vocabulary.index();
    if (vocabulary.ids_.size() + 2 != vocabulary.words_.size()) {
      throw core::InvalidArgument("WordVocabulary: the word list has duplicates");
    }
    return vocabulary;
  }

  /// The words of `text`: runs of ASCII letters and digits, lower-cased.
  static std::vector<std::string> split(std::string_view text) {
    std::vector<std::string> out;
    std::string current;
    for (char ch : text) {
      const auto u = static_cast<unsigned char>(ch);
      if (std::isalnum(u) != 0 && u < 128) {
        current.push_back(static_cast<char>(std::tolower(u)));
      } else if (!current.empty()) {
        out.push_back(std::move(current));
        current.clear();
      }
    }
    if (!current.empty()) out.push_back(std::move(current));
    return out;
  }

  /// The ids of `text`'s words (kUnknown for unknown words).
  [[nodiscard]] std::vector<std::int32_t> encode(std::string_view text) const {
    std::vector<std::int32_t> ids;
    for (const std::string& w : split(text)) {
      const auto it = ids_.find(w);
      ids.push_back(it == ids_.end() ? kUnknown : it->second);
    }
    return ids;
  }

  /// Number of ids (the policy's word_vocab).
  [[nodiscard]] std::int32_t size() const noexcept {
    return static_cast<std::int32_t>(words_.size());
  }
  /// All words by id.
  [[nodiscard]] const std::vector<std::string>& words() const noexcept { return words_; }

  friend bool operator==(const WordVocabulary& a, const WordVocabulary& b) {
    return a.words_ == b.words_;
  }

 private:
  void index() {
    ids_.clear();
    for (std::size_t i = 2; i < words_.size(); ++i)
      ids_.emplace(words_[i], static_cast<std::int32_t>(i));
  }

  std::vector<std::string> words_;
  std::map<std::string, std::int32_t, std::less<>> ids_;
};

}  // namespace lrft::examples::policy
