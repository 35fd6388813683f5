# Task-space reference for the hybrid force/position controller.
# All quantities SI. The wall is the world X = const plane; the tip slides along world Y.

std_msgs/Header header

# Desired normal contact force, N (>= 0; pushing into the wall).
float64 desired_force
# Feed-forward rate of the desired normal force, N/s.
float64 desired_force_rate
# Desired tangential tip coordinate along the wall (world Y), m.
float64 desired_position
# Feed-forward tangential tip velocity (world Y), m/s.
float64 desired_velocity
