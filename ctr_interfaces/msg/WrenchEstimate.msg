# A force estimate with what the controller needs from it (ctr_estimator.ForceEstimator).
# Published by the estimator once per control tick (see tick); only valid estimates are published.
# header.stamp: the time the tip pose was true (the stamp of the /ctr/tip_pose it came from).
# header.frame_id: tube_base (origin at the shaft end, x along the shaft).

std_msgs/Header header

# Tip wrench on the tube in the tube base frame: force along x and y, N; moment about z, N m.
float64 force_x
float64 force_y
float64 torque_z
# Cartesian stiffness at this deflection, row-major 3x3 over (x, y, theta):
# N/m (force/position), N (force/angle, moment/position), N m/rad (moment/angle).
float64[9] stiffness
# Tip deflection (tracked minus unloaded tip pose) in the tube base frame: m, m, rad.
float64 dx
float64 dy
float64 dtheta
# The joint reading the pose was read with, that of the tick of header.stamp (a pose read with
# another tick's joints is off by their motion): q1 m, q2 rad, q3 m (the exposed length).
float64 q1
float64 q2
float64 q3
# Estimation method ("proposed" | "constant" | "prb_statics" | "continuum") and its
# Newton iterations (0 for the closed-form methods), count.
string method
uint32 iterations

# One estimate per control tick (ctr_estimator.ForceEstimator.observe, as ctr sim run's loop
# calls it): the joint reading this estimate answers. On a tick without a new tracker sample
# (a tracker slower than the loop, a lost sample) the last pose is read again with this tick's
# joints; header.stamp is then that older pose's time.
builtin_interfaces/Time tick
# The tracker delivered the pose of header.stamp at this tick.
bool fresh
# The tracked tip pose the estimate used, world frame: m, m, rad (tip_theta NaN: the tracker
# measures position only).
float64 tip_x
float64 tip_y
float64 tip_theta
# Uncertainty from the tracker's noise model: covariance of (force_x, force_y, torque_z),
# row-major 3x3 (N^2, N^2 m, N^2 m^2); standard deviation of the normal force on the wall
# (world X), N; Cramer-Rao bound on that force for the method's own model, N (-1: none).
float64[9] covariance
float64 force_sigma
float64 force_bound
# The estimator's residual test says its model does not explain the data.
bool mismatch
# The model-based estimator's own state (model_state true; zeros otherwise): the tip pose from
# the joint encoders and the tube model, world frame (m, m, rad), and the identified wall (free
# surface X, m; compliance 1/k_e, m/N).
bool model_state
float64 model_tip_x
float64 model_tip_y
float64 model_tip_theta
float64 wall_x
float64 wall_compliance
