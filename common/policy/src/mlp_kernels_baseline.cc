// The policy network's kernels at the baseline of the target (mlp_kernels.h): Eigen renamed to a namespace of this
// level's own, so none of its template instantiations can be shared with another level.
#define Eigen gps_eigen_baseline
#define GPS_MLP_LEVEL baseline
#define GPS_MLP_LEVEL_BASELINE 1
#include "mlp_kernels_impl.h"
