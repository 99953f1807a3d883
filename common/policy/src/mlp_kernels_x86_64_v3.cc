// The policy network's kernels at x86-64-v3 (-march=x86-64-v3) (mlp_kernels.h): Eigen renamed to a namespace of this
// level's own, so none of its template instantiations can be shared with another level.
#define Eigen gps_eigen_x86_64_v3
#define GPS_MLP_LEVEL x86_64_v3
#define GPS_MLP_LEVEL_BASELINE 0
#include "mlp_kernels_impl.h"
