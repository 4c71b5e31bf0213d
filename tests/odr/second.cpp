// Translation unit 2 of the ODR check: includes the whole library.
#if defined(LRFT_ODR_WITH_CERES)
#include <lrft/ceres.hpp>
#else
#include <lrft/lrft.hpp>
#endif

int odr_second() {
  lrft::core::Rng rng(2);
  return static_cast<int>(rng.below(10));
}
