# The controller node (ctr_controller): indirect hybrid force/position control (Ch. 4).
# `ctr launch` starts from these values and sets the scenario, mode and log files on top.
/ctr/controller:
  ros__parameters:
    scenario: case1-soft-a          # a scenario YAML path or a shipped scenario's name
    mode: realtime                  # realtime | lockstep
    stale_timeout: 0.05             # s: hold when the newest pose or estimate is older
    ramp_time: 0.2                  # s: ramp-in of the reference after a (re)start or a hold
