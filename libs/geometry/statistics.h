// Small order statistics shared by the solvers, their tests and the benches.
#ifndef VISFORCE_LIBS_GEOMETRY_STATISTICS_H_
#define VISFORCE_LIBS_GEOMETRY_STATISTICS_H_

#include <vector>

namespace visforce::geometry {

// The middle value; for an even count the mean of the two middle values.
// NaN for no values. O(n) (a partial sort of the copy).
double Median(std::vector<double> values);

// The q-quantile (q in [0, 1]) by linear interpolation between the sorted
// values at q * (n - 1): q = 0.5 is the Median, 0 the minimum, 1 the maximum.
// NaN for no values.
double Quantile(std::vector<double> values, double q);

}  // namespace visforce::geometry

#endif  // VISFORCE_LIBS_GEOMETRY_STATISTICS_H_
