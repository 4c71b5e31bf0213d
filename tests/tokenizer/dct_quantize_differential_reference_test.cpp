// Randomized differential test of FAST's DCT and quantization against scipy and numpy, the
// steps of UniversalActionProcessor (physical-intelligence/fast):
//
//     encode: q = np.around(dct(chunk[None], axis=1, norm="ortho") * scale)
//             codes = np.maximum(q.flatten() - min_token, 0).astype(int), each through chr()
//     decode: idct((np.array(list(map(ord, text))) + min_token).reshape(-1, D) / scale,
//                  axis=0, norm="ortho")
//
// on random shapes (H from 1 to 400, D from 1 to 40, odd sizes, both sides of the DCT's split
// horizon and of the DCT kernels' limit), random values over many magnitudes, values sitting
// at or a few ulps from the rounding ties (x.5 after scaling, positive and negative, up to
// 2^52), and chunks whose DCT coefficients are built to sit on those ties.
//
// What must agree, and how (docs/tokenizer.md, "Compatibility guarantees"):
// - quantization of the same coefficients (scale_and_round in double and in float, against
//   np.around on float64 and float32): bit for bit, the sign of zero included; the code points
//   (to_code_points, and the one-pass detail::quantize_to_code_points with the kernels of the
//   machine's best instruction set) equal Python's, and lrft fails exactly where Python's chr() or
//   the tokenizer would raise, or where a -inf coefficient becomes the code point 0 in Python (lrft
//   rejects any non-finite coefficient: non_finite);
// - the transforms (dct_ortho and idct_ortho in double, as encode and decode use them, and in
//   float against scipy's float32 transform): lrft computes them as products with a basis,
//   scipy with pocketfft's FFT, so the two round differently and no bitwise equality is
//   claimed; each coefficient must lie within 1e-12 of its column's norm from scipy's (the
//   documented bound; float: 1e-5). Both are also measured against the transform summed in long
//   double, and the test prints how far each side lies from it;
// - the whole encode (dct_ortho + quantization, and FastTokenizer::encode_into's code points):
//   the same integers as Python's wherever scipy's scaled coefficient lies farther from a tie
//   than the DCT's bound; inside that band the two may round one step apart, and the test
//   counts those coefficients and which side rounds as the long-double transform does;
// - FastTokenizer::decode_into (reference mode) of the encoded ids: Python's decode of the
//   same code points within the DCT's bound, and bit for bit idct_ortho of dequantize.
//
// The count of chunks per test is LRFT_DIFFERENTIAL_INPUTS (default 100, what CI runs); the long
// run recorded in docs/reliability.md sets it higher and a seed with LRFT_DIFFERENTIAL_SEED. One
// Python process per test by default; a long run sends the chunks in batches of about a million
// coefficients, so its memory stays bounded.

#include "support/differential.hpp"
#include "support/process.hpp"

#include <lrft/tokenizer/bpe_trainer.hpp>
#include <lrft/tokenizer/byte_level.hpp>
#include <lrft/tokenizer/dct.hpp>
#include <lrft/tokenizer/fast.hpp>
#include <lrft/tokenizer/quantize.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace dct_quantize_differential {
namespace {

using lrft::testing_support::run_python;
using namespace lrft::tokenizer;
using LongMatrix = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;

// The reference pipeline, for every chunk of a batch (binary float64 in and out). For a chunk x
// it prints, each H x D row-major (frequency-major for coefficients): dct(x), idct(x), the same
// two in float32, np.around(x * scale) and its float32 counterpart, the shifted code points of
// that, np.around(dct(x) * scale), its code points, the decode of those code points, and two
// flags (x quantized, dct(x) quantized): 1 a valid string, 2 valid though a coefficient was -inf
// (np.maximum turns it into 0), 0 Python raises (chr() of NaN, +inf or past U+10FFFF, or the
// tokenizer on a surrogate).
constexpr const char* kReferenceScript = R"PY(
import sys
import numpy as np
from scipy.fft import dct, idct

np.seterr(all="ignore")  # the huge chunks overflow on purpose
data = np.frombuffer(sys.stdin.buffer.read(), dtype="<f8")

def code_points(q, min_token):
    shifted = np.maximum(q.flatten() - min_token, 0)
    ok = bool(np.all(np.isfinite(shifted)) and np.all(shifted <= 0x10FFFF)
              and not np.any((shifted >= 0xD800) & (shifted <= 0xDFFF)))
    return shifted, (0 if not ok else 1 if np.all(np.isfinite(q)) else 2)

count = int(data[0])
pos = 1
out = []
for _ in range(count):
    h, d, ns = int(data[pos]), int(data[pos + 1]), int(data[pos + 2])
    pos += 3
    scale = float(data[pos]) if ns == 1 else data[pos:pos + ns].copy()
    scale32 = scale if ns == 1 else scale.astype(np.float32)
    pos += ns
    min_token = int(data[pos])
    pos += 1
    x = data[pos:pos + h * d].reshape(h, d)
    pos += h * d
    x32 = x.astype(np.float32)
    # UniversalActionProcessor.__call__ on a batch of one chunk.
    c = dct(x[None, ...], axis=1, norm="ortho")[0]
    q = np.around(c * scale)
    s, flag = code_points(q, min_token)
    if flag == 1:
        # UniversalActionProcessor.decode of the string __call__ handed to the BPE.
        text = "".join(map(chr, s.astype(int)))
        coeff = (np.array(list(map(ord, text))) + min_token).reshape(-1, d)
        y = idct(coeff / scale, axis=0, norm="ortho")
    else:
        y = np.zeros((h, d))
    qx = np.around(x * scale)
    sx, flagx = code_points(qx, min_token)
    out += [c, idct(x, axis=0, norm="ortho"), dct(x32, axis=0, norm="ortho"),
            idct(x32, axis=0, norm="ortho"), qx, np.around(x32 * scale32), sx, q, s, y,
            np.array([flagx, flag])]
sys.stdout.buffer.write(
    np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in out]).tobytes())
)PY";

// docs/tokenizer.md's bound for the transforms, relative to the column's norm (the transforms
// are orthonormal, so input and output columns have the same norm).
constexpr double kDctTolerance = 1e-12;
// The float transforms' bound (the project states none; float's epsilon is 1.2e-7).
constexpr double kFloatDctTolerance = 1e-5;
// Chunks whose largest value times H passes this are left out of the transform checks: there
// an intermediate of either algorithm may overflow where the other's does not.
constexpr double kOverflowGuard = 1e290;

// The CI count of inputs per test (LRFT_DIFFERENTIAL_INPUTS overrides it).
constexpr std::size_t kDctCiInputs = 100;

enum class Kind { random, smooth, huge, dct_ties, quantization_ties };

const char* kind_name(Kind kind) {
  switch (kind) {
    case Kind::random:
      return "random";
    case Kind::smooth:
      return "smooth";
    case Kind::huge:
      return "huge";
    case Kind::dct_ties:
      return "dct_ties";
    default:
      return "quantization_ties";
  }
}

struct Case {
  Kind kind = Kind::random;
  Eigen::MatrixXd x;
  std::vector<double> scale;
  std::int64_t min_token = 0;
};

// The orthonormal DCT-II basis in long double, C(k, n) = s_k cos(pi k (2n+1) / (2H)), from its
// definition with the angle's multiple of pi/(2H) reduced exactly to [0, pi/4], cached
// for the horizons most chunks have.
LongMatrix make_long_basis(Eigen::Index h) {
  const long double pi = std::acos(-1.0L);
  LongMatrix c(h, h);
  for (Eigen::Index k = 0; k < h; ++k) {
    const long double s = std::sqrt((k == 0 ? 1.0L : 2.0L) / static_cast<long double>(h));
    for (Eigen::Index n = 0; n < h; ++n) {
      // cos(pi m / (2H)) with m in [0, 4H): cos(pi - a) = -cos(a), cos(2 pi - a) = cos(a).
      Eigen::Index m = (k * (2 * n + 1)) % (4 * h);
      long double sign = 1;
      if (m > 2 * h) m = 4 * h - m;
      if (m > h) {
        m = 2 * h - m;
        sign = -1;
      }
      // cos(pi m / (2H)) = sin(pi (H - m) / (2H)): both arguments within pi/4.
      const auto angle = [&](Eigen::Index v) {
        return pi * static_cast<long double>(v) / static_cast<long double>(2 * h);
      };
      c(k, n) = sign * s * (2 * m <= h ? std::cos(angle(m)) : std::sin(angle(h - m)));
    }
  }
  return c;
}

const LongMatrix& long_basis(Eigen::Index h) {
  static std::map<Eigen::Index, LongMatrix> cache;
  static LongMatrix uncached;
  if (h > 160) {
    uncached = make_long_basis(h);
    return uncached;
  }
  auto it = cache.find(h);
  if (it == cache.end()) it = cache.emplace(h, make_long_basis(h)).first;
  return it->second;
}

// a * b (or a^T * b) in long double, summed in order: no blocked product, no threads.
LongMatrix long_product(const LongMatrix& a, const LongMatrix& b, bool transpose_a) {
  const Eigen::Index rows = transpose_a ? a.cols() : a.rows();
  const Eigen::Index inner = transpose_a ? a.rows() : a.cols();
  LongMatrix out = LongMatrix::Zero(rows, b.cols());
  for (Eigen::Index j = 0; j < b.cols(); ++j) {
    for (Eigen::Index i = 0; i < rows; ++i) {
      long double sum = 0;
      for (Eigen::Index n = 0; n < inner; ++n) sum += (transpose_a ? a(n, i) : a(i, n)) * b(n, j);
      out(i, j) = sum;
    }
  }
  return out;
}

// --- The chunks -------------------------------------------------------------------------------

Eigen::Index draw_horizon(std::mt19937_64& rng) {
  const int r = std::uniform_int_distribution<int>(0, 99)(rng);
  if (r < 10) return 1;
  if (r < 50) return std::uniform_int_distribution<Eigen::Index>(2, 16)(rng);
  if (r < 80) return std::uniform_int_distribution<Eigen::Index>(17, 64)(rng);
  if (r < 95) return std::uniform_int_distribution<Eigen::Index>(65, 160)(rng);
  return std::uniform_int_distribution<Eigen::Index>(161, 400)(rng);
}

Eigen::Index draw_dim(std::mt19937_64& rng) {
  const int r = std::uniform_int_distribution<int>(0, 99)(rng);
  if (r < 10) return 1;
  if (r < 55) return std::uniform_int_distribution<Eigen::Index>(2, 8)(rng);
  if (r < 90) return std::uniform_int_distribution<Eigen::Index>(9, 16)(rng);
  return std::uniform_int_distribution<Eigen::Index>(17, 40)(rng);
}

// FAST+'s scalar 10 most often; other scalars (powers of two, whose ties are exact, awkward
// decimals, negative ones); sometimes lrft's one scale per dimension.
std::vector<double> draw_scale(std::mt19937_64& rng, Eigen::Index dim) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  auto scalar = [&]() {
    const int r = std::uniform_int_distribution<int>(0, 99)(rng);
    if (r < 40) return 10.0;
    if (r < 50) return 1.0;
    if (r < 58) return 255.0;
    if (r < 70) return std::ldexp(1.0, std::uniform_int_distribution<int>(-3, 8)(rng));
    if (r < 85) return std::pow(10.0, -1.0 + 4.0 * unit(rng));
    if (r < 92) return 0.1 * std::uniform_int_distribution<int>(1, 999)(rng);
    return -std::pow(10.0, 3.0 * unit(rng));
  };
  if (dim > 1 && unit(rng) < 0.2) {
    std::vector<double> scale(static_cast<std::size_t>(dim));
    for (double& s : scale) s = scalar();
    return scale;
  }
  return {scalar()};
}

// FAST+'s -354, 0, a fitted tokenizer's range, and shifts that put small coefficients on the
// surrogates or past U+10FFFF.
std::int64_t draw_min_token(std::mt19937_64& rng) {
  const int r = std::uniform_int_distribution<int>(0, 99)(rng);
  if (r < 40) return -354;
  if (r < 52) return 0;
  if (r < 80) return std::uniform_int_distribution<std::int64_t>(-3000, 100)(rng);
  if (r < 92) return std::uniform_int_distribution<std::int64_t>(-0xE100, -0xD700)(rng);
  return std::uniform_int_distribution<std::int64_t>(-0x110100, -0x10FF00)(rng);
}

double scale_at(const std::vector<double>& scale, Eigen::Index d) {
  return scale.size() == 1 ? scale[0] : scale[static_cast<std::size_t>(d)];
}

// An integer to sit beside a tie, of a range drawn once per chunk (so that most chunks keep
// their code points valid): small, as FAST's coefficients (range 0); up to the surrogates' and
// U+10FFFF's neighbourhoods (1); up to 2^52, where x.5 is still a double (2).
int draw_tie_range(std::mt19937_64& rng) {
  const int r = std::uniform_int_distribution<int>(0, 99)(rng);
  return r < 60 ? 0 : r < 85 ? 1 : 2;
}

double draw_tie_integer(std::mt19937_64& rng, int range) {
  const int r = std::uniform_int_distribution<int>(0, 99)(rng);
  double m = 0;
  if (range == 0 || r < 20) {
    m = static_cast<double>(std::uniform_int_distribution<int>(0, 60)(rng));
  } else if (range == 1) {
    m = static_cast<double>(std::uniform_int_distribution<int>(0, 1200000)(rng));
  } else if (r < 90) {
    m = std::ldexp(1.0, std::uniform_int_distribution<int>(20, 51)(rng)) +
        static_cast<double>(std::uniform_int_distribution<int>(0, 1000)(rng));
  } else {
    m = std::ldexp(1.0, 52) - static_cast<double>(std::uniform_int_distribution<int>(1, 8)(rng));
  }
  return std::uniform_int_distribution<int>(0, 1)(rng) == 0 ? m : -m - 1.0;
}

Case make_case(std::mt19937_64& rng, Kind kind) {
  Case c;
  c.kind = kind;
  const Eigen::Index h = draw_horizon(rng);
  const Eigen::Index dim = draw_dim(rng);
  c.x.resize(h, dim);
  c.scale = draw_scale(rng, dim);
  c.min_token = draw_min_token(rng);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  switch (kind) {
    case Kind::random:
      for (Eigen::Index d = 0; d < dim; ++d) {
        const double magnitude = std::pow(10.0, -6.0 + 12.0 * unit(rng));
        const int shape = std::uniform_int_distribution<int>(0, 2)(rng);
        double walk = normal(rng);
        for (Eigen::Index t = 0; t < h; ++t) {
          walk += 0.1 * normal(rng);
          c.x(t, d) = magnitude * (shape == 0   ? normal(rng)
                                   : shape == 1 ? 2.0 * unit(rng) - 1.0
                                                : walk);
        }
      }
      break;
    case Kind::smooth:  // actions in [-1, 1], as FAST+ expects them
      c.scale = {unit(rng) < 0.8 ? 10.0 : c.scale[0]};
      for (Eigen::Index d = 0; d < dim; ++d) {
        const double phase = 6.3 * unit(rng);
        const double freq = 0.1 + 2.0 * unit(rng);
        const double amplitude = unit(rng);
        for (Eigen::Index t = 0; t < h; ++t) {
          const double s =
              static_cast<double>(t) / static_cast<double>(std::max<Eigen::Index>(1, h - 1));
          c.x(t, d) = amplitude * std::sin(phase + freq * 3.14159 * s) + 0.01 * normal(rng);
        }
      }
      break;
    case Kind::huge: {  // half within the transforms' range, half only for the quantization
      const bool transformable = unit(rng) < 0.5;
      // All negative: a value that overflows to -inf after scaling is Python's code point 0.
      const bool negative = unit(rng) < 0.2;
      for (Eigen::Index d = 0; d < dim; ++d) {
        for (Eigen::Index t = 0; t < h; ++t) {
          const double exponent =
              transformable ? -300.0 + 580.0 * unit(rng) : 280.0 + 28.3 * unit(rng);
          const double v = std::min(std::pow(10.0, exponent), std::numeric_limits<double>::max());
          c.x(t, d) = (transformable ? v / static_cast<double>(h) : v) *
                      (negative || unit(rng) < 0.5 ? -1.0 : 1.0);
        }
      }
      break;
    }
    case Kind::dct_ties: {
      // Coefficients (m + 0.5) / scale (and some integers / scale), transformed back in long
      // double: the chunk's DCT sits within rounding of the ties.
      // Half the chunks move each tie by a few parts in 2^52 of itself: then the exact
      // transform lies a resolvable distance from the tie, on either side.
      LongMatrix target(h, dim);
      const int range = std::min(draw_tie_range(rng), 1);  // the chunk's norm stays moderate
      const bool nudged = unit(rng) < 0.5;
      for (Eigen::Index d = 0; d < dim; ++d) {
        const auto s = static_cast<long double>(scale_at(c.scale, d));
        for (Eigen::Index k = 0; k < h; ++k) {
          const double p = k < 4 ? 0.6 : 0.2;
          const double m = draw_tie_integer(rng, range);
          const long double nudge = nudged ? std::uniform_int_distribution<int>(-8, 8)(rng) *
                                                 static_cast<long double>(DBL_EPSILON)
                                           : 0.0L;
          const double r = unit(rng);
          target(k, d) = r < p ? (m + 0.5L) / s * (1 + nudge) : r < p + 0.2 ? m / s : 0.0L;
        }
      }
      const LongMatrix x = long_product(long_basis(h), target, true);
      c.x = x.cast<double>();
      break;
    }
    case Kind::quantization_ties:
      // Each value a few ulps from (m + 0.5) / scale_d (or on it), some on integers.
      for (Eigen::Index d = 0, range = draw_tie_range(rng); d < dim; ++d) {
        const double s = scale_at(c.scale, d);
        for (Eigen::Index t = 0; t < h; ++t) {
          const double m = draw_tie_integer(rng, static_cast<int>(range));
          double v = unit(rng) < 0.1 ? m / s : (m + 0.5) / s;
          const int ulps = std::uniform_int_distribution<int>(-3, 3)(rng);
          for (int u = 0; u < std::abs(ulps); ++u)
            v = std::nextafter(v, ulps > 0 ? HUGE_VAL : -HUGE_VAL);
          c.x(t, d) = v;
        }
      }
      break;
  }
  return c;
}

// --- The reference ----------------------------------------------------------------------------

std::string render(const std::vector<Case>& cases) {
  std::vector<double> values{static_cast<double>(cases.size())};
  for (const auto& c : cases) {
    values.push_back(static_cast<double>(c.x.rows()));
    values.push_back(static_cast<double>(c.x.cols()));
    values.push_back(static_cast<double>(c.scale.size()));
    values.insert(values.end(), c.scale.begin(), c.scale.end());
    values.push_back(static_cast<double>(c.min_token));
    for (Eigen::Index t = 0; t < c.x.rows(); ++t) {
      for (Eigen::Index d = 0; d < c.x.cols(); ++d) values.push_back(c.x(t, d));
    }
  }
  std::string bytes(values.size() * sizeof(double), '\0');
  std::memcpy(bytes.data(), values.data(), bytes.size());
  return bytes;
}

// What Python printed for one chunk (each H x D).
struct Reference {
  Eigen::MatrixXd dct, idct, dct32, idct32, qx, qx32, codes_x, q, codes, decoded;
  int flag_x = 0;
  int flag = 0;
};

Eigen::MatrixXd take(const double*& p, Eigen::Index h, Eigen::Index dim) {
  Eigen::MatrixXd m(h, dim);
  for (Eigen::Index k = 0; k < h; ++k) {
    for (Eigen::Index d = 0; d < dim; ++d) m(k, d) = *p++;
  }
  return m;
}

std::uint64_t bits(double v) {
  return std::bit_cast<std::uint64_t>(v);
}

std::string show(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v << " (" << std::hexfloat << v << ")";
  return s.str();
}

// --- The comparison ---------------------------------------------------------------------------

struct Stats {
  std::size_t chunks = 0;
  std::size_t values = 0;
  std::size_t transform_values = 0;  // coefficients of chunks in the transforms' range
  std::size_t dct_bitwise = 0;       // ... where lrft's DCT-II equals scipy's bit for bit
  std::size_t idct_bitwise = 0;
  double dct_vs_scipy = 0;  // the largest |lrft - scipy| / (DBL_EPSILON * column norm)
  double idct_vs_scipy = 0;
  double dct_lrft_exact = 0;  // the same against the long-double transform
  double dct_scipy_exact = 0;
  double idct_lrft_exact = 0;
  double idct_scipy_exact = 0;
  std::size_t float_values = 0;
  double float_dct_vs_scipy = 0;  // in FLT_EPSILON * column norm
  double float_idct_vs_scipy = 0;
  std::size_t quantized_bitwise = 0;  // double and float values of scale_and_round compared
  std::size_t code_chunks_valid = 0;
  std::size_t code_chunks_rejected = 0;
  std::size_t negative_infinity_rejected = 0;
  std::size_t one_pass = 0;  // chunks whose code points the one-pass quantization gave
  std::size_t encoded_values = 0;
  std::size_t near_ties = 0;      // coefficients inside the band around a tie
  std::size_t coarse_values = 0;  // coefficients whose band spans half a step or more
  std::size_t tie_disagreements = 0;
  std::size_t lrft_rounds_as_exact = 0;  // among the disagreements
  std::size_t scipy_rounds_as_exact = 0;
  std::size_t undecided = 0;
  std::size_t chunks_with_tie_disagreement = 0;  // chunks with a coefficient rounded apart
  std::size_t decoded_chunks = 0;
  double decode_vs_scipy = 0;
  int failures = 0;
};

constexpr int kMaxFailures = 10;

class Checker {
 public:
  Checker(const BpeTokenizer& bpe, Stats& stats) : bpe_(bpe), stats_(stats) {}

  void check(const Case& c, const Reference& ref, std::size_t index) {
    index_ = index;
    case_ = &c;
    const Eigen::Index h = c.x.rows();
    const Eigen::Index dim = c.x.cols();
    ++stats_.chunks;
    stats_.values += static_cast<std::size_t>(h * dim);
    check_quantization(c, ref);
    const double largest = c.x.cwiseAbs().maxCoeff();
    if (largest * static_cast<double>(h) <= kOverflowGuard) {
      check_transforms(c, ref);
      check_encode_decode(c, ref);
    } else {
      check_lrft_encode(c);
    }
  }

 private:
  bool fail(const std::string& what) {
    if (++stats_.failures <= kMaxFailures) {
      ADD_FAILURE() << "chunk " << index_ << " (" << kind_name(case_->kind) << ", "
                    << case_->x.rows() << " x " << case_->x.cols() << ", scale " << case_->scale[0]
                    << (case_->scale.size() > 1 ? " ..." : "") << ", min_token " << case_->min_token
                    << "): " << what;
    }
    return false;
  }

  // The chunk's values taken as coefficients: rounding and code points bit for bit.
  void check_quantization(const Case& c, const Reference& ref) {
    const Eigen::Index h = c.x.rows();
    const Eigen::Index dim = c.x.cols();
    Eigen::MatrixXd q(h, dim);
    scale_and_round<double>(c.x, c.scale, q);
    const Eigen::MatrixXf x32 = c.x.cast<float>();
    Eigen::MatrixXf q32(h, dim);
    scale_and_round<float>(x32, c.scale, q32);
    for (Eigen::Index k = 0; k < h; ++k) {
      for (Eigen::Index d = 0; d < dim; ++d) {
        if (bits(q(k, d)) != bits(ref.qx(k, d))) {
          fail("np.around(" + show(c.x(k, d)) + " * scale) = " + show(ref.qx(k, d)) + ", lrft " +
               show(q(k, d)));
        }
        if (bits(static_cast<double>(q32(k, d))) != bits(ref.qx32(k, d))) {
          fail("float32 np.around(" + show(x32(k, d)) + " * scale) = " + show(ref.qx32(k, d)) +
               ", lrft " + show(q32(k, d)));
        }
      }
    }
    stats_.quantized_bitwise += static_cast<std::size_t>(2 * h * dim);
    std::vector<char32_t> codes;
    const auto r = to_code_points(q, c.min_token, codes);
    expect_codes(r, codes, ref.codes_x, ref.flag_x, "to_code_points");
    std::vector<char32_t> fused;
    if (detail::quantize_to_code_points(c.x, c.scale, c.min_token, fused)) {
      ++stats_.one_pass;
      if (ref.flag_x != 1) fail("the one-pass quantization accepts what Python rejects");
      expect_codes(core_ok(), fused, ref.codes_x, 1, "quantize_to_code_points");
    } else if (ref.flag_x == 1 && ref.codes_x.maxCoeff() < 0xD800 &&
               std::abs(c.min_token) < 0xD800) {
      fail("the one-pass quantization declined a chunk below the surrogates");
    }
  }

  static lrft::core::Result<void> core_ok() { return lrft::core::ok(); }

  void expect_codes(const lrft::core::Result<void>& r, const std::vector<char32_t>& codes,
                    const Eigen::MatrixXd& expected, int flag, const char* what) {
    if (flag == 1) {
      ++stats_.code_chunks_valid;
      if (!r) {
        fail(std::string(what) + " failed where Python encodes: " + r.error().message);
        return;
      }
      for (Eigen::Index i = 0; i < expected.size(); ++i) {
        const double want = expected(i / expected.cols(), i % expected.cols());
        if (static_cast<double>(codes[static_cast<std::size_t>(i)]) != want) {
          fail(std::string(what) + ": code point " + std::to_string(i) + " is " +
               std::to_string(static_cast<std::uint32_t>(codes[static_cast<std::size_t>(i)])) +
               ", Python's " + show(want));
          return;
        }
      }
      return;
    }
    ++stats_.code_chunks_rejected;
    if (r) {
      fail(std::string(what) + " accepted a chunk Python cannot encode (flag " +
           std::to_string(flag) + ")");
    } else if (flag == 2) {
      // Python maps a -inf coefficient to the code point 0; lrft rejects it as non-finite.
      ++stats_.negative_infinity_rejected;
      if (r.error().code != lrft::core::Errc::non_finite) {
        fail(std::string(what) + ": a -inf coefficient failed as " + r.error().message);
      }
    }
  }

  // dct_ortho and idct_ortho against scipy (double and float) and the long-double transform.
  void check_transforms(const Case& c, const Reference& ref) {
    const Eigen::Index h = c.x.rows();
    const Eigen::Index dim = c.x.cols();
    Eigen::MatrixXd coeff(h, dim);
    Eigen::MatrixXd back(h, dim);
    dct_ortho<double>(c.x, coeff);
    idct_ortho<double>(c.x, back);
    const LongMatrix& basis = long_basis(h);
    const LongMatrix xl = c.x.cast<long double>();
    exact_ = long_product(basis, xl, false);
    const LongMatrix& exact = exact_;
    const LongMatrix exact_back = long_product(basis, xl, true);
    const Eigen::MatrixXf x32 = c.x.cast<float>();
    Eigen::MatrixXf coeff32(h, dim);
    Eigen::MatrixXf back32(h, dim);
    dct_ortho<float>(x32, coeff32);
    idct_ortho<float>(x32, back32);
    for (Eigen::Index d = 0; d < dim; ++d) {
      const long double norm = std::sqrt(xl.col(d).squaredNorm());
      if (norm == 0) continue;
      const double unit = DBL_EPSILON * static_cast<double>(norm);
      // float's range: no value past it, nor a column near its subnormals.
      const double float_norm = x32.col(d).cast<double>().norm();
      const bool float_range =
          std::isfinite(float_norm) && float_norm > 1e-30 &&
          x32.col(d).cwiseAbs().cast<double>().maxCoeff() * static_cast<double>(h) < 1e30;
      for (Eigen::Index k = 0; k < h; ++k) {
        const double dct_error = std::abs(coeff(k, d) - ref.dct(k, d));
        const double idct_error = std::abs(back(k, d) - ref.idct(k, d));
        stats_.dct_bitwise += bits(coeff(k, d)) == bits(ref.dct(k, d));
        stats_.idct_bitwise += bits(back(k, d)) == bits(ref.idct(k, d));
        stats_.dct_vs_scipy = std::max(stats_.dct_vs_scipy, dct_error / unit);
        stats_.idct_vs_scipy = std::max(stats_.idct_vs_scipy, idct_error / unit);
        auto off = [&](double v, long double e) {
          return static_cast<double>(std::abs(v - e)) / unit;
        };
        stats_.dct_lrft_exact = std::max(stats_.dct_lrft_exact, off(coeff(k, d), exact(k, d)));
        stats_.dct_scipy_exact = std::max(stats_.dct_scipy_exact, off(ref.dct(k, d), exact(k, d)));
        stats_.idct_lrft_exact =
            std::max(stats_.idct_lrft_exact, off(back(k, d), exact_back(k, d)));
        stats_.idct_scipy_exact =
            std::max(stats_.idct_scipy_exact, off(ref.idct(k, d), exact_back(k, d)));
        if (!(dct_error <= kDctTolerance * static_cast<double>(norm))) {
          fail("dct at frequency " + std::to_string(k) + ", dimension " + std::to_string(d) +
               ": scipy " + show(ref.dct(k, d)) + ", lrft " + show(coeff(k, d)) + ", column norm " +
               show(static_cast<double>(norm)));
        }
        if (!(idct_error <= kDctTolerance * static_cast<double>(norm))) {
          fail("idct at step " + std::to_string(k) + ", dimension " + std::to_string(d) +
               ": scipy " + show(ref.idct(k, d)) + ", lrft " + show(back(k, d)));
        }
        if (float_range) {
          const double float_unit = FLT_EPSILON * float_norm;
          const double fe = std::abs(static_cast<double>(coeff32(k, d)) - ref.dct32(k, d));
          const double fie = std::abs(static_cast<double>(back32(k, d)) - ref.idct32(k, d));
          stats_.float_dct_vs_scipy = std::max(stats_.float_dct_vs_scipy, fe / float_unit);
          stats_.float_idct_vs_scipy = std::max(stats_.float_idct_vs_scipy, fie / float_unit);
          if (!(fe <= kFloatDctTolerance * float_norm) ||
              !(fie <= kFloatDctTolerance * float_norm)) {
            fail("float transforms at " + std::to_string(k) + ", " + std::to_string(d) +
                 ": scipy " + show(ref.dct32(k, d)) + " / " + show(ref.idct32(k, d)) + ", lrft " +
                 show(coeff32(k, d)) + " / " + show(back32(k, d)));
          }
          ++stats_.float_values;
        }
      }
    }
    stats_.transform_values += static_cast<std::size_t>(h * dim);
  }

  // lrft's own encode: dct_ortho, scale_and_round, to_code_points; and FastTokenizer's.
  struct Encoded {
    Eigen::MatrixXd coeff;
    Eigen::MatrixXd q;
    std::vector<char32_t> codes;
    lrft::core::Result<void> result = lrft::core::ok();
    lrft::core::TokenIds ids;
  };

  Encoded check_lrft_encode(const Case& c) {
    Encoded e;
    e.coeff.resize(c.x.rows(), c.x.cols());
    e.q.resize(c.x.rows(), c.x.cols());
    dct_ortho<double>(c.x, e.coeff);
    scale_and_round<double>(e.coeff, c.scale, e.q);
    e.result = to_code_points(e.q, c.min_token, e.codes);
    ProcessorConfig config;
    config.scale = c.scale;
    config.min_token = c.min_token;
    config.max_token = c.min_token + kMaxCodePoint;
    const FastTokenizer fast(bpe_, config);
    const auto r = fast.encode_into(c.x, e.ids, scratch_);
    if (static_cast<bool>(r) != static_cast<bool>(e.result)) {
      fail(std::string("encode_into ") + (r ? "succeeded" : "failed: " + r.error().message) +
           ", the plain steps " + (e.result ? "succeeded" : "failed: " + e.result.error().message));
    } else if (!r && r.error().code != e.result.error().code) {
      fail("encode_into failed as " + r.error().message + ", the plain steps as " +
           e.result.error().message);
    } else if (r && scratch_.codes != e.codes) {
      fail("encode_into's code points differ from the plain steps'");
    }
    if (r) {
      // The vocabulary holds every byte: decoding in the reference mode returns the code points.
      lrft::core::ActionChunk out;
      const auto d = fast.decode_into(e.ids, {c.x.rows(), c.x.cols()}, out, scratch_,
                                      {.mode = DecodeMode::reference});
      if (!d) {
        fail("decode_into of the encoded ids failed: " + d.error().message);
      } else {
        Eigen::MatrixXd dequantized(c.x.rows(), c.x.cols());
        dequantize<double>(e.codes, c.min_token, c.scale, dequantized);
        const Eigen::MatrixXd plain = idct_ortho<double>(dequantized);
        if (std::memcmp(plain.data(), out.data(),
                        sizeof(double) * static_cast<std::size_t>(out.size())) != 0) {
          fail("decode_into differs from idct_ortho(dequantize(codes))");
        }
        decoded_ = out;
        dequantized_ = dequantized;
      }
    }
    return e;
  }

  // The whole encode against Python's, with the band around the ties; the decode of equal code
  // points against Python's decode.
  void check_encode_decode(const Case& c, const Reference& ref) {
    const Eigen::Index h = c.x.rows();
    const Eigen::Index dim = c.x.cols();
    decoded_.resize(0, 0);
    const Encoded e = check_lrft_encode(c);
    const LongMatrix xl = c.x.cast<long double>();
    const LongMatrix& exact = exact_;  // check_transforms's
    bool same = true;
    for (Eigen::Index d = 0; d < dim; ++d) {
      const double s = scale_at(c.scale, d);
      const double norm = std::sqrt(static_cast<double>(xl.col(d).squaredNorm()));
      const double band = kDctTolerance * norm * std::abs(s);
      for (Eigen::Index k = 0; k < h; ++k) {
        const double scaled = ref.dct(k, d) * s;  // what np.around rounded
        const double distance = std::abs(scaled - std::floor(scaled) - 0.5);
        // Where the DCT's bound spans half a step or more (huge coefficients), no integer is
        // claimed: the two roundings lie within the bound of each other.
        const bool coarse = band >= 0.5;
        const bool near = !coarse && distance <= band;
        stats_.near_ties += near;
        stats_.coarse_values += coarse;
        if (e.q(k, d) == ref.q(k, d)) continue;  // -0 and 0 give the same code point
        if (coarse) {
          same = false;
          if (!(std::abs(e.q(k, d) - ref.q(k, d)) <= 1.01 * band + 1.0)) {
            fail("encode at frequency " + std::to_string(k) + ", dimension " + std::to_string(d) +
                 ": np.around gives " + show(ref.q(k, d)) + ", lrft " + show(e.q(k, d)) +
                 ", farther apart than the DCT's bound " + show(band));
          }
          continue;
        }
        if (!near || std::abs(e.q(k, d) - ref.q(k, d)) != 1.0) {
          same = false;
          fail("encode at frequency " + std::to_string(k) + ", dimension " + std::to_string(d) +
               ": np.around(" + show(scaled) + ") = " + show(ref.q(k, d)) + ", lrft rounds " +
               show(e.coeff(k, d) * s) + " to " + show(e.q(k, d)));
          continue;
        }
        same = false;
        ++stats_.tie_disagreements;
        // Which side rounds as the exact transform of this (double) chunk does?
        const long double exact_scaled = exact(k, d) * static_cast<long double>(s);
        const long double tie = std::floor(exact_scaled) + 0.5L;
        // The long-double transform's own error: the basis entries and the H products and sums.
        const long double resolution = (static_cast<long double>(h) + 8) * LDBL_EPSILON * 1.5L *
                                       static_cast<long double>(norm * std::abs(s));
        if (std::abs(exact_scaled - tie) <= resolution) {
          ++stats_.undecided;
        } else {
          const double correct = static_cast<double>(std::nearbyint(exact_scaled));
          stats_.lrft_rounds_as_exact += e.q(k, d) == correct;
          stats_.scipy_rounds_as_exact += ref.q(k, d) == correct;
        }
      }
    }
    stats_.encoded_values += static_cast<std::size_t>(h * dim);
    if (!same) {
      ++stats_.chunks_with_tie_disagreement;
      return;
    }
    expect_codes(e.result, e.codes, ref.codes, ref.flag, "dct_ortho + to_code_points");
    if (ref.flag != 1 || !e.result || decoded_.size() == 0) return;
    ++stats_.decoded_chunks;
    for (Eigen::Index d = 0; d < dim; ++d) {
      const double norm = dequantized_.col(d).norm();
      if (norm == 0) continue;
      for (Eigen::Index t = 0; t < h; ++t) {
        const double error = std::abs(decoded_(t, d) - ref.decoded(t, d));
        stats_.decode_vs_scipy = std::max(stats_.decode_vs_scipy, error / (DBL_EPSILON * norm));
        if (!(error <= kDctTolerance * norm)) {
          fail("decode at step " + std::to_string(t) + ", dimension " + std::to_string(d) +
               ": Python " + show(ref.decoded(t, d)) + ", lrft " + show(decoded_(t, d)));
        }
      }
    }
  }

  const BpeTokenizer& bpe_;
  Stats& stats_;
  FastTokenizer::Scratch scratch_;
  Eigen::MatrixXd decoded_;
  Eigen::MatrixXd dequantized_;
  LongMatrix exact_;
  std::size_t index_ = 0;
  const Case* case_ = nullptr;
};

// A byte-level vocabulary holding every byte's character, so that any code points encode and
// decode back unchanged (the ids themselves are not what this test compares).
const BpeTokenizer& every_byte_vocabulary() {
  static const BpeTokenizer tok = [] {
    BpeTrainerOptions options;
    options.vocab_size = 300;
    for (int b = 0; b < 256; ++b)
      options.initial_alphabet.push_back(byte_to_char(static_cast<std::uint8_t>(b)));
    std::vector<std::string> corpus;
    for (int i = 0; i < 50; ++i)
      corpus.push_back(std::string(static_cast<std::size_t>(1 + i % 7), 'a') + "bcd");
    return train_bpe(corpus, options);
  }();
  return tok;
}

void print(const Stats& s, const char* name, std::uint32_t seed) {
  std::printf(
      "[ differential ] %s, seed %u: %zu chunks, %zu values; quantized bit for bit: %zu; code "
      "point chunks valid %zu, rejected %zu (%zu for -inf), one-pass %zu\n"
      "[ differential ] transforms over %zu values: DCT-II bitwise equal to scipy %zu, DCT-III "
      "%zu; largest |lrft - scipy| %.2f / %.2f eps x norm (II / III); from the long-double "
      "transform lrft %.2f / %.2f, scipy %.2f / %.2f; float over %zu values %.2f / %.2f float "
      "eps x norm\n"
      "[ differential ] encode over %zu values (%zu coarse): %zu inside the tie band, %zu "
      "rounded one step apart (lrft as the exact transform %zu, scipy %zu, undecided %zu; %zu "
      "chunks with a coefficient rounded apart, at a tie or coarse); %zu chunks decoded, largest "
      "|lrft - Python| %.2f eps x norm\n",
      name, seed, s.chunks, s.values, s.quantized_bitwise, s.code_chunks_valid,
      s.code_chunks_rejected, s.negative_infinity_rejected, s.one_pass, s.transform_values,
      s.dct_bitwise, s.idct_bitwise, s.dct_vs_scipy, s.idct_vs_scipy, s.dct_lrft_exact,
      s.idct_lrft_exact, s.dct_scipy_exact, s.idct_scipy_exact, s.float_values,
      s.float_dct_vs_scipy, s.float_idct_vs_scipy, s.encoded_values, s.coarse_values, s.near_ties,
      s.tie_disagreements, s.lrft_rounds_as_exact, s.scipy_rounds_as_exact, s.undecided,
      s.chunks_with_tie_disagreement, s.decoded_chunks, s.decode_vs_scipy);
}

// Draws `count` chunks of the given kinds and compares them, in batches of about a million values.
Stats run_differential(const std::vector<Kind>& kinds, std::size_t count, std::uint32_t seed) {
  std::mt19937_64 rng(seed);
  Stats stats;
  Checker checker(every_byte_vocabulary(), stats);
  std::size_t done = 0;
  constexpr std::size_t kBatchValues = 1000000;
  while (done < count && stats.failures < kMaxFailures) {
    std::vector<Case> cases;
    std::size_t values = 0;
    while (done + cases.size() < count && values < kBatchValues) {
      cases.push_back(make_case(rng, kinds[rng() % kinds.size()]));
      values += static_cast<std::size_t>(cases.back().x.size());
    }
    const std::string out = run_python(kReferenceScript, render(cases));
    std::size_t expected = 0;
    for (const auto& c : cases) expected += 10 * static_cast<std::size_t>(c.x.size()) + 2;
    if (out.size() != expected * sizeof(double)) {
      ADD_FAILURE() << "python printed " << out.size() << " bytes, expected "
                    << expected * sizeof(double);
      return stats;
    }
    std::vector<double> numbers(expected);
    std::memcpy(numbers.data(), out.data(), out.size());
    const double* p = numbers.data();
    for (std::size_t i = 0; i < cases.size(); ++i) {
      const Eigen::Index h = cases[i].x.rows();
      const Eigen::Index dim = cases[i].x.cols();
      Reference ref;
      ref.dct = take(p, h, dim);
      ref.idct = take(p, h, dim);
      ref.dct32 = take(p, h, dim);
      ref.idct32 = take(p, h, dim);
      ref.qx = take(p, h, dim);
      ref.qx32 = take(p, h, dim);
      ref.codes_x = take(p, h, dim);
      ref.q = take(p, h, dim);
      ref.codes = take(p, h, dim);
      ref.decoded = take(p, h, dim);
      ref.flag_x = static_cast<int>(*p++);
      ref.flag = static_cast<int>(*p++);
      checker.check(cases[i], ref, done + i);
    }
    done += cases.size();
  }
  EXPECT_EQ(stats.failures, 0);
  EXPECT_EQ(done, count);
  return stats;
}

// Random chunks over many magnitudes, smooth action-like chunks, and huge values (past the
// transforms' range: the quantization and the code points alone).
TEST(DctQuantizeDifferentialReference, RandomChunksMatchScipyAndNumpy) {
  const std::uint32_t seed = lrft::testing_support::differential_seed();
  const Stats stats =
      run_differential({Kind::random, Kind::random, Kind::smooth, Kind::huge},
                       lrft::testing_support::differential_inputs(kDctCiInputs), seed);
  print(stats, "random chunks", seed);
  EXPECT_GT(stats.transform_values, stats.values / 2);
  EXPECT_GT(stats.code_chunks_valid, 0U);
  EXPECT_GT(stats.code_chunks_rejected, 0U);
  EXPECT_GT(stats.decoded_chunks, 0U);
}

// Values at or a few ulps from the rounding ties, and chunks whose DCT sits on them.
TEST(DctQuantizeDifferentialReference, RoundingTiesMatchNumpy) {
  const std::uint32_t seed = lrft::testing_support::differential_seed() + 1;
  const Stats stats =
      run_differential({Kind::quantization_ties, Kind::dct_ties},
                       lrft::testing_support::differential_inputs(kDctCiInputs), seed);
  print(stats, "rounding ties", seed);
  EXPECT_GT(stats.near_ties, 0U);
  EXPECT_GT(stats.decoded_chunks, 0U);
}

}  // namespace
}  // namespace dct_quantize_differential
