# A force estimate with what the controller needs from it (ctr_estimator.ForceEstimator).
# Published by the estimator once per tracked tip pose; only valid estimates are published.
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
# Exposed tube length the estimate used, m (the joint reading q3 at the pose stamp).
float64 q3
# Estimation method ("proposed" | "constant" | "prb_statics" | "continuum") and its
# Newton iterations (0 for the closed-form methods), count.
string method
uint32 iterations
