#pragma once
/// \file
/// Exceptions lrft throws: invalid arguments to its API, and files it cannot read.
///
/// lrft reports errors in three tiers (docs/index.md, "Errors"):
///  - compile time: concepts and static_assert;
///  - a model's malformed output (token ids, actions): a lrft::core::Result, never an exception;
///  - unreadable or malformed files and configs, and arguments that break a documented
///    precondition (wrong shapes, NaN where a finite value is required): the exceptions below.

#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace lrft::core {

/// An argument that breaks a documented precondition of an lrft function.
class InvalidArgument : public std::invalid_argument {
 public:
  /// Builds the exception from a message that names the argument and the offending value.
  explicit InvalidArgument(const std::string& message) : std::invalid_argument(message) {}
};

/// A file (or an in-memory document standing for one) that cannot be read or is malformed.
///
/// what() reads "<file>: <field>: <message>", or "<file>: <message>" without a field; the
/// field is a JSON-pointer-like path such as "model.merges[3]".
class FileError : public std::runtime_error {
 public:
  /// Builds the exception; `field` may be empty when the whole file is at fault.
  FileError(std::string file, std::string field, const std::string& message)
      : std::runtime_error(compose(file, field, message)),
        file_(std::move(file)),
        field_(std::move(field)) {}

  /// The file at fault, as the caller named it.
  [[nodiscard]] const std::string& file() const noexcept { return file_; }
  /// The field at fault, empty when the whole file is.
  [[nodiscard]] const std::string& field() const noexcept { return field_; }

 private:
  static std::string compose(std::string_view file, std::string_view field,
                             std::string_view message) {
    std::string text(file);
    text += ": ";
    if (!field.empty()) {
      text += "field '";
      text += field;
      text += "': ";
    }
    text += message;
    return text;
  }

  std::string file_;
  std::string field_;
};

}  // namespace lrft::core
