# Status of the controller, published once per control cycle. SI units.

std_msgs/Header header

# Control architecture: "hybrid" | "partial_hybrid" | "parallel" | "external_loop".
string architecture
# Working mode of the controller state machine (names defined by ctr_controller).
string working_mode
# Phase of the contact state machine: "approach" | "contact" | "hold".
string phase

# Estimated normal contact force, N.
float64 estimated_force
# Force error (desired - estimated), N.
float64 force_error
# Tangential position error (desired - measured), m.
float64 position_error
# Desired normal contact force this cycle, N.
float64 desired_force
# Desired tangential tip position (world Y) this cycle, m.
float64 desired_position
# Normal force the contact model predicts once the joints reach this cycle's setpoint, N.
float64 commanded_force
# Online estimate of the environment (wall) stiffness, N/m.
float64 environment_stiffness_estimate
# Standard deviation of the estimated normal force this cycle used, N (0: no noise model).
float64 force_sigma
# Cramer-Rao bound on the normal force, N (NaN: none computed).
float64 force_bound
# True when the estimator flagged a model mismatch (the controller then holds).
bool mismatch

# True when contact with the wall is detected.
bool in_contact
# True when any command or limit saturated this cycle.
bool saturated
# Names of the limits active this cycle, e.g. "force_ceiling", "tip_speed", "joint_q3".
string[] active_limits
# True when an input (joint state, force estimate, reference) is older than allowed.
bool stale_input

# Time from newest input to command publication, s.
float64 loop_latency
# Number of control cycles missed since start (count).
uint64 missed_cycles
# Control cycle counter since start (count).
uint64 step
