// Pinocchio's joint torque regressor for _core.cpp (its implicit update), compiled in a translation
// unit of its own, from Pinocchio's headers. Pinocchio declares computeJointTorqueRegressor inline,
// so a file that calls it compiles the whole template (a third of _core.cpp's compile time, even
// with the pin wheel's compiled instantiation at hand): here that compile runs beside _core.cpp's,
// on the other core, and instantiates it for _core.cpp's Eigen::Map configuration as the
// header-only build did (the library's takes a VectorXd). CMakeLists.txt links both into the extension.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/regressor.hpp>

namespace rac_native {
Eigen::MatrixXd& joint_torque_regressor(const pinocchio::Model& model, pinocchio::Data& data,
                                        const Eigen::Map<const Eigen::VectorXd>& q, const Eigen::VectorXd& v,
                                        const Eigen::VectorXd& a) {
  return pinocchio::computeJointTorqueRegressor(model, data, q, v, a);
}
}  // namespace rac_native
