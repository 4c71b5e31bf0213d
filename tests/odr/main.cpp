// The ODR check: every non-template function defined in an lrft header must be inline, or the
// two translation units that include the whole library fail to link together.
int odr_first();
int odr_second();

int main() {
  return odr_first() >= 0 && odr_second() >= 0 ? 0 : 1;
}
