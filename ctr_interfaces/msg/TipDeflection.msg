# Tip deflection of the tube under load, expressed in the tube base frame.

std_msgs/Header header

# Deflection along base-frame x, m.
float64 dx
# Deflection along base-frame y, m.
float64 dy
# Rotation of the tip tangent about base-frame z, rad.
float64 dtheta
