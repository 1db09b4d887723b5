// Pinocchio's joint torque regressor for _core.cpp (its implicit update), in a translation unit of
// its own. Pinocchio's headers declare computeJointTorqueRegressor inline, so a file that calls it
// compiles its whole template (a third of _core.cpp's compile time) even though the pin wheel's
// libpinocchio_default has it compiled, which is what this call runs: here that compile happens
// beside _core.cpp's, on the other core. CMakeLists.txt builds both into the extension.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/regressor.hpp>

namespace rac_native {
Eigen::MatrixXd& joint_torque_regressor(const pinocchio::Model& model, pinocchio::Data& data, const Eigen::VectorXd& q,
                                        const Eigen::VectorXd& v, const Eigen::VectorXd& a) {
  return pinocchio::computeJointTorqueRegressor(model, data, q, v, a);
}
}  // namespace rac_native
