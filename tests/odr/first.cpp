// Translation unit 1 of the ODR check: includes the whole library.
#if defined(LRFT_ODR_WITH_CERES)
#include <lrft/ceres.hpp>
#else
#include <lrft/lrft.hpp>
#endif

int odr_first() {
  lrft::core::Rng rng(1);
  return static_cast<int>(rng.below(10));
}
