# Timing of the control loop as the simulator sees it, published at 10 Hz.
# Latency: from the publication of a tick's measurements (joint states, tip pose) to the
# arrival of the joint setpoint that answers that tick. Windows: since the last LoopTiming.

std_msgs/Header header

# "realtime" | "lockstep".
string mode
# Ticks per second of wall time over the window, Hz.
float64 rate
# Latency over the window: median, 99th percentile and maximum, s (NaN when no answer came).
float64 latency_p50
float64 latency_p99
float64 latency_max
# Since the start, counts:
# ticks published;
uint64 ticks
# ticks never answered (no setpoint within 50 ticks) plus periods the simulator itself
# skipped because it was late (real-time mode);
uint64 missed_cycles
# answers that arrived after the next tick had been published (latency above one period);
uint64 late_cycles
# setpoint messages dropped as malformed (NaN, wrong names or length, out of the joint limits).
uint64 dropped_setpoints
