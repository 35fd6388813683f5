"""The ROS 2 runtime the three nodes share: topic names, frames and QoS, the 1 kHz message
codecs, the node runtime (parameters, priority, bad-input guard) and the per-tick row logs."""
