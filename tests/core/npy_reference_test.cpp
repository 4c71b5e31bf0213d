// .npy files written by numpy read back in lrft, and lrft's files read back in numpy.
#include "lrft/core/npy.hpp"

#include "support/process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace lrft::core {
namespace {

TEST(NpyReference, ReadsWhatNumpyWritesAndViceVersa) {
  testing_support::TempDir dir;
  const std::string out = testing_support::run_python(
      R"(
import json, sys
import numpy as np
d = sys.stdin.read().strip()
x = np.arange(24, dtype=np.float64).reshape(2, 3, 4) / 7.0
for name, dtype in [("f8", np.float64), ("f4", np.float32), ("i8", np.int64), ("i4", np.int32), ("b1", np.bool_)]:
    np.save(f"{d}/{name}.npy", (x > 1.5) if dtype == np.bool_ else x.astype(dtype))
y = np.load(f"{d}/lrft.npy")
print(json.dumps({"shape": list(y.shape), "values": y.ravel().tolist(), "dtype": y.dtype.str}))
)",
      [&] {
        const std::vector<std::size_t> shape = {3, 2};
        write_npy(dir / "lrft.npy", shape, std::vector<double>{1.5, -2, 3, 4, 5, 6.25});
        return dir.path().string();
      }());
  const auto numpy_view = nlohmann::json::parse(out);
  EXPECT_EQ(numpy_view["shape"], nlohmann::json::array({3, 2}));
  EXPECT_EQ(numpy_view["values"][5].get<double>(), 6.25);
  EXPECT_EQ(numpy_view["dtype"], "<f8");
  for (const char* name : {"f8", "f4", "i8", "i4", "b1"}) {
    const auto a = read_npy(dir / (std::string(name) + ".npy"));
    ASSERT_EQ(a.shape, (std::vector<std::size_t>{2, 3, 4})) << name;
    for (std::size_t i = 0; i < 24; ++i) {
      const double x = static_cast<double>(i) / 7.0;
      double expected = x;
      if (std::string(name) == "f4") expected = static_cast<float>(x);
      if (std::string(name)[0] == 'i') expected = 0.0 + static_cast<double>(static_cast<long>(x));
      if (std::string(name) == "b1") expected = x > 1.5 ? 1.0 : 0.0;
      EXPECT_EQ(a.data[i], expected) << name << " " << i;
    }
  }
}

// numpy reads the int32 and bool files lrft writes (the ids and the validity of `lrft encode
// --out ids.npy` and `lrft decode --valid`).
TEST(NpyReference, NumpyReadsInt32AndBool) {
  testing_support::TempDir dir;
  const std::vector<std::size_t> shape = {2, 3};
  write_npy_int32(dir / "ids.npy", shape, std::vector<std::int32_t>{7, -1, 2147483647, -5, 0, 1});
  write_npy_bool(dir / "valid.npy", std::vector<std::size_t>{4},
                 std::vector<std::uint8_t>{1, 0, 2, 0});
  const std::string out = testing_support::run_python(
      R"(
import json, sys
import numpy as np
d = sys.stdin.read().strip()
i = np.load(f"{d}/ids.npy")
b = np.load(f"{d}/valid.npy")
print(json.dumps({"ids": [i.dtype.str, list(i.shape), i.ravel().tolist()],
                  "valid": [b.dtype.str, list(b.shape), b.tolist()]}))
)",
      dir.path().string());
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["ids"], nlohmann::json::parse(R"(["<i4", [2, 3], [7, -1, 2147483647, -5, 0, 1]])"));
  EXPECT_EQ(j["valid"], nlohmann::json::parse(R"(["|b1", [4], [true, false, true, false]])"));
}

}  // namespace
}  // namespace lrft::core
