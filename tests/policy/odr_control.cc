// The control object of check_level_symbols.sh: Eigen's GEMM instantiated the ordinary way, in
// namespace Eigen, as every other translation unit of the program does. Its weak instantiations
// carry no level name, so the check must report them; if it did not, it could not fail.
#include <Eigen/Core>

namespace gps::policy::testing {

void OdrControlProduct(const double* a, const double* b, double* c, int n) {
  Eigen::Map<Eigen::MatrixXd>(c, n, n).noalias() =
      Eigen::Map<const Eigen::MatrixXd>(a, n, n) * Eigen::Map<const Eigen::MatrixXd>(b, n, n);
}

}  // namespace gps::policy::testing
